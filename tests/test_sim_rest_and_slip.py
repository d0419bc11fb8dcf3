"""Closed forms for a single sphere on a flat bottom: coming to rest, rough support, slip decay.

Each test pins a term that the longer, swirled tests cannot see because
its effect there is below their noise: the cap of the rolling impulse (a
sphere that has stopped must stay stopped), the direction of rolling
friction in the force path (tangential only), the mean of the roughness
(zero), and the viscous slip decay under the implicit shear law.
Tolerances are set from the measured agreement (given beside each
assertion), not from the size of the effect a bug would have.
"""

import numpy as np
import pytest
from scipy.optimize import brentq

from sim import Scene, Simulation, State

R_P = 0.005
G = 9.8
Y = 1.0e5
MU_R = 3.0e-5
GAMMA_S = 20.0
SLIP_RESPONSE = 1.0e-3
ROUGHNESS = 1.0e-5
MASS = 4.0 / 3.0 * np.pi * R_P**3 * 2500.0
INERTIA = 0.4 * MASS * R_P**2
STATIC_OVERLAP = (MASS * G / Y) ** (2.0 / 3.0)   # 25.4 µm

QUIET = {
    "run.initial": "given", "run.relax": 0.0, "run.record": 0.0, "run.n": 1,
    "effects.drive": False, "effects.roughness": False, "effects.wall": False,
    "effects.bottom": "flat",
}


def scene(integrator, treatment="impulse", **fields):
    return Scene().replace(**{"run.integrator": integrator, "contact.shear_treatment": treatment,
                              **QUIET, **fields})


def resting(vel=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0), overlap=STATIC_OVERLAP):
    return State(np.array([[0.0, 0.0, R_P - overlap]]), np.array([vel], float), np.array([omega], float))


# -- a rolling sphere stops where Eq. (4) says, and stays there -----------------


@pytest.mark.parametrize("integrator", ["gear6", "verlet"])
@pytest.mark.parametrize("treatment", ["impulse", "implicit"])
def test_rolling_sphere_stops_at_v0_squared_over_2a_and_stays_at_rest(integrator, treatment):
    """Rolling friction decelerates at a = (5/7) μ_r g / r_p until the sphere stops.

    It then must stop: rolling resistance opposes motion, it never drives
    it, so the stopping distance is v0² / 2a = 1.190 mm and the sphere
    stays there. An impulse that is not capped at the momentum left
    reverses the sphere at the last step and leaves it creeping backwards.
    """
    v0 = 0.01
    a = 5.0 / 7.0 * MU_R * G / R_P
    sim = Simulation(scene(integrator, treatment, **{"effects.rolling": True}),
                     resting(vel=(v0, 0.0, 0.0), omega=(0.0, v0 / R_P, 0.0)))
    sim.advance(round(0.5 / 5e-5))        # 0.5 s; it stops after v0/a = 0.24 s
    at_half = sim.state
    sim.advance(round(0.5 / 5e-5))
    at_one = sim.state
    # measured: 1.19051e-3 (impulse, both integrators; closed form 1.19048e-3),
    # 1.18649e-3 (implicit: its slip response lags the start by ~1 ms)
    tolerance = 1e-4 if treatment == "impulse" else 5e-3
    assert at_one.pos[0, 0] == pytest.approx(v0**2 / (2.0 * a), rel=tolerance)
    # measured: |v| < 1e-130 m/s and no motion at all between 0.5 s and 1 s
    assert abs(at_one.vel[0, 0]) < 1e-12
    assert abs(at_one.pos[0, 0] - at_half.pos[0, 0]) < 1e-12


# -- rolling friction is tangential ---------------------------------------------


@pytest.mark.parametrize("integrator", ["gear6", "verlet"])
@pytest.mark.parametrize("treatment", ["impulse", "implicit", "explicit"])
def test_rolling_friction_does_not_act_on_a_normal_impact(integrator, treatment):
    """A sphere dropped straight down rebounds the same with and without Eq. (4).

    F_r acts along the tangential part of the velocity only; a purely
    normal impact has none, so the rebound speed cannot depend on μ_r.
    """
    drop = resting(vel=(0.0, 0.0, -0.1), overlap=-0.2e-3)   # 0.2 mm above the bottom
    rebound = {}
    for rolling in (False, True):
        sim = Simulation(scene(integrator, treatment, **{"effects.rolling": rolling}), drop)
        sim.advance(round(0.01 / 5e-5))          # the contact lasts ~3 ms
        rebound[rolling] = sim.state.vel[0, 2]
    assert rebound[False] > 0.03                  # it did bounce (e ≈ 0.6 at 0.1 m/s)
    # measured: identical to the last bit
    assert rebound[True] == pytest.approx(rebound[False], rel=1e-12, abs=0.0)


# -- roughness has zero mean ------------------------------------------------------


def _quasi_static_overlap(half_width):
    """Overlap ξ at which the Hertz force averaged over q ~ U(−b, b) carries the weight.

    ⟨Y (ξ + q)^{3/2}⟩ = Y [(ξ+b)^{5/2} − (ξ−b)^{5/2}] / (5b) = m g. The
    force is convex in ξ, so zero-mean roughness lifts the sphere a little
    (ξ/ξ_static = 0.987 for b = 10 µm).
    """
    b = half_width
    mean_force = lambda xi: ((xi + b) ** 2.5 - (xi - b) ** 2.5) / (5.0 * b)  # noqa: E731
    return brentq(lambda xi: mean_force(xi) - STATIC_OVERLAP**1.5, b * 1.0001, 4.0 * STATIC_OVERLAP)


@pytest.mark.parametrize("integrator", ["gear6", "verlet"])
def test_sphere_on_a_rough_bottom_rests_at_the_quasi_static_overlap(integrator):
    """Roughness q ~ U(−10 µm, 10 µm) redrawn every step shifts the mean overlap only by convexity.

    A biased roughness (q of non-zero mean) would move the sphere by the
    bias itself (e.g. +10 µm = 0.4 ξ_static).
    """
    sim = Simulation(scene(integrator, **{"effects.roughness": True, "effects.rolling": False}), resting())
    sim.advance(4000)
    overlaps = []
    for _ in range(2000):
        sim.advance(10)
        overlaps.append(R_P - sim.state.pos[0, 2])
    mean_overlap = np.mean(overlaps)
    expected = _quasi_static_overlap(ROUGHNESS)
    # measured: 0.9817 ξ_static (both integrators) against 0.9869 quasi-static; the
    # rest is the sphere's own jitter (σ = 0.08 ξ_static), itself convex
    assert mean_overlap == pytest.approx(expected, abs=0.02 * STATIC_OVERLAP)
    assert np.allclose(sim.state.pos[0, :2], 0.0)   # vertical noise pushes nowhere sideways


# -- viscous slip decay under the implicit shear law --------------------------


def test_slip_on_the_bottom_decays_exponentially_at_the_implicit_rate_gear6_fifth_order():
    """A resting sphere given a spin slides; below the Coulomb cap the slip decays as e^{−λt}.

    With F = −γ' v_s, γ' = γ_s / (1 + γ_s k h) (the implicit law, k = 1/m +
    r_p²/I for a sphere on an immobile bottom) and v_s = v_x − r_p ω_y, the
    translation and the spin couple to ds/dt = −γ' k s: λ = 981 1/s. The
    error of Gear6 against it falls as dt⁵ (measured 4.99), the order of its
    first-order (spin) corrector together with the second-order one. The
    first 2 ms are a warm-up: Gear starts with zero higher derivatives.
    """
    k = 1.0 / MASS + R_P**2 / INERTIA
    rate = GAMMA_S / (1.0 + GAMMA_S * k * SLIP_RESPONSE) * k

    def max_error(dt):
        sim = Simulation(scene("gear6", "implicit", **{"run.dt": dt, "run.sample_interval": 1000 * dt,
                                                     "effects.rolling": False}),
                         resting(omega=(0.0, 1.0, 0.0)))       # slip 5 mm/s, below μ_s F_n / γ'
        sim.advance(round(2e-3 / dt))
        s = sim.state
        slip0 = s.vel[0, 0] - R_P * s.omega[0, 1]
        chunk = round(0.3e-3 / dt)
        errors = []
        for k_sample in range(1, 11):
            sim.advance(chunk)
            s = sim.state
            slip = s.vel[0, 0] - R_P * s.omega[0, 1]
            errors.append(abs(slip - slip0 * np.exp(-rate * k_sample * chunk * dt)) / abs(slip0))
        return max(errors)

    dts = np.array([3e-5, 2e-5, 1.5e-5])
    errors = np.array([max_error(float(dt)) for dt in dts])
    order = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    # measured: errors 7.5e-10, 1.0e-10, 2.4e-11: order 4.99
    assert errors[0] < 3e-9
    assert order == pytest.approx(5.0, abs=0.3), errors
