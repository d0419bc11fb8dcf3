"""Binary impacts against an independent high-accuracy integration of the contact ODE."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim import Scene
from sim.restitution import impact

Y, GAMMA_N = 1.0e5, 30.0
MASS = 4.0 / 3.0 * np.pi * 0.005**3 * 2500.0


def reference_restitution(speed, reduced_mass, clip=True):
    """e from the head-on contact ODE  μ ξ'' = −(Y ξ^{3/2} + γ_n √ξ ξ'), by DOP853 at rtol 1e-12."""

    def rhs(t, y):
        xi, rate = y
        if xi <= 0:
            return [rate, 0.0]
        f = np.sqrt(xi) * (Y * xi + GAMMA_N * rate)
        if clip:
            f = max(f, 0.0)
        return [rate, -f / reduced_mass]

    def separated(t, y):
        return y[0]

    separated.terminal = True
    separated.direction = -1
    sol = solve_ivp(rhs, (0, 0.1), [1e-14, speed], method="DOP853", rtol=1e-12, atol=1e-16,
                    events=separated, max_step=1e-5)
    return -sol.y_events[0][0][1] / speed, sol.t_events[0][0]


@pytest.mark.parametrize("integrator", ["gear6", "verlet"])
def test_restitution_at_paper_speed_matches_reference(integrator):
    scene = Scene().replace(**{"run.integrator": integrator})
    e_ref, t_ref = reference_restitution(0.1, MASS / 2)
    result = impact(0.1, "sphere", scene)
    # 57 steps per contact: the discrete contact start/end costs ~1e-3 in e
    assert result.restitution == pytest.approx(e_ref, abs=2e-3)
    assert 0.66 < result.restitution < 0.70  # "of the order of 0.67" (paper, Sec. II B)
    assert result.contact_time == pytest.approx(t_ref, abs=2 * scene.run.dt)
    assert result.momentum_error < 1e-12


def test_literal_normal_force_gives_lower_restitution():
    scene = Scene().replace(**{"contact.normal_force": "literal"})
    e_ref, _ = reference_restitution(0.1, MASS / 2, clip=False)
    e = impact(0.1, "sphere", scene).restitution
    assert e == pytest.approx(e_ref, abs=2e-3)
    assert e == pytest.approx(0.672, abs=3e-3)  # MODEL.md's independent value


def test_wall_impact_uses_full_mass():
    e_ref, _ = reference_restitution(0.1, MASS)
    assert impact(0.1, "wall").restitution == pytest.approx(e_ref, abs=2e-3)


def test_restitution_falls_with_speed():
    speeds = [0.01, 0.1, 1.0]
    e = [impact(v).restitution for v in speeds]
    assert e[0] > e[1] > e[2]
    e_ref, _ = reference_restitution(1.0, MASS / 2)
    assert e[2] == pytest.approx(e_ref, abs=5e-3)


@pytest.mark.parametrize("integrator", ["gear6", "verlet"])
@pytest.mark.parametrize("against", ["sphere", "wall"])
def test_hard_impact_at_one_metre_per_second_is_stable(integrator, against):
    scene = Scene().replace(**{"run.integrator": integrator})
    result = impact(1.0, against, scene)
    assert 0.0 < result.restitution < 1.0
    # Hertz: ξ_max = (5 μ v² / 4Y)^(2/5) without damping; damping only lowers it
    mu = MASS / 2 if against == "sphere" else MASS
    assert result.max_overlap < (5 * mu * 1.0**2 / (4 * Y)) ** 0.4


def test_bad_impact_input():
    with pytest.raises(ValueError, match="speed"):
        impact(-1.0)
    with pytest.raises(ValueError, match="against"):
        impact(0.1, "floor")


@pytest.mark.parametrize("slip,coefficient,cap,expected", [
    # sticking: the viscous impulse −c s, below the cap
    ((1e-3, -2e-3, 0.0), 0.5, 1.0, (-5e-4, 1e-3, 0.0)),
    # sliding: along −s with |J| = cap exactly
    ((3.0, 4.0, 0.0), 1.0, 2.0, (-1.2, -1.6, 0.0)),
    # no slip, no normal force (a contact that just closed): nothing, and finite
    ((0.0, 0.0, 0.0), 0.5, 0.0, (0.0, 0.0, 0.0)),
    # no slip, a normal force: nothing
    ((0.0, 0.0, 0.0), 0.5, 1.0, (0.0, 0.0, 0.0)),
])
def test_coulomb_viscous_impulse_against_its_closed_form(slip, coefficient, cap, expected):
    from sim.contacts import coulomb_viscous_impulse

    j = coulomb_viscous_impulse(*slip, coefficient, cap)
    assert np.all(np.isfinite(j))
    assert j == pytest.approx(expected, rel=1e-12, abs=1e-300)
