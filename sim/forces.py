"""The force kernel: every force and torque on every sphere, in the dish frame.

:func:`make_force_kernel` composes the laws a :class:`sim.laws.Laws` names
into one function. Every contact, between two spheres or of a sphere with a
boundary, goes through the same path (:func:`make_force_kernel`'s
``contact``): relative velocity, normal force, then the tangential law, each
computed once. The numbers (Y, γ, μ, …) travel as a :class:`ForceParams`,
built here by :func:`force_params`, so changing them never recompiles.

Frame: the dish frame, translating with the dish centre (lab position
A(cos ωt, sin ωt)) but not rotating. The bottom and wall are at rest there;
every sphere feels the inertial force −m a_dish = m A ω² (cos ωt, sin ωt, 0)
and no Coriolis force; spins equal the lab spins.

Boundaries act through virtual spheres of the same radius and material
(Sec. II B): with d the distance of the centre from the surface, the overlap
is ξ = r_p − d and the contact normal is the surface normal.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

from sim.contacts import implicit_viscous_coefficient, law, rng_uniform
from sim.laws import BOTTOM_CONTACT, WALL_CONTACT, Laws, relative_velocity
from sim.workspace import D_CONTACTS, D_MAX_OVERLAP, D_MAX_OVERLAP_SPHERE


class ForceParams(NamedTuple):
    """The runtime numbers of the force kernel (SI), derived once from a scene."""

    radius: float        # r_p (m)
    mass: float          # m (kg)
    youngs: float        # Y (kg m^-1/2 s^-2)
    gamma_n: float       # γ_n (kg m^-1/2 s^-1)
    mu_s: float          # μ_s (1)
    gamma_pair: float    # viscous shear coefficient, sphere–sphere (kg/s)
    gamma_wall: float    # the same, sphere–boundary (kg/s)
    roll: float          # μ_r / r_p (1)
    roll_cap: float      # cap of rolling friction per unit speed (kg/s)
    roughness: float     # half-width of the bottom-height noise q (m)
    bowl: float          # a of h(ρ) = a ρ² (1/m)
    dish_radius: float   # R (m)
    drive_acc: float     # A ω² (m/s²)
    omega: float         # ω (rad/s)
    gx: float            # gravity in the dish frame (m/s²)
    gy: float
    gz: float


def slip_compliance(scene) -> tuple[float, float]:
    """How much a unit tangential impulse changes a contact's slip (1/kg).

    k = Σ 1/m + r_p² Σ 1/I over the bodies in contact: (sphere–sphere,
    sphere–boundary). Without spins only the masses count.
    """
    r, m, inertia = scene.geometry.sphere_radius, scene.mass, scene.inertia
    spin_part = r * r / inertia if scene.effects.spin else 0.0
    return 2.0 * (1.0 / m + spin_part), 1.0 / m + spin_part


def force_params(scene) -> ForceParams:
    """The :class:`ForceParams` of a scene."""
    g, c, d = scene.geometry, scene.contact, scene.drive
    r, m = g.sphere_radius, scene.mass
    k_pair, k_wall = slip_compliance(scene)
    h = c.slip_response_time if c.shear_treatment == "implicit" else 0.0
    tilt = math.radians(g.tilt_deg)
    return ForceParams(
        radius=r,
        mass=m,
        youngs=c.youngs,
        gamma_n=c.gamma_n,
        mu_s=c.mu_s,
        gamma_pair=implicit_viscous_coefficient(c.gamma_s, k_pair, h),
        gamma_wall=implicit_viscous_coefficient(c.gamma_s, k_wall, h),
        roll=c.mu_r / r,
        roll_cap=m / h if h > 0 else math.inf,
        roughness=c.roughness,
        bowl=g.bowl_coefficient if scene.effects.bottom == "parabolic" else 0.0,
        dish_radius=g.dish_radius,
        drive_acc=d.amplitude * scene.omega_drive**2,
        omega=scene.omega_drive,
        gx=d.gravity * math.sin(tilt),
        gy=0.0,
        gz=-d.gravity * math.cos(tilt),
    )


@law
def _off_vector(a, b, c, d, e, f):
    """Stands in for a tangential or rolling law that is off (its branch is compiled out)."""
    return 0.0, 0.0, 0.0


@law
def _off_surface(x, y, z, height, bowl):
    """Stands in for a bottom that is off (its branch is compiled out)."""
    return 0.0, 0.0, 1.0, math.inf


@lru_cache(maxsize=None)
def make_force_kernel(laws: Laws):
    """The force kernel of one :class:`sim.laws.Laws`.

    Returns ``compute_forces(pos, vel, spin, t, prm, ws)``, inlined into the
    step loops that call it: positions (m), velocities (m/s), spins (rad/s),
    each (N, 3), dish frame; t (s) sets the drive's phase; ``prm`` a
    :class:`ForceParams`; ``ws`` the :class:`sim.workspace.Workspace`. It
    writes ``ws.force``, ``ws.torque`` (zeroed first), ``ws.diag``, and, when
    friction acts by impulses, the contacts (``ws.contact_ij``,
    ``ws.contact_nf``, ``ws.n_recorded``) for :mod:`sim.impulses`.
    """
    normal = laws.normal
    slip = laws.slip
    SHEAR = laws.shear_force is not None
    shear = laws.shear_force or _off_vector
    ROLLING = laws.rolling_force is not None
    rolling = laws.rolling_force or _off_vector
    RECORD = laws.records_contacts
    SPIN = laws.spin
    PAIRS = laws.pairs
    WALL = laws.wall
    BOTTOM = laws.bottom is not None
    surface = laws.bottom or _off_surface
    ROUGH = laws.roughness
    GRAVITY = laws.gravity
    DRIVE = laws.drive

    @law
    def contact(i, j, nx, ny, nz, overlap, vel, spin, prm, ws):
        """One contact, n from j to i (j < 0: a boundary at rest); returns (F_n, u·n)."""
        ux, uy, uz = relative_velocity(vel, i, j)
        un = ux * nx + uy * ny + uz * nz
        fn = normal(overlap, un, prm.youngs, prm.gamma_n)
        fx = fn * nx
        fy = fn * ny
        fz = fn * nz
        if SHEAR:
            r = prm.radius
            sx, sy, sz = slip(spin, i, j, nx, ny, nz, ux, uy, uz, un, r)
            gamma = prm.gamma_pair if j >= 0 else prm.gamma_wall
            tx, ty, tz = shear(sx, sy, sz, fn, prm.mu_s, gamma)
            if j >= 0:
                fx += tx
                fy += ty
                fz += tz
            else:
                # a boundary's normal and shear forces are added one after the
                # other (the rounding of the kernel this one replaced)
                ws.force[i, 0] += fx
                ws.force[i, 1] += fy
                ws.force[i, 2] += fz
                fx = tx
                fy = ty
                fz = tz
            if SPIN:
                # both bodies feel the same torque (−r_p n) × F_s
                qx = -r * (ny * tz - nz * ty)
                qy = -r * (nz * tx - nx * tz)
                qz = -r * (nx * ty - ny * tx)
                ws.torque[i, 0] += qx
                ws.torque[i, 1] += qy
                ws.torque[i, 2] += qz
                if j >= 0:
                    ws.torque[j, 0] += qx
                    ws.torque[j, 1] += qy
                    ws.torque[j, 2] += qz
        ws.force[i, 0] += fx
        ws.force[i, 1] += fy
        ws.force[i, 2] += fz
        if j >= 0:
            ws.force[j, 0] -= fx
            ws.force[j, 1] -= fy
            ws.force[j, 2] -= fz
        if RECORD:
            k = ws.n_recorded[0]
            ws.contact_ij[k, 0] = i
            ws.contact_ij[k, 1] = j
            ws.contact_nf[k, 0] = nx
            ws.contact_nf[k, 1] = ny
            ws.contact_nf[k, 2] = nz
            ws.contact_nf[k, 3] = fn
            ws.n_recorded[0] = k + 1
        return fn, un

    @law
    def compute_forces(pos, vel, spin, t, prm, ws):
        n = pos.shape[0]
        r = prm.radius
        m = prm.mass
        force = ws.force
        ws.force[:, :] = 0.0
        ws.torque[:, :] = 0.0
        bx = 0.0
        by = 0.0
        bz = 0.0
        if GRAVITY:
            bx += m * prm.gx
            by += m * prm.gy
            bz += m * prm.gz
        if DRIVE:
            phase = prm.omega * t
            bx += m * prm.drive_acc * math.cos(phase)
            by += m * prm.drive_acc * math.sin(phase)
        max_overlap = 0.0
        max_sphere = -1
        contacts = 0
        ws.n_recorded[0] = 0

        if PAIRS:
            diameter = 2.0 * r
            d2max = diameter * diameter
            pair_i = ws.pair_i
            pair_j = ws.pair_j
            for k in range(ws.n_pairs[0]):
                i = pair_i[k]
                j = pair_j[k]
                dx = pos[i, 0] - pos[j, 0]
                dy = pos[i, 1] - pos[j, 1]
                dz = pos[i, 2] - pos[j, 2]
                d2 = dx * dx + dy * dy + dz * dz
                if d2 >= d2max or d2 == 0.0:
                    continue
                dist = math.sqrt(d2)
                overlap = diameter - dist
                contacts += 1
                if overlap > max_overlap:
                    max_overlap = overlap
                    max_sphere = i
                inv_dist = 1.0 / dist
                contact(i, j, dx * inv_dist, dy * inv_dist, dz * inv_dist, overlap, vel, spin,
                        prm, ws)

        wall_reach = max(prm.dish_radius - r, 0.0)
        wall_reach2 = wall_reach * wall_reach
        for i in range(n):
            force[i, 0] += bx
            force[i, 1] += by
            force[i, 2] += bz
            x = pos[i, 0]
            y = pos[i, 1]
            z = pos[i, 2]
            if BOTTOM:
                q = 0.0
                if ROUGH:
                    q = prm.roughness * rng_uniform(ws.rng)
                nx, ny, nz, gap = surface(x, y, z, q, prm.bowl)
                overlap = r - gap
                if overlap > 0.0:
                    contacts += 1
                    if overlap > max_overlap:
                        max_overlap = overlap
                        max_sphere = i
                    fn, un = contact(i, BOTTOM_CONTACT, nx, ny, nz, overlap, vel, spin, prm, ws)
                    if ROLLING:
                        fx, fy, fz = rolling(vel[i, 0] - un * nx, vel[i, 1] - un * ny,
                                             vel[i, 2] - un * nz, fn, prm.roll, prm.roll_cap)
                        force[i, 0] += fx
                        force[i, 1] += fy
                        force[i, 2] += fz
            if WALL:
                # the square root only for spheres within r_p of the wall
                rho2 = x * x + y * y
                if rho2 > wall_reach2:
                    rho = math.sqrt(rho2)
                    overlap = r - (prm.dish_radius - rho)
                    if overlap > 0.0:
                        contacts += 1
                        if overlap > max_overlap:
                            max_overlap = overlap
                            max_sphere = i
                        inv_rho = 1.0 / rho
                        contact(i, WALL_CONTACT, -x * inv_rho, -y * inv_rho, 0.0, overlap, vel,
                                spin, prm, ws)
        ws.diag[D_MAX_OVERLAP] = max_overlap
        ws.diag[D_MAX_OVERLAP_SPHERE] = max_sphere
        ws.diag[D_CONTACTS] = contacts

    return compute_forces
