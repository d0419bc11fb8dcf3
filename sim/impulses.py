"""Shear and rolling friction as impulses after each step (the default treatment).

The viscous branch of Eq. (3) is stiff at the paper's dt: the slip of a
contact decays at the rate λ = γ_s k, with k = Σ 1/m + r_p² Σ 1/I the slip
change per unit tangential impulse, and λ dt = 2.67 (sphere–boundary) or 5.35
(sphere–sphere). An explicit force overshoots above λ dt = 2 (Verlet) or
≈ 0.10 (Gear6: its predictor extrapolates the force's jumps; see
:mod:`sim.integrators`), and flips sign every step up to the Coulomb cap.

Here friction never enters the integrator's force. After each step, with
the velocities and spins the integrator produced (Verlet: the full-step
ones; Gear6: the corrected ones) and the contacts and |F_n| of that step's
force evaluation, every contact receives the impulse that the viscous law
would give over dt if the slip were alone, capped by Coulomb:

    J = −s (1 − e^{−λ dt}) / k,   |J| ≤ μ_s |F_n| dt,

which is exact for a lone viscous contact (the slip decays by e^{−λ dt},
monotonically, for any γ_s) and exact Coulomb sliding when the cap binds.
The contacts are visited one after the other and each sees the velocities
its predecessors left (Gauss–Seidel), so coupled contacts cannot overshoot:
every impulse only removes slip, never reverses it.

Rolling friction, Eq. (4), is the same kind of force (constant magnitude
against the velocity) and is applied the same way: J_r = −v̂ min(μ_r |F_n|
dt / r_p, m |v|), so it can stop a sphere but never reverse it.

For Gear6 the impulse changes the velocity (r1) and spin (w0) only; the
higher derivatives carry the smooth forces. The force and torque arrays of a
step do not include these impulses (adding them as J/dt cost 10 % of a step).
Friction is therefore integrated
to first order in dt, like any impulse scheme; the contact forces it acts
with are not smooth either.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

from sim.contacts import law
from sim.forces import INDEX_MASK, slip_compliance
from sim.laws import Laws


class ImpulseParams(NamedTuple):
    """The runtime numbers of the impulse pass (SI), derived once from a scene."""

    radius: float          # r_p (m)
    mass: float            # m (kg)
    inv_mass: float        # 1/m (1/kg)
    inv_inertia: float     # 1/I (1/(kg m²))
    impulse_pair: float    # (1 − exp(−γ_s k dt)) / k, sphere–sphere (kg): viscous impulse per slip
    impulse_wall: float    # the same, sphere–boundary (kg)
    shear_cap: float       # μ_s dt: the Coulomb cap per unit |F_n| (s)
    rolling_cap: float     # μ_r dt / r_p: the rolling cap per unit |F_n| (s)


def impulse_params(scene) -> ImpulseParams:
    """The :class:`ImpulseParams` of a scene at its time step ``run.dt``."""
    c, r, m = scene.contact, scene.geometry.sphere_radius, scene.mass
    dt = scene.run.dt
    k_pair, k_wall = slip_compliance(scene)
    return ImpulseParams(
        radius=r,
        mass=m,
        inv_mass=1.0 / m,
        inv_inertia=1.0 / scene.inertia,
        # the exact impulse of the viscous law over one step, per unit slip (kg)
        impulse_pair=-math.expm1(-c.gamma_s * k_pair * dt) / k_pair,
        impulse_wall=-math.expm1(-c.gamma_s * k_wall * dt) / k_wall,
        shear_cap=c.mu_s * dt,
        rolling_cap=c.mu_r / r * dt,
    )


@law
def _off_impulse(a, b, c, d, e):
    """Stands in for an impulse law that is off (its branch is compiled out)."""
    return 0.0, 0.0, 0.0


@lru_cache(maxsize=None)
def make_impulse_pass(laws: Laws):
    """The impulse pass of one :class:`sim.laws.Laws`.

    Returns ``apply_impulses(vel, spin, prm, ws)``, inlined into the step
    loops: velocities (m/s) and spins (rad/s), (N, 3), at the end of the
    step, updated in place from the contacts the force kernel recorded in
    ``ws``; ``prm`` an :class:`ImpulseParams`.
    """
    SHEAR = laws.shear_impulse is not None
    shear = laws.shear_impulse or _off_impulse
    ROLLING = laws.rolling_impulse is not None
    rolling = laws.rolling_impulse or _off_impulse
    slip = laws.slip
    SPIN = laws.spin

    @law(key=laws.key)
    def contact_impulse(ux, uy, uz, wx, wy, wz, nx, ny, nz, fn, coefficient, prm):
        """The shear impulse of one contact, pair or boundary (see the force kernel's ``contact``).

        u = v_i − v_j, w = ω_i + ω_j (boundary: v_j = ω_j = 0), n from j to
        i, |F_n| (N), the viscous impulse per unit slip (kg). Returns the
        impulse J on i (N s) and the angular impulse (−r_p n) × J on i, and
        on j too (N m s).
        """
        r = prm.radius
        un = ux * nx + uy * ny + uz * nz
        sx, sy, sz = slip(ux, uy, uz, un, nx, ny, nz, wx, wy, wz, r)
        jx, jy, jz = shear(sx, sy, sz, coefficient, prm.shear_cap * fn)
        return (jx, jy, jz, -r * (ny * jz - nz * jy), -r * (nz * jx - nx * jz),
                -r * (nx * jy - ny * jx))

    @law(key=laws.key)
    def apply_impulses(vel, spin, prm, ws):
        # Pairs, then bottom, then wall contacts: a sphere's bottom and wall
        # impulses touch no other sphere, so this is the Gauss–Seidel order
        # of contacts recorded pair by pair, then sphere by sphere.
        counts = ws.n_recorded
        inv_m = prm.inv_mass
        inv_i = prm.inv_inertia
        wx = 0.0
        wy = 0.0
        wz = 0.0
        if SHEAR:
            ij = ws.contact_ij
            nf = ws.contact_nf
            c = prm.impulse_pair
            for k in range(counts[0]):
                i = ij[k, 0] & INDEX_MASK
                j = ij[k, 1] & INDEX_MASK
                if SPIN:
                    wx = spin[i, 0] + spin[j, 0]
                    wy = spin[i, 1] + spin[j, 1]
                    wz = spin[i, 2] + spin[j, 2]
                jx, jy, jz, qx, qy, qz = contact_impulse(
                    vel[i, 0] - vel[j, 0], vel[i, 1] - vel[j, 1], vel[i, 2] - vel[j, 2],
                    wx, wy, wz, nf[k, 0], nf[k, 1], nf[k, 2], abs(nf[k, 3]), c, prm)
                vel[i, 0] += jx * inv_m
                vel[i, 1] += jy * inv_m
                vel[i, 2] += jz * inv_m
                vel[j, 0] -= jx * inv_m
                vel[j, 1] -= jy * inv_m
                vel[j, 2] -= jz * inv_m
                if SPIN:
                    spin[i, 0] += qx * inv_i
                    spin[i, 1] += qy * inv_i
                    spin[i, 2] += qz * inv_i
                    spin[j, 0] += qx * inv_i
                    spin[j, 1] += qy * inv_i
                    spin[j, 2] += qz * inv_i
        c = prm.impulse_wall
        # The bottom contacts: each sphere has at most one and it touches no
        # other sphere, so they are independent of each other, and their
        # order within the Gauss–Seidel pass does not matter. The velocities
        # and spins of the spheres on the bottom are gathered into rows, the
        # contacts computed in a loop over rows that LLVM vectorises (the
        # arithmetic of each contact unchanged), then scattered back.
        bottom = ws.bottom_i
        bnf = ws.bottom_nf
        uw = ws.bottom_uw
        n_bottom = counts[1]
        if SHEAR or ROLLING:
            for k in range(n_bottom):
                i = bottom[k]
                uw[0, k] = vel[i, 0]
                uw[1, k] = vel[i, 1]
                uw[2, k] = vel[i, 2]
                if SPIN:
                    uw[3, k] = spin[i, 0]
                    uw[4, k] = spin[i, 1]
                    uw[5, k] = spin[i, 2]
        for k in range(n_bottom):
            nx = bnf[0, k]
            ny = bnf[1, k]
            nz = bnf[2, k]
            fn = abs(bnf[3, k])
            ux = uw[0, k]
            uy = uw[1, k]
            uz = uw[2, k]
            if SHEAR:
                if SPIN:
                    wx = uw[3, k]
                    wy = uw[4, k]
                    wz = uw[5, k]
                jx, jy, jz, qx, qy, qz = contact_impulse(ux, uy, uz, wx, wy, wz, nx, ny, nz, fn,
                                                         c, prm)
                ux += jx * inv_m
                uy += jy * inv_m
                uz += jz * inv_m
                if SPIN:
                    uw[3, k] = wx + qx * inv_i
                    uw[4, k] = wy + qy * inv_i
                    uw[5, k] = wz + qz * inv_i
            if ROLLING:
                vn = ux * nx + uy * ny + uz * nz
                jx, jy, jz = rolling(ux - vn * nx, uy - vn * ny, uz - vn * nz,
                                     prm.rolling_cap * fn, prm.mass)
                ux += jx * inv_m
                uy += jy * inv_m
                uz += jz * inv_m
            uw[0, k] = ux
            uw[1, k] = uy
            uw[2, k] = uz
        if SHEAR or ROLLING:
            for k in range(n_bottom):
                i = bottom[k]
                vel[i, 0] = uw[0, k]
                vel[i, 1] = uw[1, k]
                vel[i, 2] = uw[2, k]
                if SPIN:
                    spin[i, 0] = uw[3, k]
                    spin[i, 1] = uw[4, k]
                    spin[i, 2] = uw[5, k]
        if SHEAR:
            index = ws.wall_i
            nf = ws.wall_nf
            for k in range(counts[2]):
                i = index[k]
                if SPIN:
                    wx = spin[i, 0]
                    wy = spin[i, 1]
                    wz = spin[i, 2]
                jx, jy, jz, qx, qy, qz = contact_impulse(
                    vel[i, 0], vel[i, 1], vel[i, 2], wx, wy, wz, nf[k, 0], nf[k, 1], nf[k, 2],
                    abs(nf[k, 3]), c, prm)
                vel[i, 0] += jx * inv_m
                vel[i, 1] += jy * inv_m
                vel[i, 2] += jz * inv_m
                if SPIN:
                    spin[i, 0] += qx * inv_i
                    spin[i, 1] += qy * inv_i
                    spin[i, 2] += qz * inv_i

    return apply_impulses
