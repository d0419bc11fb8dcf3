"""Full-ensemble observables of Sec. III (every sphere's position and velocity).

Inputs follow the project contract: SI units, dish frame (translating, not
rotating), positions relative to the dish centre, counter-clockwise seen from
above positive; ``t`` (T,) s on a uniform grid, ``pos``/``vel``/``omega``
(T, N, 3) (or (T, N, 2) where only x, y matter). Every time average returns
an :class:`~analysis.statistics.Estimate` whose error bar comes from
:func:`~analysis.statistics.block_average` (block length max(10 tau_int,
2 s), at least 20 blocks; see :mod:`analysis.statistics`).

Definitions (``../shared/MODEL.md``, section 5):

* f_cc, Eq. (6): ``(1/2πN) ⟨Σ_i (r_i × v_i)_z / |r_i|²⟩_t``, the signed z
  component (the printed ``|r × v|`` cannot change sign, and f_cc does).
* f_cm, Eqs. (7)–(8): the same with ``r_i* = r_i − r_cm``, ``v_i* = v_i − v_cm``.
* E_kin, Eq. (11): ``⟨(m/2N) Σ_i |v_i|²⟩_t`` (translation, dish frame); the
  rotational ``⟨(I/2N) Σ_i |ω_i|²⟩_t`` as an extra.
* f_hyp, Eq. (10): ``(1 − √(p/N) R/r_p) f_d``.
* P(r, N): the probability of a sphere centre in each camera pixel, and G(r, N)
  (Eq. 5) its azimuthal integral (see :func:`radial_profile` for our reading).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _checks
from .statistics import Estimate, block_average

__all__ = [
    "DISH_RADIUS_M", "SPHERE_RADIUS_M", "SPHERE_MASS_KG", "DRIVE_FREQUENCY_HZ",
    "DRIVE_AMPLITUDE_M", "CAMERA_SHAPE", "CAMERA_PX_PER_MM",
    "PACKING_FRACTIONS", "MIN_BLOCK_S", "R_MIN_M", "R_STAR_MIN_RADII",
    "f_cc_series", "f_cc", "f_cm_series", "f_cm",
    "kinetic_energy_series", "kinetic_energy",
    "rotational_kinetic_energy_series", "rotational_kinetic_energy",
    "f_hyp", "angular_frequency_from_path", "com_orbit_frequency",
    "PositionHistogram", "position_histogram", "RadialProfile", "radial_profile",
    "ln_g_grey",
]

DISH_RADIUS_M = 0.050
SPHERE_RADIUS_M = 0.005
SPHERE_MASS_KG = 1.309e-3  # rho = 2.5 g/cm^3: m = (4/3) pi r_p^3 rho
DRIVE_FREQUENCY_HZ = 1.5
DRIVE_AMPLITUDE_M = 9.53e-3
# The paper's camera (Sec. II A): 256 x 256 px, the 100 mm dish on 214 px. The
# defaults of the pixel-grid functions; a run passes its own camera's values.
CAMERA_SHAPE = (256, 256)
CAMERA_PX_PER_MM = 2.14
# Eq. (10): cubic p = pi/4, random loose p = pi^2/12 (the paper's ref. [25]).
PACKING_FRACTIONS = {"cubic": math.pi / 4, "rlp": math.pi**2 / 12}

# Radii below this (m) are "at the centre": the angle, and (r x v)/r^2, are
# undefined there. 1 pm is far below any physical resolution, so only exact
# (or rounding-level) zeros are caught.
R_MIN_M = 1e-12

# Eqs. (7)-(8): a sphere closer than this many sphere radii to the centre of
# mass has no defined angle about it. Neighbours in contact are 2 r_p apart, so
# at most one sphere (a centre sphere, e.g. the middle of N = 7's hexagon,
# median |r*| ~ 4 um) is ever this close; its (r* x v*)/|r*|^2 is the noise of
# a tiny jiggle divided by a tiny radius (f_cm = +0.056 +- 0.118 Hz with it at
# N = 7, -0.005 without). The minimum is the analogue of Eq. (6)'s.
R_STAR_MIN_RADII = 0.5

# Shortest block for time averages: three drive periods (2 s = 100 frames at
# 20 ms), so that the drive's oscillation averages out inside each block
# (see analysis.statistics, block-length rule).
MIN_BLOCK_S = 3.0 / DRIVE_FREQUENCY_HZ


def _xy(a):
    return a[..., 0], a[..., 1]


def _per_frame_angular(pos, vel, r_min):
    """Per-frame (1/2π) mean_i (r_i × v_i)_z / |r_i|² (Hz); terms with
    |r_i| < r_min are left out of that frame's mean. Returns (series, n_left_out)."""
    x, y = _xy(pos)
    vx, vy = _xy(vel)
    r2 = x * x + y * y
    ok = r2 > r_min * r_min
    term = np.where(ok, (x * vy - y * vx) / np.where(ok, r2, 1.0), 0.0)
    n_ok = ok.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        series = np.where(n_ok > 0, term.sum(axis=1) / np.maximum(n_ok, 1), np.nan)
    return series / (2 * math.pi), int((~ok).sum())


def f_cc_series(pos, vel, *, r_min: float = R_MIN_M) -> np.ndarray:
    """Instantaneous f_cc per frame, Eq. (6) before the time average.

    Parameters
    ----------
    pos, vel : array_like, shape (T, N, 3) or (T, N, 2)
        Positions (m, relative to the dish centre) and velocities (m/s).
    r_min : float
        Spheres closer than this to the centre (m) are left out of that
        frame's mean (their angle is undefined).

    Returns
    -------
    ndarray, shape (T,)
        Hz; NaN in frames where every sphere is within ``r_min``.
    """
    pos = _checks.vectors(pos, "pos")
    vel = _checks.vectors(vel, "vel", pos.shape[0])
    return _per_frame_angular(pos, vel, r_min)[0]


def _time_average(t, series, what, extra_note=""):
    t, dt = _checks.time_grid(t)
    if t.size != series.size:
        raise ValueError(f"t has {t.size} frames but the data have {series.size}")
    if t.size < 2:
        return Estimate.invalid(f"{what}: one frame only; a time average needs >= 2", t.size)
    if not np.isfinite(series).any():
        return Estimate.invalid(f"{what}: no frame has a defined value ({extra_note})")
    est = block_average(series, dt, min_block_s=MIN_BLOCK_S)
    if extra_note:
        note = "; ".join(filter(None, [est.note, extra_note]))
        est = Estimate(est.value, est.stderr, est.n_samples, est.block_length_s,
                       est.n_blocks, est.tau_int_s, note)
    return est


def f_cc(t, pos, vel, *, r_min: float = R_MIN_M) -> Estimate:
    """Rotation frequency of the spheres about the dish centre, Eq. (6), Hz.

    ``f_cc = (1/2πN) ⟨Σ_i (r_i × v_i)_z / |r_i|²⟩_t``, signed (counter-clockwise
    positive), dish frame. A sphere exactly at the centre (``|r| < r_min``) has
    no angle: it is left out of that frame's mean and counted in the note.

    Parameters
    ----------
    t : array_like, shape (T,)
        Times in s, uniform.
    pos, vel : array_like, shape (T, N, 3) or (T, N, 2)
        m and m/s, dish frame.
    r_min : float
        Radius (m) below which a sphere counts as at the centre.

    Returns
    -------
    Estimate
        Hz, error by block averaging over frames.
    """
    t = np.asarray(t, dtype=float)
    pos = _checks.vectors(pos, "pos", t.shape[0] if t.ndim == 1 else None)
    vel = _checks.vectors(vel, "vel", pos.shape[0])
    series, n_out = _per_frame_angular(pos, vel, r_min)
    note = f"{n_out} sphere-frames at the dish centre left out" if n_out else ""
    return _time_average(t, series, "f_cc", note)


def _relative_to_com(pos, vel):
    return pos - pos.mean(axis=1, keepdims=True), vel - vel.mean(axis=1, keepdims=True)


def f_cm_series(pos, vel, *, r_min: float = R_MIN_M) -> np.ndarray:
    """Instantaneous f_cm per frame, Eqs. (7)–(8) before the time average (Hz).

    NaN everywhere for N = 1 (a single sphere is its own centre of mass).
    """
    pos = _checks.vectors(pos, "pos")
    vel = _checks.vectors(vel, "vel", pos.shape[0])
    ps, vs = _relative_to_com(pos, vel)
    return _per_frame_angular(ps, vs, r_min)[0]


def f_cm(t, pos, vel, *, r_min: float = R_MIN_M) -> Estimate:
    """Rotation frequency about the cluster's centre of mass, Eqs. (7)–(8), Hz.

    ``f_cm = (1/2πN) ⟨Σ_i (r_i* × v_i*)_z / |r_i*|²⟩_t`` with ``r_i* = r_i − r_cm``,
    ``v_i* = v_i − v_cm``. For N = 1 every ``r*`` is zero: NaN with that reason.
    A sphere exactly at the centre of mass is left out of that frame's mean.

    Parameters and returns as :func:`f_cc`.
    """
    t = np.asarray(t, dtype=float)
    pos = _checks.vectors(pos, "pos", t.shape[0] if t.ndim == 1 else None)
    vel = _checks.vectors(vel, "vel", pos.shape[0])
    if pos.shape[1] == 1:
        return Estimate.invalid("f_cm undefined for N = 1: the sphere is its own centre of mass")
    ps, vs = _relative_to_com(pos, vel)
    series, n_out = _per_frame_angular(ps, vs, r_min)
    note = f"{n_out} sphere-frames at the centre of mass left out" if n_out else ""
    return _time_average(t, series, "f_cm", note)


def kinetic_energy_series(vel, mass: float) -> np.ndarray:
    """Per-frame mean translational kinetic energy per sphere (J), Eq. (11).

    ``(m/2N) Σ_i |v_i|²`` with all components given (3 or 2).
    """
    vel = _checks.vectors(vel, "vel")
    mass = _checks.positive(mass, "mass")
    return 0.5 * mass * np.mean(np.sum(vel * vel, axis=2), axis=1)


def kinetic_energy(t, vel, mass: float = SPHERE_MASS_KG) -> Estimate:
    """Mean translational kinetic energy per sphere, Eq. (11), J.

    ``E_kin = ⟨(m/2N) Σ_i |v_i|²⟩_t``, velocities in the dish frame.

    Parameters
    ----------
    t : array_like, shape (T,)
        s, uniform.
    vel : array_like, shape (T, N, 3) or (T, N, 2)
        m/s, dish frame.
    mass : float
        Sphere mass in kg.
    """
    t = np.asarray(t, dtype=float)
    vel = _checks.vectors(vel, "vel", t.shape[0] if t.ndim == 1 else None)
    return _time_average(t, kinetic_energy_series(vel, mass), "E_kin")


def rotational_kinetic_energy_series(omega, mass: float, radius: float = SPHERE_RADIUS_M,
                                     inertia: float | None = None) -> np.ndarray:
    """Per-frame mean rotational kinetic energy per sphere (J): ``(I/2N) Σ |ω_i|²``.

    ``I = (2/5) m r_p²`` (solid sphere) unless ``inertia`` (kg m²) is given.
    """
    omega = _checks.vectors(omega, "omega")
    if inertia is None:
        inertia = 0.4 * _checks.positive(mass, "mass") * _checks.positive(radius, "radius") ** 2
    inertia = _checks.positive(inertia, "inertia")
    return 0.5 * inertia * np.mean(np.sum(omega * omega, axis=2), axis=1)


def rotational_kinetic_energy(t, omega, mass: float = SPHERE_MASS_KG,
                              radius: float = SPHERE_RADIUS_M,
                              inertia: float | None = None) -> Estimate:
    """Mean rotational kinetic energy per sphere, ``⟨(I/2N) Σ_i |ω_i|²⟩_t``, J.

    Not in the paper (an extra). ω is the same in the dish and lab frames
    (the dish translates without rotating).
    """
    t = np.asarray(t, dtype=float)
    omega = _checks.vectors(omega, "omega", t.shape[0] if t.ndim == 1 else None)
    return _time_average(t, rotational_kinetic_energy_series(omega, mass, radius, inertia),
                         "rotational E_kin")


def f_hyp(n_spheres, packing="cubic", *, dish_radius: float = DISH_RADIUS_M,
          sphere_radius: float = SPHERE_RADIUS_M,
          drive_frequency: float = DRIVE_FREQUENCY_HZ):
    """Hypocycloid rotation frequency, Eq. (10), Hz.

    A disk of radius ``r_d = √(N/p) r_p`` rolling without slip inside the wall
    of radius R, its centre orbiting at f_d, spins at
    ``f_hyp = (1 − R/r_d) f_d = (1 − √(p/N) R/r_p) f_d`` (Eq. 9–10).

    Parameters
    ----------
    n_spheres : int or array_like
        N (>= 1).
    packing : {'cubic', 'rlp'} or float
        Packing fraction p: cubic π/4, random loose π²/12, or a number in (0, 1].
    dish_radius, sphere_radius : float
        R and r_p in m.
    drive_frequency : float
        f_d in Hz.

    Returns
    -------
    float or ndarray
        Hz (negative: against the drive).
    """
    if isinstance(packing, str):
        if packing not in PACKING_FRACTIONS:
            raise ValueError(f"packing must be one of {sorted(PACKING_FRACTIONS)} or a number, "
                             f"got {packing!r}")
        p = PACKING_FRACTIONS[packing]
    else:
        p = float(packing)
        if not 0 < p <= 1:
            raise ValueError(f"packing fraction must be in (0, 1], got {packing!r}")
    n = np.asarray(n_spheres, dtype=float)
    if np.any(~np.isfinite(n)) or np.any(n < 1):
        raise ValueError(f"n_spheres must be >= 1, got {n_spheres!r}")
    out = (1.0 - np.sqrt(p / n) * dish_radius / sphere_radius) * drive_frequency
    return float(out) if out.ndim == 0 else out


def angular_frequency_from_path(t, xy, *, r_min: float = R_MIN_M,
                                what: str = "path") -> Estimate:
    """Mean rotation frequency of a point about the dish centre from its angle, Hz.

    The angle θ(t) = atan2(y, x) is unwrapped step by step: each step between
    two consecutive valid samples contributes ``Δθ = arg(z_{k+1}/z_k)`` in
    (−π, π] (z = x + iy), so the sum of the steps is the unwrapped angle
    change. No step crosses a gap (a NaN sample), and a sample within
    ``r_min`` of the centre, where the angle is undefined, counts as a gap.
    The result is the mean of ``Δθ/(2π Δt)`` over valid steps, i.e. total
    unwrapped angle over the time spanned by valid steps, with a block-
    averaged error over the step series.

    Parameters
    ----------
    t : array_like, shape (T,)
        s, uniform.
    xy : array_like, shape (T, 2) or (T, ≥2)
        Positions in m relative to the dish centre; NaN where missing.
    r_min : float
        Radius (m) below which the angle is undefined.
    what : str
        Name used in notes.

    Returns
    -------
    Estimate
        Hz; ``n_samples`` = number of steps used.
    """
    t, dt = _checks.time_grid(t)
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[0] != t.size or xy.shape[1] < 2:
        raise ValueError(f"xy must have shape ({t.size}, 2), got {xy.shape}")
    if t.size < 2:
        return Estimate.invalid(f"{what}: one frame only; no step to measure an angle", 0)
    z = xy[:, 0] + 1j * xy[:, 1]
    finite = np.isfinite(z)
    if not finite.any():
        return Estimate.invalid(f"{what}: all frames missing")
    at_centre = finite & (np.abs(np.where(finite, z, 0)) <= r_min)
    good = finite & ~at_centre
    step_ok = good[1:] & good[:-1]
    if not step_ok.any():
        reason = (f"{what}: no two consecutive frames with a defined angle"
                  + (f" ({int(at_centre.sum())} frames at the dish centre)" if at_centre.any() else ""))
        return Estimate.invalid(reason)
    z1 = np.where(step_ok, z[1:], 1.0)
    z0 = np.where(step_ok, z[:-1], 1.0)
    dtheta = np.where(step_ok, np.angle(z1 / z0), np.nan)
    series = dtheta / (2 * math.pi * dt)
    est = block_average(series, dt, min_block_s=MIN_BLOCK_S)
    notes = [est.note]
    if at_centre.any():
        notes.append(f"{int(at_centre.sum())} frames at the dish centre skipped")
    n_gaps = int((~finite).sum())
    if n_gaps:
        notes.append(f"{n_gaps} missing frames; steps across gaps skipped")
    big = np.abs(dtheta[step_ok]) > math.pi / 2
    if big.mean() > 0.01:
        notes.append(f"{100 * big.mean():.1f}% of steps turn by more than pi/2: "
                     "the angle may alias (path passes near the centre)")
    return Estimate(est.value, est.stderr, est.n_samples, est.block_length_s, est.n_blocks,
                    est.tau_int_s, "; ".join(filter(None, notes)))


def com_orbit_frequency(t, pos) -> Estimate:
    """Rotation frequency of the centre of mass about the dish centre, Hz.

    From the unwrapped angle of ``r_cm(t) = (1/N) Σ_i r_i(t)`` (see
    :func:`angular_frequency_from_path`). The paper finds it equals f_d for
    every N (Sec. III C 1): a check of the drive and the frame.

    Parameters
    ----------
    t : array_like, shape (T,)
    pos : array_like, shape (T, N, 3) or (T, N, 2)
    """
    t = np.asarray(t, dtype=float)
    pos = _checks.vectors(pos, "pos", t.shape[0] if t.ndim == 1 else None)
    return angular_frequency_from_path(t, pos[:, :, :2].mean(axis=1), what="centre of mass")


# --------------------------------------------------------------------------
# P(r, N) on the camera's pixel grid and G(r, N)
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class PositionHistogram:
    """P(r, N): probability of a sphere centre in each camera pixel.

    Attributes
    ----------
    P : ndarray, shape (H, W)
        ``counts / n_positions`` (sums to 1 minus the fraction outside the image).
        Row 0 is the top of the image (y up in the dish is row down), as the
        camera and trackpy have it.
    counts : ndarray of int, shape (H, W)
    n_positions : int
        Valid positions histogrammed (sphere-frames).
    n_outside : int
        Positions that fell outside the image.
    px_per_mm : float
    centre_px : tuple of float
        ``(x, y)`` image coordinates of the dish centre (x = column, y = row,
        centre of the top-left pixel at (0, 0)).
    """

    P: np.ndarray
    counts: np.ndarray
    n_positions: int
    n_outside: int
    px_per_mm: float
    centre_px: tuple

    @property
    def shape(self):
        return self.P.shape


def position_histogram(xy, *, shape=CAMERA_SHAPE, px_per_mm: float = CAMERA_PX_PER_MM,
                       centre_px=None) -> PositionHistogram:
    """Histogram positions on the camera pixel grid.

    A dish position (x, y) in m maps to image coordinates
    ``col = cx + 1000 x · px_per_mm``, ``row = cy − 1000 y · px_per_mm`` and
    falls in pixel ``(round(row), round(col))`` (pixel centres at integers).

    Parameters
    ----------
    xy : array_like, shape (..., ≥2)
        Positions in m relative to the dish centre (e.g. ``pos`` (T, N, 3) for
        all spheres, or a tracer's (T, 2)); rows with NaN are skipped.
    shape : (int, int)
        Image (rows, columns); default the paper's 256 × 256.
    px_per_mm : float
        Scale (214 px for the 100 mm dish: 2.14).
    centre_px : (float, float), optional
        ``(x, y)`` image coordinates of the dish centre; default the image
        centre ``((W−1)/2, (H−1)/2)``.

    Returns
    -------
    PositionHistogram
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim < 1 or xy.shape[-1] < 2:
        raise ValueError(f"xy must have shape (..., 2) or (..., 3), got {xy.shape}")
    h, w = (int(shape[0]), int(shape[1]))
    if h < 1 or w < 1:
        raise ValueError(f"shape must be two positive ints, got {shape!r}")
    px_per_mm = _checks.positive(px_per_mm, "px_per_mm")
    if centre_px is None:
        centre_px = ((w - 1) / 2.0, (h - 1) / 2.0)
    cx, cy = float(centre_px[0]), float(centre_px[1])
    flat = xy.reshape(-1, xy.shape[-1])[:, :2]
    flat = flat[np.all(np.isfinite(flat), axis=1)]
    n = flat.shape[0]
    col = np.floor(cx + flat[:, 0] * 1e3 * px_per_mm + 0.5).astype(np.int64)
    row = np.floor(cy - flat[:, 1] * 1e3 * px_per_mm + 0.5).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    counts = np.bincount(row[inside] * w + col[inside], minlength=h * w).reshape(h, w)
    P = counts / n if n else np.full((h, w), np.nan)
    return PositionHistogram(P, counts, int(n), int((~inside).sum()), px_per_mm, (cx, cy))


@dataclass(frozen=True)
class RadialProfile:
    """G(r, N): the azimuthal integral of P, Eq. (5), on rings of the pixel grid.

    Attributes
    ----------
    r_m : ndarray, shape (K,)
        Ring mid radii in m.
    r_edges_m : ndarray, shape (K+1,)
    G : ndarray, shape (K,)
        Probability that a centre lies in each ring (sum of P over the ring's
        pixels); ``ΣG`` is the fraction of positions within ``r_edges_m[-1]``.
    n_pixels : ndarray of int, shape (K,)
        Pixels per ring (whose centre falls in the ring).
    density : ndarray, shape (K,)
        ``G / n_pixels``: the azimuthal mean of the per-pixel probability
        (Eq. 5 read with P per pixel, divided by 2π); flat for a uniform
        distribution.
    """

    r_m: np.ndarray
    r_edges_m: np.ndarray
    G: np.ndarray
    n_pixels: np.ndarray
    density: np.ndarray


def radial_profile(hist: PositionHistogram, *, dr_px: float = 1.0,
                   r_max_px: float | None = None) -> RadialProfile:
    """G(r, N) from P on the pixel grid.

    Our reading of Eq. (5): P(r, φ) is a probability density in the plane,
    so ``G(r) dr = ∫₀^{2π} P(r, φ) r dφ dr`` is the probability of the ring
    [r, r + dr]; on the pixel grid it is the sum of P over the pixels whose
    centre lies in the ring. This G is normalised (ΣG = 1 for data inside the
    dish), grows as r for a uniform distribution (flat G/r), and makes the
    paper's 10⁻⁴ cut meaningful (a per-pixel probability for 1 sphere filling
    the dish is ~3×10⁻⁵, below the cut everywhere). The per-pixel azimuthal
    mean is returned as ``density``.

    Parameters
    ----------
    hist : PositionHistogram
    dr_px : float
        Ring width in pixels (default 1 px = 0.47 mm).
    r_max_px : float, optional
        Outer radius in pixels; default the largest circle about the centre
        that fits in the image.
    """
    if not isinstance(hist, PositionHistogram):
        raise ValueError(f"hist must be a PositionHistogram, got {type(hist).__name__}")
    dr_px = _checks.positive(dr_px, "dr_px")
    h, w = hist.P.shape
    cx, cy = hist.centre_px
    if r_max_px is None:
        r_max_px = min(cx + 0.5, w - 0.5 - cx, cy + 0.5, h - 0.5 - cy)
    r_max_px = _checks.positive(r_max_px, "r_max_px")
    rows, cols = np.mgrid[0:h, 0:w]
    r_px = np.hypot(cols - cx, rows - cy)
    n_rings = int(math.floor(r_max_px / dr_px))
    if n_rings < 1:
        raise ValueError(f"r_max_px = {r_max_px} is smaller than dr_px = {dr_px}")
    ring = np.floor(r_px / dr_px).astype(np.int64)
    sel = ring < n_rings
    P = np.nan_to_num(hist.P)
    G = np.bincount(ring[sel], weights=P[sel], minlength=n_rings)
    npx = np.bincount(ring[sel], minlength=n_rings)
    edges_px = dr_px * np.arange(n_rings + 1)
    scale = 1e-3 / hist.px_per_mm
    with np.errstate(invalid="ignore", divide="ignore"):
        density = np.where(npx > 0, G / np.maximum(npx, 1), np.nan)
    return RadialProfile(0.5 * (edges_px[1:] + edges_px[:-1]) * scale, edges_px * scale,
                         G, npx, density)


def ln_g_grey(G, *, threshold: float = 1e-4, levels: int = 256) -> np.ndarray:
    """Fig. 7's grey mapping of ln G.

    Probabilities below ``threshold`` are set to 0 and get level 0; the rest
    map linearly in ln G from ``ln threshold`` (level 1) to the largest ln G
    of the whole array (level ``levels − 1``). Display with a reversed grey
    map (``cmap='gray_r'``, ``vmin=0, vmax=levels−1``) so that, as in the
    paper, white is low probability and dark high.

    Parameters
    ----------
    G : array_like
        Probabilities (any shape, e.g. (n_N, n_r)).
    threshold : float
        The paper's cut, 10⁻⁴.
    levels : int
        Grey levels (256).

    Returns
    -------
    ndarray of uint8 (levels <= 256) or int, the shape of G
    """
    G = np.asarray(G, dtype=float)
    threshold = _checks.positive(threshold, "threshold")
    if levels < 3:
        raise ValueError(f"levels must be >= 3, got {levels}")
    keep = np.isfinite(G) & (G >= threshold)
    out = np.zeros(G.shape, dtype=np.uint8 if levels <= 256 else np.int64)
    if not keep.any():
        return out
    lo = math.log(threshold)
    hi = float(np.log(G[keep]).max())
    if hi <= lo:
        out[keep] = levels - 1
        return out
    frac = (np.log(G[keep]) - lo) / (hi - lo)
    out[keep] = 1 + np.rint(frac * (levels - 2)).astype(np.int64)
    return out
