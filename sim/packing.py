"""Initial states on the dish bottom: non-overlapping sphere centres in a disc.

All spheres rest on the bottom, so a state is a set of ``n`` points in the
plane, in metres, relative to the dish centre (the dish frame of the data
contract). A state is *feasible* when

- every centre distance is at least ``2 * sphere_radius + gap``, and
- every centre lies within ``dish_radius - sphere_radius - gap`` of the centre,

so no two spheres touch and no sphere touches the wall.

How dense states are built
--------------------------
Random sequential placement jams near n = 55 in the paper's dish, far below
the 78 it holds. Instead each state is relaxed: start from points drawn
uniformly over the disc (seeded) and minimise a soft-repulsion energy, the sum
of squared overlaps of the slightly inflated discs and of squared excursions
past the wall, with L-BFGS (``scipy.optimize``). A zero energy is a feasible
state. Random starts relax to a feasible state for every n <= 78 in the
paper's geometry nearly always; when they do not, hexagonal-lattice and
concentric-ring arrangements, compressed into the disc and relaxed the same
way, are tried next. For small n a random start is usually feasible already
and is returned as it is, i.e. spread uniformly over the dish.

Large n (more than :data:`_LATTICE_MIN_N` spheres) start instead from a
hexagonal lattice of spacing ``2 r_p + gap``, shifted and turned by the
seed, cut to the disc, of which a seeded random subset of n sites is taken:
feasible by construction and linear in n (10,000 spheres in well under a
second), where the relaxation above costs O(n²) per iteration. Only when the
lattice has too few sites in the disc does the relaxation take over.

Units: SI throughout (m).
"""

from __future__ import annotations

import functools
import math
import numbers

import numpy as np
from scipy.optimize import linear_sum_assignment, minimize

__all__ = [
    "PAPER_MAX_SPHERES",
    "add_sphere_at_wall",
    "initial_positions",
    "is_feasible",
    "max_spheres",
]

PAPER_MAX_SPHERES = 78
"""The most spheres the paper puts on the dish bottom (Sec. II A)."""

_PAPER_RATIO = 10.0  # R / r_p of the paper: 50 mm / 5 mm

# Relative inflation of the discs (and deflation of the wall radius) while
# relaxing: L-BFGS stops with overlaps of order 1e-8 of a diameter, and this
# margin turns "almost zero overlap" into a state that passes the exact test.
_RELAX_MARGIN = 1e-5
# Random starts tried before falling back to the lattice and ring templates.
_RANDOM_STARTS = 3
# Above this many spheres the seeded hexagonal-lattice packing comes first.
_LATTICE_MIN_N = 200
# Shifted and turned lattices tried before the relaxation takes over.
_LATTICE_TRIES = 8


def max_spheres(dish_radius: float = 0.05, sphere_radius: float = 0.005,
                gap: float = 1e-6) -> int:
    """The most spheres allowed on the bottom of a dish.

    Parameters
    ----------
    dish_radius : float
        Inner radius R of the dish wall, m.
    sphere_radius : float
        Sphere radius r_p, m.
    gap : float
        Clearance kept between spheres and from the wall, m (>= 0).

    Returns
    -------
    int
        For the paper's ratio R / r_p = 10 (any absolute size), 78: the
        paper's number, "the most that touch the bottom" (Sec. II A). This is
        the experiment's limit, not the geometric one: the best known
        packings of equal circles put 80 in a circle of 10 radii (Specht's
        tables; OEIS A023393), and `initial_positions`' relaxation also finds
        79 and 80. We cap at 78 so a run never asks for more than the paper
        could do.

        For any other ratio, a rigorous upper bound from Oler's inequality
        for points at mutual distance >= 1 in a convex set K,
        ``n <= (2/sqrt 3) area(K) + perimeter(K)/2 + 1``, applied to the
        disc of radius ``R - r_p - gap`` the centres may occupy, in units of
        the minimum centre distance ``2 r_p + gap``. It is an upper bound
        (88 at ratio 10), so `initial_positions` may still fail below it;
        then it raises a ``ValueError`` saying so.

    Raises
    ------
    ValueError
        If a size is not finite and positive, gap is negative, or not even
        one sphere fits.
    """
    _check_geometry(dish_radius, sphere_radius, gap)
    # Centres live in a disc of radius rho_c, measured in minimum distances.
    d = 2.0 * sphere_radius + gap
    rho_c = (dish_radius - sphere_radius - gap) / d
    oler = math.floor(2.0 / math.sqrt(3.0) * math.pi * rho_c**2
                      + math.pi * rho_c + 1.0 + 1e-9)
    if math.isclose(dish_radius / sphere_radius, _PAPER_RATIO, rel_tol=1e-9):
        return min(PAPER_MAX_SPHERES, oler)
    return oler


def is_feasible(xy: np.ndarray, *, dish_radius: float = 0.05,
                sphere_radius: float = 0.005, gap: float = 1e-6) -> bool:
    """Whether sphere centres on the bottom are non-overlapping and off the wall.

    Parameters
    ----------
    xy : ndarray, shape (n, 2)
        Centres, m, relative to the dish centre.
    dish_radius, sphere_radius, gap : float
        Geometry and clearance, m (see `initial_positions`).

    Returns
    -------
    bool
        True when all centre distances are >= ``2 r_p + gap`` and all
        ``|r| <= R - r_p - gap``.
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or not np.all(np.isfinite(xy)):
        return False
    if np.any(np.hypot(xy[:, 0], xy[:, 1]) > dish_radius - sphere_radius - gap):
        return False
    return _min_pair_distance(xy) >= 2.0 * sphere_radius + gap


def initial_positions(n: int, *, dish_radius: float = 0.05,
                      sphere_radius: float = 0.005, seed: int = 0,
                      gap: float = 1e-6) -> np.ndarray:
    """Non-overlapping sphere centres on the dish bottom, deterministic per seed.

    Parameters
    ----------
    n : int
        Number of spheres, 1 <= n <= ``max_spheres(dish_radius, sphere_radius, gap)``
        (78 for the paper's dish).
    dish_radius : float
        Inner dish radius R, m (paper: 0.05).
    sphere_radius : float
        Sphere radius r_p, m (paper: 0.005).
    seed : int
        Seed (>= 0) of the ``numpy.random.Generator`` that draws the state;
        the same seed gives the same state, different seeds different ones.
    gap : float
        Clearance, m: centre distances are >= ``2 r_p + gap`` and
        ``|r| <= R - r_p - gap``, so no sphere starts in contact.

    Returns
    -------
    ndarray, shape (n, 2)
        x, y of the centres, m, relative to the dish centre.

    Raises
    ------
    ValueError
        For a non-integer n, n < 1, n above `max_spheres` (the message says
        the maximum), bad geometry, or when no feasible state was found.

    Notes
    -----
    The relaxation (module docstring) takes a few ms for small n and about
    0.1-0.3 s at n = 78; results are memoised per argument set.
    """
    _check_geometry(dish_radius, sphere_radius, gap)
    n = _check_count(n, "n", dish_radius, sphere_radius, gap)
    seed = _check_seed(seed)
    return _initial_positions_cached(n, float(dish_radius), float(sphere_radius),
                                     seed, float(gap)).copy()


def add_sphere_at_wall(xy: np.ndarray, *, dish_radius: float = 0.05,
                       sphere_radius: float = 0.005, seed: int = 0,
                       gap: float = 1e-6) -> np.ndarray:
    """Add one sphere as close to the dish wall as free space allows.

    The experiment's protocol (Sec. II A): N grows by putting a sphere in at
    the wall while the cluster keeps swirling. The new sphere goes to the
    free point of largest ``|r|``. That point is found exactly: the free
    region is the centre disc minus the exclusion discs (radius
    ``2 r_p + gap``) around the existing centres, and the maximum of ``|r|``
    over it lies on the wall circle (where a free arc starts at an exclusion
    circle, or anywhere on it if nothing is near), at the far point of one
    exclusion circle, or where two exclusion circles cross; all those
    candidates are tested. Ties on the wall are broken by preferring points
    that touch an existing sphere (the sphere is set down against the
    cluster), then by the seeded generator.

    Existing spheres keep their positions (bit-identical) whenever a free
    point exists. When none does, the new sphere is put where it overlaps
    least (the best few points on the wall and in the interior's largest
    holes are tried) and all spheres are relaxed together by the same
    overlap-energy minimisation as `initial_positions`, started from the
    current state; the result that moves the existing spheres least is kept
    (a local minimisation, not a proven least-displacement one). Should that jam, a fresh dense state of n + 1
    spheres is matched to the old positions (rotation and assignment that
    minimise the summed squared displacement), so each sphere keeps an
    identity close to where it was.

    Parameters
    ----------
    xy : ndarray, shape (n, 2)
        Current feasible centres, m, relative to the dish centre (n >= 0).
    dish_radius, sphere_radius, gap : float
        Geometry and clearance, m (see `initial_positions`).
    seed : int
        Seed (>= 0) for tie breaks and fallbacks.

    Returns
    -------
    ndarray, shape (n + 1, 2)
        Rows 0..n-1 are the existing spheres (same order), row n the new one.

    Raises
    ------
    ValueError
        If ``xy`` has the wrong shape, is not finite or not feasible, if
        n + 1 exceeds `max_spheres` (the message says the maximum), or if
        no feasible state with n + 1 spheres was found.
    """
    _check_geometry(dish_radius, sphere_radius, gap)
    seed = _check_seed(seed)
    xy = np.asarray(xy, dtype=float)
    if xy.ndim == 1 and xy.size == 0:
        xy = xy.reshape(0, 2)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"xy must have shape (n, 2); got shape {xy.shape}")
    if not np.all(np.isfinite(xy)):
        raise ValueError("xy must be finite; it contains NaN or inf")
    n_new = xy.shape[0] + 1
    _check_count(n_new, "n + 1 (spheres after adding one)", dish_radius,
                 sphere_radius, gap)
    if not is_feasible(xy, dish_radius=dish_radius, sphere_radius=sphere_radius,
                       gap=gap):
        raise ValueError(
            "xy is not a feasible state: every centre distance must be >= "
            f"2*sphere_radius + gap = {2 * sphere_radius + gap!r} m and every "
            f"|r| <= dish_radius - sphere_radius - gap = "
            f"{dish_radius - sphere_radius - gap!r} m")
    rng = np.random.default_rng(seed)
    d = 2.0 * sphere_radius + gap
    rc = dish_radius - sphere_radius - gap

    new = _farthest_free_point(xy, d, rc, rng)
    if new is not None:
        out = np.vstack([xy, new[None, :]])
        if is_feasible(out, dish_radius=dish_radius, sphere_radius=sphere_radius,
                       gap=gap):
            return out

    # No free point: squeeze the new sphere in where it overlaps least, at the
    # wall or in the largest interior hole, relax all together, and keep the
    # result that moves the existing spheres least.
    unit = sphere_radius + 0.5 * gap  # relax in units where min distance = 2
    rc_u = rc / unit
    angles = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
    wall = rc * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    side = np.linspace(-rc, rc, 81)
    grid = np.stack(np.meshgrid(side, side), axis=-1).reshape(-1, 2)
    grid = grid[np.hypot(grid[:, 0], grid[:, 1]) <= rc]
    best, best_move = None, math.inf
    for spots in (wall, grid):
        clearance = np.min(np.linalg.norm(spots[:, None, :] - xy[None, :, :],
                                          axis=2), axis=1)
        for k in np.argsort(-clearance, kind="stable")[:4]:
            start = np.vstack([xy, spots[k][None, :]]) / unit
            relaxed = _relax(start, rc_u) * unit
            move = float(np.sum((relaxed[:-1] - xy) ** 2))
            if move < best_move and is_feasible(
                    relaxed, dish_radius=dish_radius,
                    sphere_radius=sphere_radius, gap=gap):
                best, best_move = relaxed, move
    if best is not None:
        return best

    fresh = initial_positions(n_new, dish_radius=dish_radius,
                              sphere_radius=sphere_radius, seed=seed, gap=gap)
    out = _match_to(fresh, xy)
    if not is_feasible(out, dish_radius=dish_radius, sphere_radius=sphere_radius,
                       gap=gap):
        raise ValueError(
            f"no feasible state with n + 1 = {n_new} spheres found after adding "
            "a sphere at the wall")
    return out


# ---------------------------------------------------------------- internals

def _check_geometry(dish_radius, sphere_radius, gap) -> None:
    for name, value in (("dish_radius", dish_radius),
                        ("sphere_radius", sphere_radius)):
        if (isinstance(value, bool) or not isinstance(value, numbers.Real)
                or not math.isfinite(value) or value <= 0):
            raise ValueError(f"{name} must be a finite number > 0 (m); got {value!r}")
    if (isinstance(gap, bool) or not isinstance(gap, numbers.Real)
            or not math.isfinite(gap) or gap < 0):
        raise ValueError(f"gap must be a finite number >= 0 (m); got {gap!r}")
    if dish_radius - sphere_radius - gap < 0:
        raise ValueError(
            f"dish_radius must be >= sphere_radius + gap = {sphere_radius + gap!r} m "
            f"for even one sphere to fit; got {dish_radius!r}")


def _check_count(n, field, dish_radius, sphere_radius, gap) -> int:
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise ValueError(f"{field} must be an integer >= 1; got {n!r}")
    n = int(n)
    n_max = max_spheres(dish_radius, sphere_radius, gap)
    if not 1 <= n <= n_max:
        raise ValueError(
            f"{field} must be in 1..{n_max} (the most spheres that fit on the "
            f"bottom of a dish of radius {dish_radius} m with spheres of radius "
            f"{sphere_radius} m); got {n}")
    return n


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0; got {seed!r}")
    return int(seed)


def _min_pair_distance(xy: np.ndarray) -> float:
    if len(xy) < 2:
        return math.inf
    if len(xy) > _LATTICE_MIN_N:
        # the nearest neighbour of every point from a k-d tree: O(n log n)
        # time and O(n) memory, where the full distance matrix is O(n²)
        from scipy.spatial import cKDTree

        dist, _ = cKDTree(xy).query(xy, k=2)
        return float(dist[:, 1].min())
    diff = xy[:, None, :] - xy[None, :, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    return float(dist[np.triu_indices(len(xy), 1)].min())


def _overlap_energy(flat: np.ndarray, n: int, diameter: float, rc: float):
    """Sum of squared pair overlaps and wall excursions, and its gradient."""
    x = flat.reshape(n, 2)
    diff = x[:, None, :] - x[None, :, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    np.fill_diagonal(dist, np.inf)
    overlap = np.maximum(diameter - dist, 0.0)
    # Each pair appears twice in the full matrix, hence the half.
    energy = 0.5 * np.sum(overlap * overlap)
    grad = -2.0 * np.einsum("ij,ijk->ik", overlap / dist, diff)
    r = np.sqrt(np.einsum("ik,ik->i", x, x))
    excess = np.maximum(r - rc, 0.0)
    energy += np.sum(excess * excess)
    grad += (2.0 * excess / np.where(r > 0.0, r, 1.0))[:, None] * x
    return energy, grad.ravel()


def _relax(x0: np.ndarray, rc: float) -> np.ndarray:
    """Minimise the overlap energy of unit-radius discs, centres within rc."""
    n = len(x0)
    if n == 0:
        return x0.copy()
    res = minimize(_overlap_energy, x0.ravel(),
                   args=(n, 2.0 * (1.0 + _RELAX_MARGIN), rc * (1.0 - _RELAX_MARGIN)),
                   jac=True, method="L-BFGS-B",
                   options={"maxiter": 3000, "ftol": 0.0, "gtol": 1e-14,
                            "maxcor": 20})
    return res.x.reshape(n, 2)


def _hexagonal_start(n: int, rc: float, offset: np.ndarray) -> np.ndarray:
    """The n points of a touching hexagonal lattice nearest the centre,
    compressed into the centre disc (the relaxation resolves the overlaps)."""
    k = int(rc) + 3
    i, j = np.meshgrid(np.arange(-2 * k, 2 * k + 1), np.arange(-2 * k, 2 * k + 1))
    pts = np.stack([2.0 * (i + 0.5 * j), math.sqrt(3.0) * j], axis=-1).reshape(-1, 2)
    pts = pts + offset
    pts = pts[np.argsort(np.hypot(pts[:, 0], pts[:, 1]), kind="stable")[:n]]
    r_max = np.hypot(pts[:, 0], pts[:, 1]).max()
    return pts * min(1.0, rc / r_max) if r_max > 0 else pts


def _ring_start(n: int, rc: float, spacing: float) -> np.ndarray | None:
    """Concentric rings filled from the wall inward, as many discs per ring as
    touch around it; None when they cannot hold n."""
    pts: list[tuple[float, float]] = []
    radius = rc
    while len(pts) < n:
        if radius < 1.0:
            pts.append((0.0, 0.0))
            break
        m = min(int(math.pi / math.asin(1.0 / radius)), n - len(pts))
        phase = 0.5 * len(pts)  # stagger rings so they interlock
        pts += [(radius * math.cos(2 * math.pi * k / m + phase),
                 radius * math.sin(2 * math.pi * k / m + phase)) for k in range(m)]
        radius -= spacing
    return np.array(pts) if len(pts) == n else None


def _rotate(xy: np.ndarray, angle: float, mirror: bool) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    out = xy @ np.array([[c, s], [-s, c]])
    if mirror:
        out[:, 1] = -out[:, 1]
    return out


@functools.lru_cache(maxsize=1024)
def _initial_positions_cached(n: int, dish_radius: float, sphere_radius: float,
                              seed: int, gap: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    unit = sphere_radius + 0.5 * gap
    rc_u = (dish_radius - sphere_radius - gap) / unit

    def feasible(x_u: np.ndarray) -> bool:
        return is_feasible(x_u * unit, dish_radius=dish_radius,
                           sphere_radius=sphere_radius, gap=gap)

    if n > _LATTICE_MIN_N:
        x = _lattice_subset(n, rc_u, rng)
        if x is not None and feasible(x):
            return x * unit

    for _ in range(_RANDOM_STARTS):
        # sqrt of a uniform radius: uniform over the disc's area
        r = rc_u * np.sqrt(rng.random(n))
        a = 2.0 * np.pi * rng.random(n)
        start = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        if feasible(start):
            return start * unit
        x = _relax(start, rc_u)
        if feasible(x):
            return x * unit

    # Ordered structures relax to feasible states at densities where random
    # starts jam; the seed still picks their orientation and handedness.
    templates = [_hexagonal_start(n, rc_u, np.zeros(2)),
                 _ring_start(n, rc_u, 1.9),
                 _hexagonal_start(n, rc_u, np.array([1.0, 0.0])),
                 _hexagonal_start(n, rc_u, np.array([1.0, 1.0 / math.sqrt(3.0)])),
                 _ring_start(n, rc_u, 1.8)]
    for start in templates:
        if start is None:
            continue
        x = _relax(start, rc_u)
        x = _rotate(x, 2.0 * np.pi * rng.random(), bool(rng.random() < 0.5))
        if feasible(x):
            return x * unit
    raise ValueError(
        f"n = {n} spheres of radius {sphere_radius} m could not be packed on the "
        f"bottom of a dish of radius {dish_radius} m with gap {gap} m: no "
        f"feasible state found (max_spheres gives only an upper bound, "
        f"{max_spheres(dish_radius, sphere_radius, gap)}, for this geometry)")


def _lattice_subset(n: int, rc: float, rng: np.random.Generator) -> np.ndarray | None:
    """n sites, chosen at random, of a hexagonal lattice of unit-radius discs in the centre disc.

    The lattice (spacing 2, a hair more so that round-off cannot bring two
    sites closer) is shifted by a random vector of its cell and turned by a
    random angle; sites within ``rc`` of the centre (a hair less) are kept.
    None when fewer than n sites fit after :data:`_LATTICE_TRIES` tries.
    """
    spacing = 2.0 * (1.0 + 1e-9)
    radius = rc * (1.0 - 1e-12)
    k = int(radius / spacing) + 2
    i, j = np.meshgrid(np.arange(-2 * k, 2 * k + 1), np.arange(-2 * k, 2 * k + 1), indexing="ij")
    base = np.stack([spacing * (i + 0.5 * j), spacing * math.sqrt(3.0) / 2.0 * j],
                    axis=-1).reshape(-1, 2)
    for _ in range(_LATTICE_TRIES):
        shift = spacing * (rng.random() * np.array([1.0, 0.0])
                           + rng.random() * np.array([0.5, math.sqrt(3.0) / 2.0]))
        sites = _rotate(base + shift, 2.0 * np.pi * rng.random(), False)
        sites = sites[np.einsum("ij,ij->i", sites, sites) <= radius * radius]
        if len(sites) >= n:
            return sites[np.sort(rng.choice(len(sites), size=n, replace=False))]
    return None


def _farthest_free_point(xy: np.ndarray, d: float, rc: float,
                         rng: np.random.Generator) -> np.ndarray | None:
    """The free point of largest |r| (see `add_sphere_at_wall`), or None."""
    # Build candidates for a slightly larger exclusion and smaller wall radius
    # so that round-off cannot put a contact candidate just inside the limit.
    d_c = d * (1.0 + 1e-9)
    rc_c = rc * (1.0 - 1e-9)
    n = len(xy)
    cands = []   # (points, touches-an-existing-sphere flag)

    grid = 2.0 * np.pi * (rng.random() + np.arange(256)) / 256
    cands.append((rc_c * np.stack([np.cos(grid), np.sin(grid)], axis=1), False))
    if n:
        rho = np.hypot(xy[:, 0], xy[:, 1])
        theta = np.arctan2(xy[:, 1], xy[:, 0])
        # Wall circle meets an exclusion circle: law of cosines for the angle.
        near = (rho > 0) & (rho + d_c >= rc_c) & (rho - d_c <= rc_c)
        cos_dphi = np.clip((rc_c**2 + rho[near]**2 - d_c**2)
                           / (2.0 * rc_c * rho[near]), -1.0, 1.0)
        dphi = np.arccos(cos_dphi)
        phis = np.concatenate([theta[near] + dphi, theta[near] - dphi])
        cands.append((rc_c * np.stack([np.cos(phis), np.sin(phis)], axis=1), True))
        # Far point of each exclusion circle.
        outward = np.where(rho[:, None] > 0, xy / np.where(rho > 0, rho, 1.0)[:, None],
                           np.array([1.0, 0.0]))
        cands.append((xy + d_c * outward, True))
        # Two exclusion circles cross.
        i, j = np.triu_indices(n, 1)
        sep = xy[j] - xy[i]
        dist = np.hypot(sep[:, 0], sep[:, 1])
        close = (dist < 2.0 * d_c) & (dist > 0)
        i, j, sep, dist = i[close], j[close], sep[close], dist[close]
        if len(i):
            mid = xy[i] + 0.5 * sep
            h = np.sqrt(np.maximum(d_c**2 - 0.25 * dist**2, 0.0))
            perp = np.stack([-sep[:, 1], sep[:, 0]], axis=1) / dist[:, None]
            cands.append((np.vstack([mid + h[:, None] * perp,
                                     mid - h[:, None] * perp]), True))

    pts = np.vstack([c[0] for c in cands])
    touch = np.concatenate([np.full(len(c[0]), c[1]) for c in cands])
    r = np.hypot(pts[:, 0], pts[:, 1])
    ok = r <= rc
    if n:
        dmin = np.min(np.linalg.norm(pts[:, None, :] - xy[None, :, :], axis=2), axis=1)
        ok &= dmin >= d
    if not np.any(ok):
        return None
    pts, touch, r = pts[ok], touch[ok], r[ok]
    best = r >= r.max() - 1e-9 * rc
    if np.any(best & touch):
        best &= touch
    choice = np.flatnonzero(best)
    return pts[choice[rng.integers(len(choice))]]


def _match_to(fresh: np.ndarray, old: np.ndarray) -> np.ndarray:
    """Order (and rotate/mirror) a fresh state of n + 1 so its first n rows lie
    as close as possible to the old n positions; the leftover row is last."""
    best_cost, best = math.inf, None
    for mirror in (False, True):
        for angle in np.linspace(0.0, 2.0 * np.pi, 72, endpoint=False):
            cand = _rotate(fresh, angle, mirror)
            cost = np.sum((old[:, None, :] - cand[None, :, :]) ** 2, axis=2)
            rows, cols = linear_sum_assignment(cost)
            total = cost[rows, cols].sum()
            if total < best_cost:
                best_cost = total
                rest = np.setdiff1d(np.arange(len(cand)), cols)
                best = np.vstack([cand[cols[np.argsort(rows)]], cand[rest]])
    return best
