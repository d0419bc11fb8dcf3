"""Order of convergence of both integrators, measured against DOP853 on a smooth problem.

The problem: one sphere resting on a flat bottom, released 50 % below its
static overlap, oscillates vertically in the Hertz well (period 8.3 ms,
overlap between 0.45 and 1.5 static overlaps: the contact never opens, so
the force Y ξ^{3/2} is smooth along the whole path). The reference is the
same ODE, m ξ'' = m g − √ξ (Y ξ + γ_n ξ'), integrated by scipy's DOP853
at rtol 1e-12 in the overlap ξ itself (not in z, whose round-off would be
1e-16 · 5 mm).

The order is the slope of log(max error) against log(dt) over three step
sizes, from the measured errors, not from the integrators' coefficients.

Gear6 is measured from a warmed-up state: ``Simulation`` starts Gear's
Nordsieck vector with the third to fifth derivatives zero, which puts an
O(dt⁴) error (O(dt²) with velocity-dependent forces) into the first steps
and would hide the order of the scheme itself. The reference therefore
starts from the simulation's state after 4 ms, and the error measures the
steps after it.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim import Scene, Simulation, State

R_P = 0.005
G = 9.8
Y = 1.0e5
MASS = 4.0 / 3.0 * np.pi * R_P**3 * 2500.0
STATIC_OVERLAP = (MASS * G / Y) ** (2.0 / 3.0)

DURATION = 0.04        # s, 4.8 periods
WARMUP = 0.004         # s
SAMPLES = 20


def _max_error(integrator, steps, gamma_n=0.0):
    """Largest |ξ − ξ_ref| / ξ_static over 20 samples after the warm-up, at dt = 0.04 s / steps."""
    dt = DURATION / steps
    scene = Scene().replace(**{
        "run.n": 1, "run.integrator": integrator, "run.dt": dt, "run.initial": "given",
        "run.relax": 0.0, "run.record": 0.0, "run.sample_interval": DURATION,
        "effects.drive": False, "effects.bottom": "flat", "effects.roughness": False,
        "effects.rolling": False, "effects.wall": False, "contact.gamma_n": gamma_n,
    })
    start = State(np.array([[0.0, 0.0, R_P - 1.5 * STATIC_OVERLAP]]), np.zeros((1, 3)), np.zeros((1, 3)))
    sim = Simulation(scene, start)
    warm = round(WARMUP / dt)
    sim.advance(warm)
    s = sim.state
    t_start = warm * dt
    y0 = [R_P - s.pos[0, 2], -s.vel[0, 2]]
    chunk = (steps - warm) // SAMPLES
    times, overlaps = [], []
    for k in range(1, SAMPLES + 1):
        sim.advance(chunk)
        times.append(t_start + k * chunk * dt)
        overlaps.append(R_P - sim.state.pos[0, 2])

    def rhs(t, y):
        xi, rate = y
        return [rate, G - np.sqrt(max(xi, 0.0)) * (Y * xi + gamma_n * rate) / MASS]

    ref = solve_ivp(rhs, (t_start, times[-1]), y0, method="DOP853", rtol=1e-12, atol=1e-22,
                    t_eval=times, max_step=1e-5)
    assert ref.success and ref.y[0].min() > 0.4 * STATIC_OVERLAP      # the contact never opens
    return np.abs(np.asarray(overlaps) - ref.y[0]).max() / STATIC_OVERLAP


def _order(integrator, steps_list, gamma_n=0.0):
    dts = DURATION / np.asarray(steps_list, float)
    errors = np.array([_max_error(integrator, k, gamma_n) for k in steps_list])
    return np.polyfit(np.log(dts), np.log(errors), 1)[0], errors


def test_verlet_is_second_order():
    # dt = 50, 33, 22 µs: at 77 µs Verlet is not yet asymptotic (1.81 from 77 to 50 µs)
    order, errors = _order("verlet", (800, 1200, 1800))
    # measured: 2.00; errors 8.2e-4, 3.7e-4, 1.6e-4 of the static overlap
    assert order == pytest.approx(2.0, abs=0.1), errors


def test_gear6_is_fifth_order_with_c0_three_sixteenths():
    """Gear's six-value corrector for a second-order equation with c₀ = 3/16.

    With Gear's c₀ = 3/20 the scheme is sixth order on forces of the positions
    alone (measured 5.7 over these steps, errors 3–4× smaller); 3/16 (Allen &
    Tildesley's value for forces that also depend on the velocities) costs one
    order there: measured 5.0. So the measured order tells which c₀ is in use.
    """
    order, errors = _order("gear6", (520, 800, 1200))
    # measured: 4.97; errors 1.07e-7, 1.28e-8, 1.67e-9 of the static overlap
    assert order == pytest.approx(5.0, abs=0.3), errors
    assert errors[0] < 2e-7          # far below Verlet's 1.8e-3 at the same dt = 77 µs


def test_gear6_stays_fifth_order_with_velocity_dependent_damping():
    # γ_n = 30 (the paper's): the force depends on the velocity; measured 5.06
    # (errors 4.4e-8, 4.9e-9, 6.4e-10), and 5.0 with c₀ = 3/20 too
    order, errors = _order("gear6", (520, 800, 1200), gamma_n=30.0)
    assert order == pytest.approx(5.0, abs=0.3), errors


def test_verlet_is_first_order_with_velocity_dependent_damping():
    """Velocity Verlet evaluates the damping with the half-step velocity v(t + dt/2).

    That lags the force by dt/2 (the usual DEM choice, see sim.integrators),
    which makes the scheme first order once the force depends on the
    velocity: measured 1.03. A test of the documented behaviour; a kernel
    that predicts the full-step velocity for the damping would be second
    order and should update this test.
    """
    order, errors = _order("verlet", (800, 1200, 1800), gamma_n=30.0)
    assert order == pytest.approx(1.0, abs=0.15), errors     # errors 2.9e-3, 1.9e-3, 1.3e-3
