"""Initial states on the dish bottom: feasibility checked by brute force, not
by the packer's own check."""

import itertools
import math

import numpy as np
import pytest

from sim.packing import (PAPER_MAX_SPHERES, add_sphere_at_wall,
                         initial_positions, max_spheres)

R, RP, GAP = 0.05, 0.005, 1e-6
D_MIN = 2 * RP + GAP          # smallest allowed centre distance, m
R_MAX = R - RP - GAP          # largest allowed |r| of a centre, m


def assert_feasible(xy, n, *, dish_radius=R, sphere_radius=RP, gap=GAP):
    """Every pair and every sphere checked with plain Python loops."""
    assert xy.shape == (n, 2)
    assert np.all(np.isfinite(xy))
    d_min = 2 * sphere_radius + gap
    r_max = dish_radius - sphere_radius - gap
    for x, y in xy:
        assert math.hypot(x, y) <= r_max
    for (x1, y1), (x2, y2) in itertools.combinations(xy.tolist(), 2):
        assert math.hypot(x1 - x2, y1 - y2) >= d_min


def test_max_spheres_paper_geometry():
    assert max_spheres(R, RP) == 78 == PAPER_MAX_SPHERES
    # any absolute size at the paper's ratio
    assert max_spheres(0.1, 0.01) == 78


def test_max_spheres_other_geometry_is_oler_bound():
    # Oler: n <= (2/sqrt3) pi rho^2 + pi rho + 1, rho = (R - r - gap)/(2r + gap)
    rho = (0.02 - 0.005) / 0.01
    assert max_spheres(0.02, 0.005, 0.0) == math.floor(
        2 / math.sqrt(3) * math.pi * rho**2 + math.pi * rho + 1)
    # a dish exactly one sphere wide holds one sphere
    assert max_spheres(0.005, 0.005, 0.0) == 1


def test_every_n_up_to_78_is_feasible():
    for n in range(1, 79):
        assert_feasible(initial_positions(n), n)


def test_deterministic_per_seed_and_seeds_differ():
    for n in (1, 5, 40, 70, 78):
        a = initial_positions(n, seed=7)
        b = initial_positions(n, seed=7)
        c = initial_positions(n, seed=8)
        np.testing.assert_array_equal(a, b)
        assert np.abs(a - c).max() > 1e-4, n
    # the result is a copy: mutating it does not change the next call
    a[:] = 0.0
    assert np.abs(initial_positions(78, seed=7)).max() > 0.04


def test_dense_states_for_other_seeds():
    for n in (75, 76, 77, 78):
        for seed in (1, 2):
            assert_feasible(initial_positions(n, seed=seed), n)


def test_small_n_spread_over_the_dish():
    # 10 spheres from 200 seeds: centres drawn uniformly over the allowed
    # disc put a fraction (r1/r0)^2 inside radius r1.
    r = np.concatenate([np.hypot(*initial_positions(10, seed=s).T)
                        for s in range(200)])
    assert np.mean(r < R_MAX / 2) == pytest.approx(0.25, abs=0.03)


def test_other_geometry_and_gap():
    # ratio 4: the best known packing holds 11 (OEIS A023393)
    for n in range(1, 12):
        assert_feasible(initial_positions(n, dish_radius=0.02, seed=3),
                        n, dish_radius=0.02)
    xy = initial_positions(60, gap=2e-4)
    assert_feasible(xy, 60, gap=2e-4)


def test_79_raises_and_names_78():
    with pytest.raises(ValueError, match=r"\b78\b") as err:
        initial_positions(79)
    assert "n" in str(err.value) and "79" in str(err.value)


@pytest.mark.parametrize("bad", [0, -3, 2.5, 3.0, True, "3", None])
def test_bad_n_raises(bad):
    with pytest.raises(ValueError, match="n must"):
        initial_positions(bad)


@pytest.mark.parametrize("kwargs, field", [
    ({"dish_radius": 0.0}, "dish_radius"),
    ({"dish_radius": float("nan")}, "dish_radius"),
    ({"sphere_radius": -0.005}, "sphere_radius"),
    ({"gap": -1e-6}, "gap"),
    ({"dish_radius": 0.004}, "dish_radius"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
])
def test_bad_geometry_raises(kwargs, field):
    with pytest.raises(ValueError, match=field):
        initial_positions(3, **kwargs)


def test_unpackable_n_below_bound_raises():
    # ratio 4: Oler allows 13, the best known packing holds 11
    assert max_spheres(0.02, 0.005) == 13
    with pytest.raises(ValueError, match="could not be packed"):
        initial_positions(13, dish_radius=0.02)


def farthest_free_radius_brute_force(xy, n_angles=3600, n_radii=4000):
    """Largest |r| of a free point, by scanning rays from the centre."""
    phi = np.linspace(0, 2 * np.pi, n_angles, endpoint=False)
    best = -1.0
    for rad in np.linspace(R_MAX, 0.0, n_radii):
        pts = rad * np.stack([np.cos(phi), np.sin(phi)], axis=1)
        dmin = np.min(np.linalg.norm(pts[:, None] - xy[None], axis=2), axis=1)
        if np.any(dmin >= D_MIN):
            return rad
    return best


def test_add_sphere_goes_to_the_wall_while_there_is_room():
    xy = initial_positions(5, seed=1)
    new = add_sphere_at_wall(xy, seed=1)
    np.testing.assert_array_equal(new[:5], xy)           # others untouched
    assert math.hypot(*new[5]) == pytest.approx(R_MAX, abs=1e-9)
    # touches an existing sphere if one is near the wall, else anywhere
    assert_feasible(new, 6)


def test_add_sphere_finds_the_farthest_free_point():
    # A full ring of 28 at the wall leaves no wall room; the new sphere goes
    # to the largest free |r|, checked against a brute-force ray scan.
    xy = np.zeros((0, 2))
    for k in range(40):
        xy = add_sphere_at_wall(xy, seed=k)
    new = add_sphere_at_wall(xy, seed=99)
    np.testing.assert_array_equal(new[:40], xy)
    brute = farthest_free_radius_brute_force(xy, n_angles=2000, n_radii=2000)
    r_new = math.hypot(*new[40])
    assert r_new < R_MAX - 1e-3                             # the wall is full
    assert r_new >= brute - 1e-9                            # nothing farther is free
    # the scan's angular step (0.1 mm at 35 mm) hides narrow free wedges, so
    # it may see free space only a little deeper than the exact answer
    assert r_new <= brute + 5e-4


def test_add_sphere_protocol_from_1_to_78():
    xy = np.zeros((0, 2))
    moved_at = []
    for n in range(1, 79):
        old = xy
        xy = add_sphere_at_wall(old, seed=n)
        assert_feasible(xy, n)
        if not np.array_equal(xy[:-1], old):
            moved_at.append(n)
            # room was made by a relaxation: nobody jumps across the dish
            assert np.abs(xy[:-1] - old).max() < 2 * RP
    # the first ring (28 at the wall) goes in without moving anybody
    assert min(moved_at, default=79) > 28
    with pytest.raises(ValueError, match=r"\b78\b"):
        add_sphere_at_wall(xy)


def test_add_sphere_to_a_dense_random_state():
    xy = initial_positions(70, seed=4)
    for n in range(71, 79):
        old = xy
        xy = add_sphere_at_wall(old, seed=n)
        assert_feasible(xy, n)
        assert np.abs(xy[:-1] - old).max() < 2 * RP


def test_add_sphere_bad_input():
    with pytest.raises(ValueError, match="shape"):
        add_sphere_at_wall(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        add_sphere_at_wall(np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="not a feasible"):
        add_sphere_at_wall(np.zeros((2, 2)))                 # two at one spot
    with pytest.raises(ValueError, match="not a feasible"):
        add_sphere_at_wall(np.array([[R, 0.0]]))            # in the wall


def test_large_dish_is_packed_feasibly_and_per_seed():
    # beyond the relaxation's reach: the seeded lattice packer, checked pair by pair
    n = 600
    radius = 0.05 * (n / 78) ** 0.5          # the area fraction of 78 in the paper's dish
    a = initial_positions(n, dish_radius=radius, seed=5)
    assert_feasible(a, n, dish_radius=radius)
    np.testing.assert_array_equal(a, initial_positions(n, dish_radius=radius, seed=5))
    b = initial_positions(n, dish_radius=radius, seed=6)
    assert np.abs(np.sort(a[:, 0]) - np.sort(b[:, 0])).max() > 1e-4
    # spread over the whole dish, not a patch of it
    assert np.hypot(*a.T).max() > 0.9 * (radius - RP)
