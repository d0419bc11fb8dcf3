"""Independent references: the head-on contact ODE by DOP853, the energy of a state.

Written here from the force law (``shared/MODEL.md`` Eq. 2), not from the
kernel, so the study compares the production integrators with something
that does not share their code.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["restitution_dop853", "conservative_energy"]


def restitution_dop853(speed: float, mass: float, youngs: float, gamma_n: float,
                       clipped: bool = True, rtol: float = 1e-11) -> float:
    """Restitution coefficient of a head-on sphere–sphere impact, DOP853.

    The overlap ξ obeys μ ξ'' = −F with μ = m/2 and
    F = Y ξ^{3/2} + γ_n √ξ ξ' (Eq. 2; ξ' > 0 while approaching), clipped at
    zero when ``clipped`` (a contact never pulls). From ξ = 0, ξ' = ``speed``
    until ξ returns to 0; e = −ξ'(end) / speed.

    Parameters
    ----------
    speed : float
        Relative impact speed (m/s).
    mass : float
        Sphere mass (kg).
    youngs, gamma_n : float
        Y (kg m^-1/2 s^-2), γ_n (kg m^-1/2 s^-1).
    """
    from scipy.integrate import solve_ivp

    mu = 0.5 * mass

    def rhs(_t, y):
        xi, v = y
        root = math.sqrt(max(xi, 0.0))
        force = youngs * root**3 + gamma_n * root * v
        if clipped:
            force = max(force, 0.0)
        return [v, -force / mu]

    def leave(_t, y):
        return y[0]

    leave.terminal, leave.direction = True, -1
    duration = 2.9432 * (mu / youngs) ** 0.4 * speed ** (-0.2)
    # start a hair inside the contact so the exit event is not the start
    y0 = [speed * 1e-9 * duration, speed]
    sol = solve_ivp(rhs, (0.0, 10.0 * duration), y0, method="DOP853", events=leave,
                    rtol=rtol, atol=1e-14 * speed * duration)
    if not sol.t_events[0].size:
        raise RuntimeError(f"the DOP853 impact at {speed} m/s did not end")
    return float(-sol.y_events[0][0][1] / speed)


def conservative_energy(pos: np.ndarray, vel: np.ndarray, mass: float, sphere_radius: float,
                        dish_radius: float, youngs: float) -> float:
    """Kinetic plus Hertz elastic energy (J) of spheres with pair and wall contacts only.

    Elastic energy of a contact of overlap ξ: (2/5) Y ξ^{5/2} (the integral of
    Y ξ^{3/2}); the wall acts through a virtual sphere of the same Y, with
    ξ = ρ + r_p − R.

    Parameters
    ----------
    pos, vel : (N, 3) arrays, m and m/s.
    """
    kinetic = 0.5 * mass * float((vel**2).sum())
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    iu = np.triu_indices(len(pos), 1)
    xi = np.clip(2.0 * sphere_radius - d[iu], 0.0, None)
    rho = np.hypot(pos[:, 0], pos[:, 1])
    xi_wall = np.clip(rho + sphere_radius - dish_radius, 0.0, None)
    elastic = 0.4 * youngs * float((xi**2.5).sum() + (xi_wall**2.5).sum())
    return kinetic + elastic
