"""Closed forms and conservation laws that pin the physics of single terms of the model.

Each test isolates one term (rolling friction, the bowl's normal, the spin
impulse on the second sphere of a pair, the pair list) so that a wrong sign
or a missing term fails it by a wide margin; the tolerances are set from the
measured agreement (given beside each assertion), not from the size of the
effect being tested.

Only the public API is used: :class:`sim.Scene`, :class:`sim.Simulation`
(``advance``, ``state``) and :class:`sim.State`; the one exception is the
pair-list check, which reads the neighbour list through :func:`listed_pairs`.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim import Scene, Simulation, State

R_P = 0.005
G = 9.8
Y = 1.0e5
GAMMA_N = 30.0
MU_S = 0.45
GAMMA_S = 20.0
MU_R = 3.0e-5
MASS = 4.0 / 3.0 * np.pi * R_P**3 * 2500.0
INERTIA = 0.4 * MASS * R_P**2
DT = 5.0e-5
STATIC_OVERLAP = (MASS * G / Y) ** (2.0 / 3.0)   # 25.4 µm

#: No drive, roughness, wall or bottom profile: single terms in isolation.
QUIET = {
    "run.initial": "given", "run.relax": 0.0, "run.record": 0.0,
    "effects.drive": False, "effects.roughness": False, "effects.wall": False,
}
#: Two spheres in free space: no bottom, wall, gravity or drive.
FREE_SPACE = {**QUIET, "effects.bottom": "none", "effects.rolling": False, "effects.gravity": False}

INTEGRATORS = ["gear6", "verlet"]
#: The stable friction treatments (the explicit one chatters at the paper's dt by design).
TREATMENTS = ["impulse", "implicit"]


def scene(n, integrator, treatment="impulse", **fields):
    return Scene().replace(**{"run.n": n, "run.integrator": integrator,
                              "contact.shear_treatment": treatment, **QUIET, **fields})


# -- rolling friction, Eq. (4) -------------------------------------------------


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("treatment", TREATMENTS)
def test_rolling_sphere_decelerates_at_five_sevenths_mu_r_g_over_r(integrator, treatment):
    """A sphere rolling without slip on a level bottom under Eq. (4) alone.

    F_r = μ_r m g / r_p acts at the centre against the velocity; static
    friction at the contact keeps the sphere rolling (v = r_p ω), so
    m a = −F_r + f and I α = −r_p f with a = r_p α give
    a = −F_r / (m + I / r_p²) = −(5/7) μ_r g / r_p = −0.042 m/s².
    """
    v0 = 0.05
    sc = scene(1, integrator, treatment, **{"effects.bottom": "flat", "effects.rolling": True})
    start = State(np.array([[0.0, 0.0, R_P - STATIC_OVERLAP]]), np.array([[v0, 0.0, 0.0]]),
                  np.array([[0.0, v0 / R_P, 0.0]]))        # v + r_p ẑ × ω = 0: rolling
    sim = Simulation(sc, start)
    t, v, spin = [], [], []
    for k in range(1, 31):       # 0.75 s, the sphere slows from 50 to 18.5 mm/s
        sim.advance(500)
        s = sim.state
        t.append(k * 500 * DT)
        v.append(s.vel[0, 0])
        spin.append(s.omega[0, 1])
    t, v, spin = map(np.asarray, (t, v, spin))
    expected = -5.0 / 7.0 * MU_R * G / R_P
    slope, intercept = np.polyfit(t, v, 1)
    # measured: within 1e-12 of the closed form for both integrators and treatments
    assert slope == pytest.approx(expected, rel=1e-6)
    # the first steps build up the constant slip that carries the friction (3e-6 m/s
    # with impulses, 1.7e-5 implicit): the line starts slightly below v0
    assert intercept == pytest.approx(v0, rel=1e-3)
    assert np.abs(v - (intercept + slope * t)).max() < 1e-9          # uniform deceleration
    slip = v - R_P * spin
    # still rolling: a constant creep carries the friction (3.2e-6 m/s impulse,
    # 6.0e-5 m/s implicit, whose response time lets the slip lag)
    assert np.abs(slip).max() < 2e-3 * v0 and np.ptp(slip) < 1e-9
    assert np.all(np.abs(s.vel[0, 1:]) < 1e-12)                       # straight on


# -- the bowl's restoring force ---------------------------------------------


def _bowl_start(a, rho):
    """A sphere at rest touching the bowl z = a ρ² with its static overlap.

    The contact normal passes through the centre, so the contact lies at the
    foot ρ_f of the perpendicular from the centre, where the slope is
    s = 2 a ρ_f and the load m g cos α (tan α = s) gives ξ = (m g cos α / Y)^(2/3).
    Returns the start state and the slope at the foot.
    """
    foot = rho
    for _ in range(60):             # fixed point ρ_f = ρ + (r_p − ξ) sin α(ρ_f)
        slope = 2.0 * a * foot
        cos = 1.0 / np.sqrt(1.0 + slope * slope)
        overlap = (MASS * G * cos / Y) ** (2.0 / 3.0)
        foot = rho + (R_P - overlap) * slope * cos
    z = a * foot**2 + (R_P - overlap) * cos
    return State(np.array([[rho, 0.0, z]]), np.zeros((1, 3)), np.zeros((1, 3))), 2.0 * a * foot


def _initial_radial_acceleration(sc, a, rho):
    """d²ρ/dt² at t = 0 (m/s²) from an even fit ρ(t) = ρ₀ + c₂ t² + c₄ t⁴ over 0.2 s."""
    start, _ = _bowl_start(a, rho)
    sim = Simulation(sc, start)
    t, x = [], []
    for k in range(1, 21):
        sim.advance(200)
        t.append(k * 200 * DT)
        x.append(sim.state.pos[0, 0])
    t, x = np.asarray(t), np.asarray(x)
    c4, c2 = np.linalg.lstsq(np.column_stack([t**4, t**2]), x - rho, rcond=None)[0]
    return 2.0 * c2


@pytest.mark.parametrize("a", [0.04, 0.5])
def test_bowl_normal_and_gap_are_those_at_the_foot_of_the_perpendicular(a):
    """The bottom's normal and gap (``sim.laws.bowl_surface``) against the exact foot.

    A centre placed at distance t along the normal n_f ∝ (−2 a ρ_f ρ̂, 1) of
    the point ρ_f of z = a ρ² + q has its foot of the perpendicular there:
    its normal must be n_f and its gap t. Touching distances (t = r_p, and
    the overlaps of 1 and 4 resting spheres), out to the largest ρ the
    steepest bowl allows (slope 0.05); farther off (t = 1.5 r_p) the gap may
    be too large but never too small (no contact is invented).
    """
    from sim.forces import force_params
    from sim.laws import bowl_surface

    shift = force_params(Scene().replace(**{"geometry.bowl_coefficient": a})).bowl_foot
    q = 2.0e-5
    c, s = np.cos(0.7), np.sin(0.7)        # a ray at 40°: both n_x and n_y are exercised
    worst_n = worst_gap = 0.0
    for foot in (0.0, 0.01, 0.03, 0.05):
        normal = np.array([-2 * a * foot, 1.0]) / np.hypot(2 * a * foot, 1.0)
        for t in (R_P, R_P - STATIC_OVERLAP, R_P - 4 * STATIC_OVERLAP, 1.5 * R_P):
            rho, z = foot + t * normal[0], a * foot**2 + q + t * normal[1]
            nx, ny, nz, gap = bowl_surface(rho * c, rho * s, z, q, a, shift)
            if t > R_P:
                assert gap > t * (1.0 - 1e-8)
                continue
            worst_n = max(worst_n, np.abs([nx - normal[0] * c, ny - normal[0] * s,
                                            nz - normal[1]]).max())
            worst_gap = max(worst_gap, abs(gap - t))
    # measured: 4.1e-6 (normal: the foot taken at the touching distance r_p, so the slope
    # is high by 2 a ξ of itself) and 3.9e-11 m (gap) at a = 0.5, 2.5e-8 and 7e-15 m at
    # a = 0.04; the normal at the centre's ρ instead is off by 2 a r_p s = 2.5e-4 (a = 0.5)
    # and 1.6e-6 (a = 0.04) at ρ = 50 mm, and the series 1 − s²/2 for 1/√(1 + s²) puts
    # 1.2e-8 m into the gap
    assert worst_n < {0.04: 1e-7, 0.5: 8e-6}[a] and worst_gap < 1e-10


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("rolling", [True, False], ids=["rolling", "frictionless"])
def test_bowl_pulls_a_sphere_at_rest_inward_down_its_slope(integrator, rolling):
    """Released at rest on h = a ρ², a sphere accelerates down the slope.

    On the tangent plane at the contact (tan α = s = 2 a ρ_f) gravity's
    component along the slope is g sin α; rolling without slip takes (5/7) of
    it, a frictionless sphere all of it (at rest the curvature adds nothing:
    the centripetal terms vanish with the speed). The horizontal component is
    the radial acceleration: −f g sin α cos α = −f g s / (1 + s²), f = 5/7 or 1.
    For the paper's a = 0.04 1/m at ρ = 30 mm: −16.8 mm/s² rolling,
    −23.5 frictionless (the bowl's normal flipped outward gives +).
    """
    a, rho = 0.04, 0.03
    sc = scene(1, integrator, **{"effects.bottom": "parabolic", "geometry.bowl_coefficient": a,
                                 "effects.rolling": False, "contact.mu_s": MU_S if rolling else 0.0})
    _, slope = _bowl_start(a, rho)
    factor = 5.0 / 7.0 if rolling else 1.0
    expected = -factor * G * slope / (1.0 + slope * slope)
    acc = _initial_radial_acceleration(sc, a, rho)
    # measured: 1.0000010 (frictionless) and 1.000247 (rolling: the impulse
    # friction's start-up slip) of the closed form, both integrators; the
    # normal taken at the centre's ρ instead of the foot ρ_f costs 2 a r_p =
    # 4e-4 of the slope here (measured 0.99960 frictionless)
    assert acc == pytest.approx(expected, rel=5e-4 if rolling else 1e-4)


@pytest.mark.parametrize("integrator", ["verlet"])
def test_bowl_pulls_rolling_sphere_inward_with_implicit_friction(integrator):
    # the force-based friction path (sim.forces) on a tilted normal; the slip
    # response time h = 1 ms makes the first 10 ms lag, +0.8 % in the fit
    a, rho = 0.04, 0.03
    sc = scene(1, integrator, "implicit", **{"effects.bottom": "parabolic",
                                             "geometry.bowl_coefficient": a, "effects.rolling": False})
    _, slope = _bowl_start(a, rho)
    expected = -5.0 / 7.0 * G * slope / (1.0 + slope * slope)
    assert _initial_radial_acceleration(sc, a, rho) == pytest.approx(expected, rel=1.5e-2)


def test_steep_bowl_restoring_force_uses_the_normal_at_the_contact():
    """At the steepest bowl the scene allows the normal must be the one at the contact.

    The contact lies at the foot ρ_f ≈ ρ (1 + 2 a r_p) of the perpendicular;
    the normal at the centre's ρ is low by 2 a r_p = 0.5 % of the slope at
    a = 0.5 1/m (measured 0.99488 of the closed form). Measured with the
    normal at the foot: 0.99987 (a frictionless sphere at ρ = 30 mm).
    """
    a, rho = 0.5, 0.03
    sc = scene(1, "verlet", **{"effects.bottom": "parabolic", "geometry.bowl_coefficient": a,
                               "effects.rolling": False, "contact.mu_s": 0.0})
    _, slope = _bowl_start(a, rho)
    expected = -G * slope / (1.0 + slope * slope)
    assert _initial_radial_acceleration(sc, a, rho) == pytest.approx(expected, rel=5e-4)


# -- pair impacts: angular momentum and the spin of both spheres ----------------


def _angular_momentum(state):
    """Σ m r × v + I ω about the origin (kg m²/s), (3,)."""
    return MASS * np.cross(state.pos, state.vel).sum(axis=0) + INERTIA * state.omega.sum(axis=0)


@pytest.mark.parametrize("integrator, treatment, tolerance", [
    # measured |residual| / angular impulse: 5e-14, 5.3e-6, 2.3e-4, 2.3e-4
    ("verlet", "impulse", 1e-11),
    ("gear6", "impulse", 1e-4),
    ("verlet", "implicit", 2e-3),
    ("gear6", "implicit", 2e-3),
])
def test_angular_momentum_balance_in_an_oblique_spinning_impact(integrator, treatment, tolerance):
    """Angular momentum about the origin in a 3D oblique impact with friction and spins.

    Normal forces are central, so they conserve L = Σ m r × v + I ω. The shear
    impulse J acts on i and −J on j, and (Sec. II B) both spheres receive the
    same angular impulse (−r_p n) × J, so ΔL = (r_i − r_j) × J − 2 r_p n × J
    = −ξ n × J: the model's lever arm is r_p, not the half-distance, so L
    changes by exactly (ξ / r_p) I Δω_i per step (I Δω_i = −r_p n × J). This
    balance is exact for Verlet with impulse friction (the impulses act at the
    positions of the step's force evaluation); the correction itself is
    1.3 % of the angular impulse, and a wrong sign of either spin impulse
    breaks the balance by twice that impulse.
    """
    sc = Scene().replace(**{"run.n": 2, "run.integrator": integrator,
                            "contact.shear_treatment": treatment, **FREE_SPACE})
    shift = np.array([0.01, 0.02, 0.001])       # away from the origin: r × v matters
    pos = np.array([[-0.0052, 0.5 * R_P, 0.0005], [0.0052, -0.5 * R_P, 0.0]]) + shift
    vel = np.array([[0.1, 0.01, 0.0], [-0.1, 0.0, 0.002]])
    spin = np.array([[5.0, -3.0, 20.0], [0.0, 8.0, -4.0]])
    sim = Simulation(sc, State(pos, vel, spin))
    s = sim.state
    l0 = _angular_momentum(s)
    correction = np.zeros(3)
    angular_impulse = 0.0
    previous = s.omega[0].copy()
    touching = 0
    for _ in range(300):
        sim.advance(1)
        s = sim.state
        overlap = max(2.0 * R_P - np.linalg.norm(s.pos[0] - s.pos[1]), 0.0)
        touching += overlap > 0.0
        change = INERTIA * (s.omega[0] - previous)
        previous = s.omega[0].copy()
        correction += overlap / R_P * change
        angular_impulse += np.abs(change).sum()
    assert touching > 40 and np.linalg.norm(s.pos[0] - s.pos[1]) > 2 * R_P   # one whole contact
    drift = _angular_momentum(s) - l0
    assert np.abs(drift).max() > 5e-3 * angular_impulse       # the lever-arm term is there
    assert np.abs(drift - correction).max() < tolerance * angular_impulse
    # and the spins changed by the same angular impulse (the same torque on both)
    assert s.omega[0] - spin[0] == pytest.approx(s.omega[1] - spin[1], rel=1e-9, abs=1e-12)


def _grazing_reference(pos, vel, duration, spin_z=(0.0, 0.0), gamma_s=GAMMA_S):
    """Final velocities (4,) and z spins (2,) of a planar two-sphere impact, by DOP853.

    Eqs. (2) (clipped) and (3) with torques (−r_p n) × F_s on both spheres,
    written out independently of the kernel; rtol 1e-12. ``gamma_s`` is the
    viscous coefficient of Eq. (3).
    """

    def rhs(t, y):
        ri, rj, vi, vj, wi, wj = y[0:2], y[2:4], y[4:6], y[6:8], y[8], y[9]
        out = np.zeros(10)
        out[0:2], out[2:4] = vi, vj
        d = ri - rj
        dist = np.hypot(d[0], d[1])
        overlap = 2.0 * R_P - dist
        if overlap <= 0.0:
            return out
        n = d / dist
        u = vi - vj
        un = u @ n
        fn = max(np.sqrt(overlap) * (Y * overlap - GAMMA_N * un), 0.0)
        w = wi + wj
        slip = u - un * n + R_P * w * np.array([n[1], -n[0]])   # + r_p n × (ω_i + ω_j) ẑ
        speed = np.hypot(slip[0], slip[1])
        shear = -slip / speed * min(MU_S * fn, gamma_s * speed) if speed > 0 else np.zeros(2)
        force = fn * n + shear
        torque = -R_P * (n[0] * shear[1] - n[1] * shear[0])
        out[4:6], out[6:8] = force / MASS, -force / MASS
        out[8] = out[9] = torque / INERTIA
        return out

    y0 = np.r_[pos[0, :2], pos[1, :2], vel[0, :2], vel[1, :2], spin_z[0], spin_z[1]]
    sol = solve_ivp(rhs, (0.0, duration), y0, method="DOP853", rtol=1e-12, atol=1e-15, max_step=2e-5)
    return sol.y[4:8, -1], sol.y[8:10, -1]


@pytest.fixture(scope="module")
def grazing():
    """Impact parameter 0.97 of a diameter at 0.1 m/s: the contact slides throughout.

    Sliding needs tan θ > (7/2) μ_s (1 + e) ≈ 2.65 (θ the angle between the
    relative velocity and n); here tan θ = 4.0.
    """
    b, v = 0.97, 0.1
    half = 0.5 * np.sqrt((2.0 * R_P + 2e-6) ** 2 - (2.0 * b * R_P) ** 2)
    pos = np.array([[-half, b * R_P, 0.0], [half, -b * R_P, 0.0]])
    vel = np.array([[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]])
    duration = 0.01
    return pos, vel, duration, _grazing_reference(pos, vel, duration)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("treatment", TREATMENTS)
def test_grazing_impact_spins_both_spheres_alike(grazing, integrator, treatment):
    """Both spheres of a grazing impact end with the same spin, of the reference's size.

    Reference: ω_z = −4.4747 rad/s on both; a wrong sign of the spin impulse
    on j gives +4.47 on j and changes i's spin and the deflection too.
    """
    pos, vel, duration, (v_ref, w_ref) = grazing
    sc = Scene().replace(**{"run.n": 2, "run.integrator": integrator,
                            "contact.shear_treatment": treatment, **FREE_SPACE})
    sim = Simulation(sc, State(pos, vel, np.zeros((2, 3))))
    sim.advance(round(duration / DT))
    s = sim.state
    assert w_ref[0] == pytest.approx(w_ref[1], rel=1e-12) and w_ref[0] < -4.0
    # measured: spins within 1.3e-4, velocities within 2.4e-6 m/s of the reference
    assert s.omega[:, 2] == pytest.approx(w_ref, rel=1e-3)
    assert s.vel[:, :2].ravel() == pytest.approx(v_ref, abs=2e-5)
    assert np.abs(s.omega[:, :2]).max() < 1e-12 and np.abs(s.vel[:, 2]).max() < 1e-12   # planar


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("treatment", TREATMENTS)
def test_sticking_impact_of_spinning_spheres_matches_the_reference(integrator, treatment):
    """A half-diameter offset impact of spinning spheres: the contact sticks, spins matter.

    The slip r_p n × (ω_i + ω_j) sets the friction here (the spheres start
    with ω_z = 30 and −10 rad/s). The impulse treatment integrates Eq. (3)
    itself; the implicit one integrates Eq. (3) with the viscous coefficient
    γ_s / (1 + γ_s k h), k = 2 (1/m + r_p²/I) (sim.contacts.implicit_viscous_coefficient,
    derived there): each is compared with DOP853 on its own law.
    """
    b, v, spin_z, duration = 0.5, 0.1, (30.0, -10.0), 0.01
    half = 0.5 * np.sqrt((2.0 * R_P + 2e-6) ** 2 - (2.0 * b * R_P) ** 2)
    pos = np.array([[-half, b * R_P, 0.0], [half, -b * R_P, 0.0]])
    vel = np.array([[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]])
    gamma = GAMMA_S
    if treatment == "implicit":
        k = 2.0 * (1.0 / MASS + R_P**2 / INERTIA)
        gamma = GAMMA_S / (1.0 + GAMMA_S * k * 1.0e-3)
    v_ref, w_ref = _grazing_reference(pos, vel, duration, spin_z, gamma)
    sc = Scene().replace(**{"run.n": 2, "run.integrator": integrator,
                            "contact.shear_treatment": treatment, **FREE_SPACE})
    spin = np.array([[0.0, 0.0, spin_z[0]], [0.0, 0.0, spin_z[1]]])
    sim = Simulation(sc, State(pos, vel, spin))
    sim.advance(round(duration / DT))
    s = sim.state
    assert abs(w_ref[0] - spin_z[0]) > 5.0           # friction changed the spins by −10.7 rad/s
    # measured relative errors of the spin change: impulse 5.5e-6 (gear6), 2.9e-6
    # (verlet); implicit 1.0e-4 (gear6), 5.3e-3 (verlet: the damping sees v(t + dt/2))
    tolerance = 1e-4 if treatment == "impulse" else 1.5e-2
    assert s.omega[:, 2] - spin_z == pytest.approx(w_ref - spin_z, rel=tolerance)
    assert s.vel[:, :2].ravel() == pytest.approx(v_ref, abs=3e-4)   # measured ≤ 1.0e-4 m/s


# -- the neighbour list during a dense swirled run -------------------------------


def listed_pairs(sim):
    """The pairs (i < j) in a simulation's neighbour list, as a set.

    The one place these tests read the kernel's work space: the list lives
    in ``pair_i``, ``pair_j`` and ``n_pairs`` on the simulation or on its
    work space (``work`` or ``workspace``).
    """
    holders = (sim, getattr(sim, "work", None), getattr(sim, "workspace", None))
    holder = next(h for h in holders if h is not None and hasattr(h, "pair_i"))
    count = int(np.asarray(holder.n_pairs).ravel()[0])
    i = np.asarray(holder.pair_i)[:count]
    j = np.asarray(holder.pair_j)[:count]
    pairs = {(min(a, b), max(a, b)) for a, b in zip(i.tolist(), j.tolist())}
    assert len(pairs) == count and all(a != b for a, b in pairs)
    return pairs


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_pair_list_holds_every_touching_pair_in_a_swirled_dense_run(integrator):
    # N = 70 swirls as a dense, moving cluster: 18 to 83 touching pairs per sample
    # (N = 78 is almost frozen, N = 60 a loose swarm with 3 to 35)
    n = 70
    sc = Scene().replace(**{"run.n": n, "run.integrator": integrator, "run.relax": 0.0,
                            "run.record": 0.0, "run.seed": 5})
    sim = Simulation(sc)
    rebuilt = 0
    last = None
    checked = 0
    for _ in range(25):                 # 1.25 s of the full swirled scene, sampled every 50 ms
        sim.advance(1000)
        pos = sim.state.pos
        d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
        i, j = np.nonzero(np.triu(d < 2.0 * R_P, k=1))
        touching = set(zip(i.tolist(), j.tolist()))
        listed = listed_pairs(sim)
        assert touching <= listed, sorted(touching - listed)
        checked += len(touching)
        rebuilt += listed != last
        last = listed
    assert checked > 500                            # dense: many contacts were checked
    assert rebuilt > 10                             # the list was rebuilt along the way
