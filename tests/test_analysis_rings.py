"""Rings of the target pattern on synthetic radial profiles with known contrast."""
import math

import numpy as np
import pytest

from analysis import radial_area_density, ring_formation_n, ring_profile

RP = 0.005
R = np.arange(0.0, 0.05, 0.1e-3) + 0.05e-3


def gaussians(centres, sigma, heights=None):
    heights = np.ones(len(centres)) if heights is None else np.asarray(heights, float)
    return sum(h * np.exp(-(R - c) ** 2 / (2 * sigma ** 2)) for c, h in zip(centres, heights))


def test_two_equal_rings_closed_form_ratio():
    """Two equal Gaussians d apart: trough (midpoint) 2 e^{-d²/8σ²}, peak 1 + e^{-d²/2σ²}."""
    d, sigma = 8.66e-3, 2.2e-3
    prof = ring_profile(R, gaussians([0.0446, 0.0446 - d], sigma), sphere_radius=RP, smooth_m=0.0)
    expected = 2 * math.exp(-d ** 2 / (8 * sigma ** 2)) / (1 + math.exp(-d ** 2 / (2 * sigma ** 2)))
    assert prof.n_rings == 2
    np.testing.assert_allclose(prof.ratio, expected, rtol=0.01)
    np.testing.assert_allclose(prof.radius_m, [0.0446, 0.0446 - d], atol=0.1e-3)


def test_rings_numbered_from_the_wall_and_centre_sphere_left_out():
    centres = [0.0446, 0.0359, 0.0272, 0.0185, 0.0015]   # the last: a centre sphere at 1.5 mm
    widths = [0.8e-3, 1.5e-3, 2.5e-3, 4.0e-3]
    y = sum(np.exp(-(R - c) ** 2 / (2 * w ** 2)) for c, w in zip(centres, widths))
    y += 2.0 * np.exp(-(R - centres[-1]) ** 2 / (2 * 0.5e-3 ** 2))
    prof = ring_profile(R, y, sphere_radius=RP, smooth_m=0.0)
    assert prof.centre_peak
    np.testing.assert_allclose(prof.radius_m, centres[:4], atol=0.5e-3)
    # sharper outer rings: their trough/peak rises monotonically from the wall inward
    assert np.all(np.diff(prof.ratio) > 0)
    assert prof.formed[0] and not prof.formed[-1]


def test_formation_n_from_synthetic_sweep():
    ns = np.array([40, 50, 55, 57, 60, 63, 70, 78])
    # ring k forms at N_k = 45, 55, 60; ring 3 flickers at 50 (must not count)
    n_form = np.array([45, 55, 60])
    ratios = np.where(ns[:, None] >= n_form[None, :], 0.3, 0.8)
    ratios[1, 2] = 0.3
    ratios[0, 1] = np.nan                                  # not found at N = 40
    np.testing.assert_array_equal(ring_formation_n(ns, ratios), [50, 55, 60])
    # a ring not formed at the largest N has no formation N
    ratios[-1, 2] = 0.7
    assert np.isnan(ring_formation_n(ns, ratios)[2])


def test_area_density_of_uniform_disc_is_flat():
    rng = np.random.default_rng(0)
    n = 1_000_000
    r = 0.04 * np.sqrt(rng.uniform(size=n))
    th = rng.uniform(0, 2 * math.pi, n)
    pos = np.stack([r * np.cos(th), r * np.sin(th)], axis=-1)[None]
    rm, dens = radial_area_density(pos, 0.05, bin_m=1e-3)
    inside = (rm > 5e-3) & (rm < 0.039)
    np.testing.assert_allclose(dens[inside], 1 / (math.pi * 0.04 ** 2), rtol=0.06)
    assert np.all(dens[rm > 0.041] == 0)


def test_ring_profile_rejects_bad_input():
    with pytest.raises(ValueError, match="sphere_radius"):
        ring_profile(R, gaussians([0.04], 1e-3), sphere_radius=0.0)
    with pytest.raises(ValueError, match="same length"):
        ring_profile(R, R[:-1], sphere_radius=RP)
