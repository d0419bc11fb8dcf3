"""Orbit estimators against constructed cases whose answer is known in closed form."""
import math

import numpy as np
import pytest

from analysis import (com_loop, com_orbit_frequency, f_cm, path_shape, per_sphere_f_cc,
                      result_record, single_sphere_states)
from analysis.observables import R_STAR_MIN_RADII

FD = 1.5
W = 2 * math.pi * FD
DT = 0.02
RP = 0.005


def _grid(seconds):
    return np.arange(0.0, seconds, DT)


def _stack(xy):
    """(T, N) complex → (T, N, 3) with z = 0."""
    return np.stack([xy.real, xy.imag, np.zeros(xy.shape)], axis=-1)


def rigid_cluster_on_offset_loop(t, offsets, rho, big_d, slow_hz, phase0=0.3):
    """Spheres at fixed offsets (no rotation) from a centre of mass that runs on an
    f_d loop of radius rho about an offset big_d that turns slowly at slow_hz."""
    c = big_d * np.exp(2j * math.pi * slow_hz * t) + rho * np.exp(1j * (W * t + phase0))
    dc = (2j * math.pi * slow_hz * big_d * np.exp(2j * math.pi * slow_hz * t)
          + 1j * W * rho * np.exp(1j * (W * t + phase0)))
    z = c[:, None] + offsets[None, :]
    v = np.broadcast_to(dc[:, None], z.shape)
    return _stack(z), _stack(v)


def test_com_loop_off_centre_gives_fd_and_loop_radius():
    t = _grid(60.0)
    offsets = np.array([0.0, 0.01, -0.01, 0.01j, -0.01j])  # centre of mass at the cluster centre
    rho, big_d = 0.4e-3, 1.2e-3  # the loop never encloses the dish centre
    pos, _ = rigid_cluster_on_offset_loop(t, offsets, rho, big_d, slow_hz=0.05)
    old = com_orbit_frequency(t, pos)
    assert abs(old.value - 0.05) < 0.02        # the winding about the dish centre sees the offset
    loop = com_loop(t, pos, drive_frequency=FD)
    assert loop.frequency.value == pytest.approx(FD, abs=2e-3)
    assert loop.loop_radius_m == pytest.approx(rho, rel=0.02)
    assert loop.offset_rms_m == pytest.approx(big_d, rel=0.05)


def test_com_loop_radius_is_zero_without_an_fd_motion():
    t = _grid(30.0)
    pos = _stack(np.broadcast_to((3e-3 * np.exp(2j * math.pi * 0.1 * t))[:, None], (t.size, 2))
                 + np.array([0.0, 0.01]))
    assert com_loop(t, pos, drive_frequency=FD).loop_radius_m < 2e-5


def hexagon_with_centre_sphere(t, omega_s, jiggle, rng):
    """Six spheres 2 r_p from the centre of mass, rotating at omega_s, and a centre sphere
    that jiggles by `jiggle` (m) about it: the middle of N = 7's hexagon."""
    ang = omega_s * t[:, None] + np.arange(6)[None, :] * math.pi / 3
    ring = 2 * RP * np.exp(1j * ang)
    vring = 1j * omega_s * ring
    centre = jiggle * (rng.standard_normal(t.size) + 1j * rng.standard_normal(t.size))
    vcentre = jiggle / DT * (rng.standard_normal(t.size) + 1j * rng.standard_normal(t.size))
    # keep the centre of mass exactly on the centre sphere's mean position: shift the ring
    z = np.concatenate([ring + centre[:, None] * 0, centre[:, None]], axis=1)
    v = np.concatenate([vring, vcentre[:, None]], axis=1)
    return _stack(z), _stack(v)


def test_f_cm_with_minimum_r_star_ignores_the_centre_sphere():
    rng = np.random.default_rng(1)
    t = _grid(40.0)
    omega_s = 2 * math.pi * 0.2
    pos, vel = hexagon_with_centre_sphere(t, omega_s, 4e-6, rng)
    # the six outer spheres turn at omega_s about the centre of mass (which the centre
    # sphere's jiggle moves by < 1 um): f_cm = omega_s / 2 pi with the centre sphere out
    good = f_cm(t, pos, vel, r_min=R_STAR_MIN_RADII * RP)
    assert good.value == pytest.approx(omega_s / (2 * math.pi), rel=1e-3)
    noisy = f_cm(t, pos, vel)
    assert noisy.stderr > 20 * max(good.stderr, 1e-6)
    rec = result_record(t, pos, vel, sphere_radius=RP)
    assert rec["fcm"] == pytest.approx(good.value, rel=1e-9)
    assert rec["fcm_all"] == pytest.approx(noisy.value, rel=1e-9)


def test_per_sphere_f_cc_of_a_translating_cluster_winds_only_where_its_circle_encloses_centre():
    """A rigid cluster translating (no spin) on a circle of radius rho at f_d: sphere i at
    offset b_i moves on a circle of radius rho about b_i, which encloses the dish centre
    (winding at f_d) iff |b_i| < rho, else winds 0 on average. N = 4 in the issue."""
    t = _grid(40.0)
    rho = 5 * 9.53e-3 / 7
    offsets = np.array([2e-3, -3e-3j, 12e-3, -11e-3 + 4e-3j])
    z = offsets[None, :] + rho * np.exp(1j * W * t)[:, None]
    v = np.broadcast_to((1j * W * rho * np.exp(1j * W * t))[:, None], z.shape)
    ps = per_sphere_f_cc(_stack(z), _stack(v))
    expected = np.where(np.abs(offsets) < rho, FD, 0.0)
    np.testing.assert_allclose(ps.f_cc, expected, atol=0.01)
    # mean radius of a circle of radius rho about b (|b| < rho) is not |b|; check the far ones
    far = np.abs(offsets) > rho
    np.testing.assert_allclose(ps.r_mean_m[far], np.abs(offsets[far]), rtol=0.2)


def test_per_sphere_f_cc_of_spheres_on_circles_and_their_spread():
    t = _grid(20.0)
    radii = np.linspace(5e-3, 45e-3, 41)
    freqs = 0.1 - 2.0 * radii          # Hz: falls with radius (wall layer vs interior)
    z = radii[None, :] * np.exp(2j * math.pi * freqs[None, :] * t[:, None])
    v = 2j * math.pi * freqs[None, :] * z
    ps = per_sphere_f_cc(_stack(z), _stack(v))
    np.testing.assert_allclose(ps.f_cc, freqs, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ps.r_mean_m, radii, rtol=1e-9)
    assert ps.corr_r == pytest.approx(-1.0, abs=1e-9)
    # uniform values on [a, b]: the 16-84 % half-range is 0.683 (b - a) / 2
    span = freqs.max() - freqs.min()
    assert ps.spread == pytest.approx(0.6827 * span / 2, rel=0.03)
    # 41 equally spaced values: the 2.5 / 50 / 97.5 % quantiles (linear interpolation)
    lo = freqs.min()
    np.testing.assert_allclose(ps.quantiles, [lo + 0.025 * span, lo + 0.5 * span,
                                              lo + 0.975 * span], rtol=1e-9)


def test_path_shape_circle_has_a_loop_every_period_and_no_curvature_change():
    t = _grid(20.0)
    z = 6.8e-3 * np.exp(1j * W * t)
    s = path_shape(t, np.column_stack([z.real, z.imag]), drive_frequency=FD)
    assert s.loop_fraction == 1.0
    assert s.curvature_changes_per_period == 0.0


def test_path_shape_wavy_path_without_loops():
    """z = R e^{iΩt} + a e^{iωt}: curvature ∝ R²Ω³ + a²ω³ + RaΩω(ω+Ω) cos((ω−Ω)t), which
    changes sign twice per relative period when RaΩω(ω+Ω) > R²Ω³ + a²ω³; no loop while
    aω < RΩ. Per drive period: 2 (ω − Ω)/ω sign changes."""
    t = np.arange(0.0, 40.0, 0.002)  # fine sampling: the closed form is for the continuous path
    big_r, a, om = 20e-3, 1e-3, W / 10
    z = big_r * np.exp(1j * om * t) + a * np.exp(1j * W * t)
    s = path_shape(t, np.column_stack([z.real, z.imag]), drive_frequency=FD)
    assert s.loop_fraction == 0.0
    assert s.curvature_changes_per_period == pytest.approx(2 * (W - om) / W, abs=0.05)


def test_single_sphere_states_wall_then_locked():
    rng = np.random.default_rng(3)
    t = _grid(60.0)
    wall = t < 25.0
    # wall state: chords between r = 10 and 45 mm, about 0.5 Hz about the centre
    r_wall = 27e-3 + 17e-3 * np.sin(2 * math.pi * 0.9 * t + rng.uniform())
    z = np.where(wall, r_wall * np.exp(2j * math.pi * 0.5 * t), 6.8e-3 * np.exp(1j * W * t))
    st = single_sphere_states(t, np.column_stack([z.real, z.imag]), dish_radius=0.05,
                              drive_frequency=FD)
    periods_wall = math.ceil(25.0 * FD)
    assert st.locked_fraction == pytest.approx(1 - periods_wall / st.locked.size, abs=1.5 / st.locked.size)
    assert st.first_locked_s == pytest.approx(25.0, abs=1 / FD)
    assert st.f_locked == pytest.approx(FD, rel=1e-3)
    assert st.r_locked_m == pytest.approx(6.8e-3, rel=1e-6)
    assert st.f_wall == pytest.approx(0.5, abs=0.05)


def test_orbit_estimators_reject_bad_input():
    t = _grid(4.0)
    with pytest.raises(ValueError, match="window_periods"):
        com_loop(t, np.zeros((t.size, 2, 3)), window_periods=0)
    with pytest.raises(ValueError, match="xy"):
        path_shape(t, np.zeros((t.size + 1, 2)))
    with pytest.raises(ValueError, match="dish_radius"):
        single_sphere_states(t, np.zeros((t.size, 2)), dish_radius=-1.0)


def test_one_frame_has_no_period_but_no_error():
    # a record of one sample (t = [0]) has no time step: every per-period measure is empty,
    # not a crash deep inside (int(NaN))
    t = np.array([0.0])
    pos = np.array([[[0.01, 0.0, 0.005], [-0.01, 0.0, 0.005]]])
    loop = com_loop(t, pos)
    assert not loop.frequency.ok and math.isnan(loop.loop_radius_m)
    assert path_shape(t, pos[:, 0, :2]).n_periods == 0
    states = single_sphere_states(t, pos[:, 0, :2], dish_radius=0.05)
    assert states.locked.size == 0 and math.isnan(states.locked_fraction)
