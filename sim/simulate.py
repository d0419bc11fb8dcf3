"""Running a scene: the :class:`Simulation` state machine and :func:`simulate`.

The equations are integrated in the dish frame (see :mod:`sim.forces`), so
everything stored is already in the frame the paper reports: positions
relative to the dish centre, velocities relative to the dish.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.contacts import implicit_viscous_coefficient, seed_state
from sim.forces import (
    N_DIAG,
    N_PARAMS,
    P_BOWL,
    P_DISH_RADIUS,
    P_DRIVE_ACC,
    P_GAMMA_N,
    P_GAMMA_PAIR,
    P_GAMMA_WALL,
    P_GX,
    P_GY,
    P_GZ,
    P_DT,
    P_IMPULSE_PAIR,
    P_IMPULSE_WALL,
    P_INERTIA,
    P_MASS,
    P_MU_S,
    P_OMEGA,
    P_RADIUS,
    P_ROLL,
    P_ROLL_CAP,
    P_ROUGHNESS,
    P_YOUNGS,
    EffectFlags,
)
from sim.initial import STATE_COLUMNS, check_initial_state, load_state  # noqa: F401 (re-exported)
from sim.integrators import (
    OK,
    OVERLAP_TOO_LARGE,
    PAIR_LIST_FULL,
    STATUS_TEXT,
    make_advance,
    make_force_evaluator,
    state_size,
)
from sim.neighbours import PAIRS_PER_SPHERE, build_pairs_into, cell_capacity
from sim.scene import Scene, SceneError

#: The neighbour-list skin as a fraction of the sphere radius.
SKIN_FRACTION = 0.2
#: A run is declared unstable beyond this speed (m/s); the dish itself moves
#: at 0.09 m/s.
MAX_SPEED = 10.0
#: ... or beyond this multiple of the largest overlap a head-on impact at
#: MAX_SPEED can make (:func:`overlap_limit`) ...
OVERLAP_MARGIN = 1.5
#: ... and never beyond this fraction of r_p: at ξ = r_p a wall contact reaches
#: the sphere's centre (its normal flips), and Hertz's small-strain law is far
#: past its use. With the paper's Y this is the limit that holds (an impact at
#: 10 m/s would compress the contact beyond r_p); a head-on impact reaches
#: 0.5 r_p at about 6 m/s (sphere–sphere) or 4 m/s (wall).
GEOMETRIC_OVERLAP_FRACTION = 0.5


def overlap_limit(scene: Scene, speed: float = MAX_SPEED) -> float:
    """Largest overlap (m) of a run whose spheres move at most at ``speed`` (m/s).

    With the force Y ξ^{3/2}, a head-on impact of reduced mass μ at relative
    speed v stops at ½ μ v² = (2/5) Y ξ^{5/2}, ξ_max = (5 μ v² / (4 Y))^{2/5};
    damping only lowers it. Two spheres at up to ``speed`` meet at up to
    2 ``speed`` with μ = m/2 (a wall, μ = m at ``speed``, overlaps less):
    ξ_max = (5 m speed² / (2 Y))^{2/5}. The limit is OVERLAP_MARGIN times that,
    at most GEOMETRIC_OVERLAP_FRACTION r_p.
    """
    xi = (5.0 * scene.mass * speed * speed / (2.0 * scene.contact.youngs)) ** 0.4
    return min(OVERLAP_MARGIN * xi, GEOMETRIC_OVERLAP_FRACTION * scene.geometry.sphere_radius)


class InstabilityError(RuntimeError):
    """The integration became numerically unstable; says where and when."""

    def __init__(self, reason: str, step: int, time_s: float, sphere: int, saved: str | None = None):
        self.reason = reason
        self.step = step
        self.time_s = time_s
        self.sphere = sphere
        self.saved = saved
        where = f"; the samples recorded so far are kept in {saved}" if saved else ""
        reason, advice = _INSTABILITY_ADVICE.get(reason, (reason, _DEFAULT_ADVICE))
        super().__init__(
            f"numerical instability at step {step} (t = {time_s:.6f} s), sphere {sphere}: "
            f"{reason}{where}. {advice}"
        )


_DEFAULT_ADVICE = "Reduce run.dt or check the contact parameters."
# what each stop of the step loop means, and what to do about it
_INSTABILITY_ADVICE = {
    STATUS_TEXT[OVERLAP_TOO_LARGE]: (
        "an overlap exceeds the largest a head-on impact at the speed limit can make "
        f"({OVERLAP_MARGIN:g} × the Hertz overlap at {MAX_SPEED:g} m/s, at most "
        f"{GEOMETRIC_OVERLAP_FRACTION:g} r_p; sim.simulate.overlap_limit)",
        "Spheres met faster than the contact law allows (contact.youngs too soft for the "
        "speeds, or an initial state moving too fast), or the integration went unstable "
        "(check run.dt against sim.stability)."),
    STATUS_TEXT[PAIR_LIST_FULL]: (
        STATUS_TEXT[PAIR_LIST_FULL],
        "Check run.n and the initial state (spheres piled beyond a monolayer)."),
}


@dataclass(frozen=True)
class State:
    """Positions (m), velocities (m/s) and spins (rad/s), each (N, 3), dish frame."""

    pos: np.ndarray
    vel: np.ndarray
    omega: np.ndarray

    def __post_init__(self) -> None:
        for name in ("pos", "vel", "omega"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.ndim != 2 or a.shape[1] != 3:
                raise ValueError(f"State.{name} has shape {a.shape}: must be (N, 3)")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"State.{name} contains non-finite values")
            object.__setattr__(self, name, a)
        if not (self.pos.shape == self.vel.shape == self.omega.shape):
            raise ValueError(
                f"State arrays differ in shape: pos {self.pos.shape}, vel {self.vel.shape}, "
                f"omega {self.omega.shape}"
            )

    @property
    def n(self) -> int:
        return self.pos.shape[0]

    @classmethod
    def at_rest(cls, pos: np.ndarray) -> "State":
        pos = np.asarray(pos, dtype=float)
        return cls(pos, np.zeros_like(pos), np.zeros_like(pos))


def parameters(scene: Scene) -> np.ndarray:
    """The runtime parameter array of the force kernel, derived once from a scene."""
    g, c, d, e = scene.geometry, scene.contact, scene.drive, scene.effects
    r, m, inertia = g.sphere_radius, scene.mass, scene.inertia
    p = np.zeros(N_PARAMS)
    p[P_RADIUS] = r
    p[P_MASS] = m
    p[P_INERTIA] = inertia
    p[P_YOUNGS] = c.youngs
    p[P_GAMMA_N] = c.gamma_n
    p[P_MU_S] = c.mu_s
    # How much a unit tangential impulse changes the slip: Σ 1/m + r_p² Σ 1/I.
    spin_part = r * r / inertia if e.spin else 0.0
    k_pair = 2.0 * (1.0 / m + spin_part)
    k_wall = 1.0 / m + spin_part
    h = c.slip_response_time if c.shear_treatment == "implicit" else 0.0
    p[P_GAMMA_PAIR] = implicit_viscous_coefficient(c.gamma_s, k_pair, h)
    p[P_GAMMA_WALL] = implicit_viscous_coefficient(c.gamma_s, k_wall, h)
    p[P_ROLL] = c.mu_r / r
    p[P_ROLL_CAP] = m / h if h > 0 else math.inf
    p[P_ROUGHNESS] = c.roughness
    p[P_BOWL] = g.bowl_coefficient if e.bottom == "parabolic" else 0.0
    p[P_DISH_RADIUS] = g.dish_radius
    p[P_DRIVE_ACC] = d.amplitude * scene.omega_drive**2
    p[P_OMEGA] = scene.omega_drive
    tilt = math.radians(g.tilt_deg)
    p[P_GX] = d.gravity * math.sin(tilt)
    p[P_GY] = 0.0
    p[P_GZ] = -d.gravity * math.cos(tilt)
    # the exact impulse of the viscous law over one step, per unit slip (kg)
    dt = scene.run.dt
    p[P_IMPULSE_PAIR] = -math.expm1(-c.gamma_s * k_pair * dt) / k_pair
    p[P_IMPULSE_WALL] = -math.expm1(-c.gamma_s * k_wall * dt) / k_wall
    p[P_DT] = dt
    return p


def resting_height(scene: Scene, xy: np.ndarray) -> np.ndarray:
    """z (m) of spheres resting at xy on the bottom: h(ρ) + r_p − (m g / Y)^(2/3)."""
    g = scene.geometry
    if scene.effects.bottom == "none":
        return np.zeros(len(xy))
    a = g.bowl_coefficient if scene.effects.bottom == "parabolic" else 0.0
    weight = scene.mass * scene.drive.gravity * math.cos(math.radians(g.tilt_deg))
    sag = (weight / scene.contact.youngs) ** (2.0 / 3.0) if scene.effects.gravity else 0.0
    return a * (xy**2).sum(axis=1) + g.sphere_radius - sag


def initial_state(scene: Scene) -> State:
    """Spheres at rest on the bottom in a seeded, non-overlapping (dense if need be) packing."""
    from sim.packing import initial_positions

    g = scene.geometry
    xy = initial_positions(
        scene.run.n, dish_radius=g.dish_radius, sphere_radius=g.sphere_radius, seed=scene.run.seed
    )
    pos = np.column_stack([xy, resting_height(scene, xy)])
    return State.at_rest(pos)


class Simulation:
    """One scene being integrated; :meth:`advance` moves it on.

    Parameters
    ----------
    scene : Scene
    initial : State, optional
        Required when ``scene.run.initial == "given"``; otherwise the seeded
        packing of :func:`initial_state`.
    t0 : float
        Start time (s); sets the drive's phase.
    """

    def __init__(self, scene: Scene, initial: State | None = None, t0: float = 0.0):
        check_initial_state(scene, initial, t0)  # a given state, and the start time
        if initial is None:
            if scene.run.initial == "given":
                raise SceneError("run.initial = 'given' but no initial state was passed")
            initial = initial_state(scene)
        if initial.n != scene.run.n:
            raise SceneError(f"run.n = {scene.run.n} but the initial state has {initial.n} spheres")
        self.scene = scene
        self.flags = EffectFlags.from_scene(scene)
        self.integrator = scene.run.integrator
        self.dt = scene.run.dt
        self.params = parameters(scene)
        self.time = float(t0)
        self.steps_done = 0
        n = initial.n
        r = scene.geometry.sphere_radius
        self.skin = SKIN_FRACTION * r
        self.cutoff = 2.0 * r + self.skin
        self.limits = np.array([overlap_limit(scene), MAX_SPEED])
        self.rng = seed_state(scene.run.seed)
        self.pair_i = np.zeros(PAIRS_PER_SPHERE * n + 16, dtype=np.int64)
        self.pair_j = np.zeros_like(self.pair_i)
        self.n_pairs = np.zeros(1, dtype=np.int64)
        # the cell list's work space (cell, order, start), allocated once
        self.cells = (np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64),
                      np.zeros(cell_capacity(n) + 1, dtype=np.int64))
        self.ref = initial.pos.copy()
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.vbuf = np.zeros((n, 3))
        self.diag = np.zeros(N_DIAG)
        self.status = np.zeros(3, dtype=np.int64)
        self.contact_ij = np.zeros((len(self.pair_i) + 2 * n, 2), dtype=np.int64)
        self.contact_nf = np.zeros((len(self.pair_i) + 2 * n, 4))
        self.n_recorded = np.zeros(1, dtype=np.int64)
        kx, kw = state_size(self.integrator)
        self.x = np.zeros((kx, n, 3))
        self.w = np.zeros((kw, n, 3))
        self._advance = make_advance(self.flags, self.integrator)
        self._evaluate = make_force_evaluator(self.flags)
        self._load(initial)

    def _load(self, state: State) -> None:
        """Set the integrator's stacks from a state, with the accelerations it implies."""
        self.ref[:] = state.pos
        count = (build_pairs_into(np.ascontiguousarray(state.pos), self.cutoff, self.pair_i,
                                  self.pair_j, *self.cells) if self.flags.pairs else 0)
        if count < 0:
            raise SceneError("the initial state has more close pairs than a monolayer allows")
        self.n_pairs[0] = count
        pos = np.ascontiguousarray(state.pos)
        vel = np.ascontiguousarray(state.vel)
        omega = np.ascontiguousarray(state.omega) if self.flags.spin else np.zeros_like(pos)
        self._evaluate(pos, vel, omega, self.time, self.params, self.pair_i, self.pair_j,
                       self.n_pairs[0], self.rng, self.force, self.torque, self.diag,
                       self.contact_ij, self.contact_nf, self.n_recorded)
        acc = self.force / self.scene.mass
        alpha = self.torque / self.scene.inertia if self.flags.spin else np.zeros_like(pos)
        self.x[:] = 0.0
        self.w[:] = 0.0
        dt = self.dt
        if self.integrator == "gear6":
            self.x[0], self.x[1], self.x[2] = pos, dt * vel, 0.5 * dt * dt * acc
            self.w[0], self.w[1] = omega, dt * alpha
        else:
            self.x[0], self.x[1], self.x[2] = pos, vel, acc
            self.w[0], self.w[1] = omega, alpha

    @property
    def state(self) -> State:
        """A copy of the current positions, velocities and spins."""
        if self.integrator == "gear6":
            return State(self.x[0].copy(), self.x[1] / self.dt, self.w[0].copy())
        return State(self.x[0].copy(), self.x[1].copy(), self.w[0].copy())

    @property
    def max_overlap(self) -> float:
        """Largest overlap (m) at the last force evaluation."""
        return float(self.diag[0])

    def advance(self, n_steps: int) -> None:
        """Take ``n_steps`` time steps; raise :class:`InstabilityError` on trouble."""
        self.time = self._advance(
            self.x, self.w, self.time, int(n_steps), self.dt, self.params, self.pair_i,
            self.pair_j, self.n_pairs, self.ref, self.cutoff, self.skin, self.rng, self.force,
            self.torque, self.vbuf, self.diag, self.limits, self.status, self.contact_ij,
            self.contact_nf, self.n_recorded, self.cells,
        )
        if self.status[0] != OK:
            step = self.steps_done + int(self.status[1]) + 1
            self.steps_done = step
            raise InstabilityError(
                STATUS_TEXT[int(self.status[0])], step, self.time, int(self.status[2])
            )
        self.steps_done += int(n_steps)


def _software_version() -> str:
    try:
        from importlib.metadata import version

        return version("swirling-clusters")
    except Exception:  # running from a source tree that is not installed
        return "unknown"


def simulate(
    scene: Scene,
    out: str | Path | None = None,
    *,
    initial: State | None = None,
    t0: float = 0.0,
    progress: bool = True,
    return_trajectory: bool = True,
):
    """Relax, then record a trajectory sampled every ``run.sample_interval``.

    Parameters
    ----------
    scene : Scene
    out : path, optional
        HDF5 file to stream the trajectory to (written as ``out.partial`` and
        renamed when done, also when the run fails, so nothing recorded is
        lost). Without it the trajectory is kept in memory.
    initial : State, optional
        Start state (otherwise the scene's packing).
    t0 : float
        Start time (s): sets the drive's phase (to continue a run).
    progress : bool
        Show a bar with simulated seconds per wall second and an ETA.
    return_trajectory : bool
        Load and return the trajectory (with ``out``, False returns None and
        keeps memory flat for long runs).

    Returns
    -------
    sim.trajectory.Trajectory or None
        Samples k = 0 … K−1 at t = relax + k · sample_interval, K = record /
        sample_interval; positions relative to the dish centre, dish frame.
    """
    from tqdm.auto import tqdm

    from sim.trajectory import Trajectory, TrajectoryWriter, load_trajectory

    run = scene.run
    simulation = Simulation(scene, initial, t0=t0)
    sps = run.steps_per_sample
    samples = run.record_samples
    version = _software_version()
    scene_toml = scene.to_toml()
    omega_d = scene.omega_drive
    writer = TrajectoryWriter(out, scene.run.n, scene_toml=scene_toml, version=version) if out else None
    memory: list[tuple] = []

    def record() -> None:
        s = simulation.state
        phase = math.fmod(omega_d * simulation.time, 2.0 * math.pi)
        if writer is not None:
            writer.append(simulation.time, s.pos, s.vel, s.omega, phase)
        else:
            memory.append((simulation.time, s.pos, s.vel, s.omega, phase))

    bar = tqdm(
        total=round(run.relax + run.record, 6), unit="s", unit_scale=False, disable=not progress,
        desc=f"N={run.n} {run.integrator}", bar_format=(
            "{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} sim s "
            "[{elapsed}<{remaining}, {rate_fmt}]"
        ),
    )
    try:
        relax_steps = run.relax_steps
        chunk = max(sps, 1)
        done = 0
        while done < relax_steps:
            k = min(chunk, relax_steps - done)
            simulation.advance(k)
            done += k
            bar.update(k * run.dt)
        for sample in range(samples):
            if sample > 0:
                simulation.advance(sps)
                bar.update(run.sample_interval)
            record()
    except InstabilityError as exc:
        bar.close()
        if writer is not None:
            writer.close(status=f"incomplete: {exc}")
            exc.saved = str(out)
            exc.args = (str(exc) + f"; the samples recorded so far are kept in {out}",)
        raise
    except BaseException as exc:
        bar.close()
        if writer is not None:
            writer.close(status=f"incomplete: {type(exc).__name__}: {exc}")
        raise
    bar.close()
    if writer is not None:
        writer.close(status="complete")
        return load_trajectory(out) if return_trajectory else None
    t, pos, vel, omega, phase = (np.array(a) for a in zip(*memory)) if memory else (
        np.zeros(0), np.zeros((0, run.n, 3)), np.zeros((0, run.n, 3)), np.zeros((0, run.n, 3)), np.zeros(0)
    )
    return Trajectory(
        t=t, pos=pos, vel=vel, omega=omega, phase=phase, scene_toml=scene_toml,
        version=version, status="complete",
    )

