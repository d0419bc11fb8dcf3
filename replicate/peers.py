"""LAMMPS as a peer of the DEM kernel: the closest scene it can express, and its timing.

:func:`lammps_input` writes a LAMMPS input script (and :func:`lammps_data`
its data file) for a :class:`sim.Scene` and a start state, so that LAMMPS
integrates as nearly as it can the same model, N, dt and start as the
project's simulator; :func:`run_lammps` runs it on one core and returns the
wall time per step from LAMMPS's own "Loop time" line.

How the model maps (SI units throughout, ``units si``):

* Normal force, Eq. (2), Y ξ^{3/2} − γ_n √ξ v_n: ``hertz`` with
  k_n = Y / √R_eff (LAMMPS writes k_n √R_eff δ^{3/2}) and ``damping
  viscoelastic`` with η_n0 = γ_n / (m_eff √R_eff) (LAMMPS: η_n0 m_eff √(R_eff δ)):
  exact. R_eff = r_p/2, m_eff = m/2 between spheres; at a wall LAMMPS takes
  R_eff = r_p and m_eff = m, and the k_n, η_n0 given there make the wall
  exactly as stiff as our virtual sphere. ``limit_damping`` clips the
  normal force at zero ("clipped"; left out for "literal").
* Shear, Eq. (3), −ŝ min(μ_s |F_n|, γ_s |v_s|): ``tangential
  linear_nohistory`` is this law, but its viscous coefficient is
  x_γ,t η_n with η_n = γ_n √δ (viscoelastic), not a constant γ_s:
  x_γ,t is set so that it equals γ_s at the static overlap of a sphere on
  the bottom (x_γ,t = γ_s / (γ_n √ξ_s) ≈ 132). LAMMPS applies it as an
  explicit force (our ``explicit`` treatment; at the paper's dt it chatters
  at the Coulomb cap, as ours does) and takes the lever arm r_p − δ/2
  instead of r_p.
* Rolling friction, Eq. (4), a force μ_r |F_n| / r_p at the centre against
  the velocity relative to the dish, at the bottom only: not expressible
  (LAMMPS's rolling resistance is a torque). Mapped to ``rolling sds`` on the
  bottom with μ_roll = μ_r / r_p, whose torque cap μ_roll |F_n| r_p = μ_r |F_n|
  decelerates a sphere rolling without slip at the same (5/7) μ_r g / r_p;
  it is a spring–dashpot–slider with history (k_roll, γ_roll below), so it
  also resists the spin of a sliding sphere, which Eq. (4) does not.
* Bottom h = a ρ²: LAMMPS has no paraboloid region; the bowl is the
  osculating sphere of radius 1/(2a) = 12.5 m (``fix wall/gran/region``,
  ``side in``), which differs from a ρ² by a² ρ⁴ / (2·(1/2a))… ≤ 0.4 nm in
  the dish; a flat bottom is ``zplane``.
* Wall: ``fix wall/gran ... zcylinder R``.
* Roughness (a random bottom height per sphere and step): not expressible;
  left out (it costs our kernel one random number per sphere and step).
* Drive: in the dish frame, as in our kernel: the inertial force
  m A ω² (cos ωt, sin ωt, 0) by ``fix addforce`` with equal-style variables;
  gravity by ``fix gravity``.
* Integrator: ``fix nve/sphere`` (velocity Verlet with rotation).
* Neighbour list: ``neighbor`` skin 0.2 r_p, rebuilt when a sphere moved half
  of it (``check yes``), as ours.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

#: Names the LAMMPS binary goes by (Debian's ``lammps`` package installs ``lmp``).
BINARY_NAMES = ("lmp", "lmp_serial", "lmp_mpi", "lammps")
#: The environment variable that names a LAMMPS binary explicitly.
BINARY_ENV = "LAMMPS_BINARY"
#: Neighbour skin as a fraction of the sphere radius (the same as sim.simulate's).
SKIN_FRACTION = 0.2
#: Rolling spring and dashpot of ``rolling sds`` (N/m and kg/s): stiff enough that the
#: slider (the μ_r |F_n| cap) binds within a few steps; they do not enter Eq. (4).
ROLL_STIFFNESS = 1.0e3
ROLL_DAMPING = 1.0

#: What the mapped scene cannot express, and what stands in for it.
UNMAPPED = (
    "rolling friction Eq. (4) is a force at the centre: mapped to a rolling torque "
    "(rolling sds, mu_roll = mu_r / r_p: the same deceleration of a rolling sphere)",
    "the viscous shear coefficient gamma_s is constant in Eq. (3): LAMMPS scales it with the "
    "normal damping (x_gamma_t * gamma_n * sqrt(overlap)); equal at the static bottom overlap",
    "the shear is an explicit force in LAMMPS (ours: exact viscous impulses by default)",
    "the torque lever arm is r_p - overlap/2 in LAMMPS, r_p in the model",
    "the paraboloid bottom a rho^2 is its osculating sphere of radius 1/(2a) (<= 0.4 nm off)",
    "roughness (random bottom height per sphere and step) is left out",
)


class LammpsNotFound(RuntimeError):
    """No LAMMPS binary on this machine."""


def find_lammps(explicit: str | None = None) -> str | None:
    """Path of a LAMMPS binary: ``explicit``, then ``$LAMMPS_BINARY``, then the PATH; or None."""
    for name in (explicit, os.environ.get(BINARY_ENV)):
        if name:
            found = shutil.which(name)
            if found is None:
                raise LammpsNotFound(f"LAMMPS binary {name!r} does not exist or is not executable")
            return found
    for name in BINARY_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


@dataclass(frozen=True)
class Coefficients:
    """The LAMMPS coefficients that stand for the scene's contact law (SI)."""

    kn_pair: float        # k_n between spheres (Pa)
    eta_pair: float       # η_n0 between spheres (1/(s m))
    kn_wall: float        # k_n at a boundary (Pa)
    eta_wall: float       # η_n0 at a boundary (1/(s m))
    x_gamma_t: float      # tangential damping / normal damping (1)
    mu_s: float
    mu_roll: float        # rolling torque cap / (|F_n| r_p) (1)


def coefficients(scene) -> Coefficients:
    """Map Eqs. (2)–(4) onto ``hertz`` + ``damping viscoelastic`` + ``linear_nohistory`` + ``sds``."""
    r = scene.geometry.sphere_radius
    m = scene.mass
    c = scene.contact
    r_pair, m_pair = 0.5 * r, 0.5 * m
    weight = m * scene.drive.gravity
    static_overlap = (weight / c.youngs) ** (2.0 / 3.0) if weight > 0 else (m * 9.8 / c.youngs) ** (2.0 / 3.0)
    x_gamma_t = c.gamma_s / (c.gamma_n * math.sqrt(static_overlap)) if c.gamma_n > 0 else 0.0
    return Coefficients(
        kn_pair=c.youngs / math.sqrt(r_pair),
        eta_pair=c.gamma_n / (m_pair * math.sqrt(r_pair)),
        kn_wall=c.youngs / math.sqrt(r),
        eta_wall=c.gamma_n / (m * math.sqrt(r)),
        x_gamma_t=x_gamma_t,
        mu_s=c.mu_s,
        mu_roll=c.mu_r / r,
    )


def lammps_data(scene, state) -> str:
    """A LAMMPS data file (``atom_style sphere``) holding ``state`` (dish frame, SI)."""
    g = scene.geometry
    n = state.n
    half = g.dish_radius + 2.0 * g.sphere_radius
    zlo = min(-2.0 * g.sphere_radius, float(state.pos[:, 2].min()) - g.sphere_radius)
    zhi = max(g.dish_height + 4.0 * g.sphere_radius, float(state.pos[:, 2].max()) + 2.0 * g.sphere_radius)
    lines = [
        "swirled dish: the project's start state (written by replicate.peers)",
        "",
        f"{n} atoms",
        "1 atom types",
        "",
        f"{-half:.17g} {half:.17g} xlo xhi",
        f"{-half:.17g} {half:.17g} ylo yhi",
        f"{zlo:.17g} {zhi:.17g} zlo zhi",
        "",
        "Atoms # sphere",
        "",
    ]
    diameter = 2.0 * g.sphere_radius
    density = scene.material.density
    for k, (x, y, z) in enumerate(state.pos, start=1):
        lines.append(f"{k} 1 {diameter:.17g} {density:.17g} {x:.17g} {y:.17g} {z:.17g}")
    lines += ["", "Velocities", ""]
    for k, (v, w) in enumerate(zip(state.vel, state.omega), start=1):
        lines.append(f"{k} {v[0]:.17g} {v[1]:.17g} {v[2]:.17g} {w[0]:.17g} {w[1]:.17g} {w[2]:.17g}")
    return "\n".join(lines) + "\n"


def lammps_input(scene, data_file: str, steps: int, warmup: int = 500, repeats: int = 3,
                 t0: float = 0.0) -> str:
    """The LAMMPS input script for ``scene`` started from ``data_file``.

    Runs ``warmup`` steps (not timed), then ``repeats`` runs of ``steps``
    steps, each reported by LAMMPS as a "Loop time" line (see
    :func:`parse_loop_times`). ``t0`` is the time of the start state (the
    drive's phase).
    """
    g, c, d, e = scene.geometry, scene.contact, scene.drive, scene.effects
    if steps < 1 or warmup < 0 or repeats < 1:
        raise ValueError(f"steps = {steps}, warmup = {warmup}, repeats = {repeats}: need steps >= 1, "
                         f"warmup >= 0, repeats >= 1")
    k = coefficients(scene)
    r = g.sphere_radius
    clip = " limit_damping" if c.normal_force == "clipped" else ""
    tangential = (f"tangential linear_nohistory {k.x_gamma_t:.17g} {k.mu_s:.17g}" if e.shear
                  else "tangential linear_nohistory 0.0 0.0")
    pair = f"hertz {k.kn_pair:.17g} {k.eta_pair:.17g} {tangential} damping viscoelastic{clip}"
    wall = f"hertz {k.kn_wall:.17g} {k.eta_wall:.17g} {tangential} damping viscoelastic"
    rolling = (f" rolling sds {ROLL_STIFFNESS:.17g} {ROLL_DAMPING:.17g} {k.mu_roll:.17g}"
               if e.rolling else "")
    lines = [
        "# written by replicate.peers: the closest LAMMPS scene to the project's swirled dish",
        "units si",
        "atom_style sphere",
        "dimension 3",
        "boundary f f f",
        "newton off",
        "comm_modify vel yes",
        f"read_data {data_file}",
        f"neighbor {SKIN_FRACTION * r:.17g} bin",
        "neigh_modify delay 0 every 1 check yes",
        f"timestep {scene.run.dt:.17g}",
        f"reset_timestep 0",
    ]
    if e.pairs:
        lines += ["pair_style granular", f"pair_coeff * * {pair}"]
    else:
        lines += ["pair_style zero " + f"{2.0 * r:.17g}", "pair_coeff * *"]
    if e.bottom == "parabolic" and g.bowl_coefficient > 0:
        radius = 1.0 / (2.0 * g.bowl_coefficient)
        lines += [f"region bowl sphere 0 0 {radius:.17g} {radius:.17g} side in",
                  f"fix bottom all wall/gran/region granular {wall}{clip}{rolling} region bowl"]
    elif e.bottom != "none":
        lines += [f"fix bottom all wall/gran granular {wall}{clip}{rolling} zplane 0.0 NULL"]
    if e.wall:
        lines += [f"fix wall all wall/gran granular {wall}{clip} zcylinder {g.dish_radius:.17g}"]
    if e.gravity:
        tilt = math.radians(g.tilt_deg)
        lines += [f"fix gravity all gravity {d.gravity:.17g} vector "
                  f"{math.sin(tilt):.17g} 0 {-math.cos(tilt):.17g}"]
    if e.drive and d.amplitude > 0:
        force = scene.mass * d.amplitude * scene.omega_drive**2
        w = scene.omega_drive
        lines += [
            f"variable fx equal {force:.17g}*cos({w:.17g}*(time+{t0:.17g}))",
            f"variable fy equal {force:.17g}*sin({w:.17g}*(time+{t0:.17g}))",
            "fix drive all addforce v_fx v_fy 0.0",
        ]
    lines += [
        "fix integrate all nve/sphere",
        "thermo_style custom step atoms ke",
        "thermo 0",
    ]
    if warmup:
        lines.append(f"run {warmup}")
    lines += [f"run {steps}"] * repeats
    return "\n".join(lines) + "\n"


_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms"
                   r"(?:\s*\n\s*([0-9.]+)% CPU use)?")


def parse_loop_times(log: str) -> list[tuple[float, int, int, int, float]]:
    """Every run's "Loop time of T on P procs for S steps with N atoms" and "C% CPU use" lines.

    Returns (T wall s, P, S, N, CPU s) per run; the CPU time is T · C/100
    (T itself when LAMMPS printed no CPU line).
    """
    out = []
    for t, p, s, n, cpu in _LOOP.findall(log):
        wall = float(t)
        out.append((wall, int(p), int(s), int(n), wall * float(cpu) / 100.0 if cpu else wall))
    return out


@dataclass(frozen=True)
class PeerTiming:
    """One LAMMPS measurement: best of the timed runs (the warm-up run left out).

    ``us_per_step`` is wall time; ``cpu_us_per_step`` the CPU time LAMMPS
    reports for the same runs (on a shared machine the wall time also counts
    the time the process waited for a core).
    """

    us_per_step: float
    cpu_us_per_step: float
    runs_us: tuple[float, ...]
    atoms: int
    version: str


def run_lammps(scene, state, steps: int, binary: str, t0: float = 0.0, repeats: int = 3,
               warmup: int = 500, workdir: str | Path | None = None) -> PeerTiming:
    """Run the mapped scene in LAMMPS on one core; µs per step (best of ``repeats``)."""
    with tempfile.TemporaryDirectory(prefix="lammps-peer-") as tmp:
        folder = Path(workdir) if workdir else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "start.data").write_text(lammps_data(scene, state))
        (folder / "in.swirl").write_text(lammps_input(scene, "start.data", steps, warmup=warmup,
                                                      repeats=repeats, t0=t0))
        env = dict(os.environ, OMP_NUM_THREADS="1")
        done = subprocess.run([binary, "-in", "in.swirl", "-log", "log.lammps", "-screen", "none"],
                              cwd=folder, env=env, capture_output=True, text=True)
        log_path = folder / "log.lammps"
        log = log_path.read_text() if log_path.exists() else ""
        if done.returncode != 0:
            tail = "\n".join((log or done.stdout + done.stderr).strip().splitlines()[-8:])
            raise RuntimeError(f"LAMMPS ({binary}) failed with exit code {done.returncode}:\n{tail}")
    loops = parse_loop_times(log)
    timed = [(wall, cpu) for wall, _, s, _, cpu in loops if s == steps][-repeats:]
    if len(timed) < repeats:
        raise RuntimeError(f"LAMMPS log has {len(timed)} timed runs of {steps} steps, expected {repeats}")
    procs = {p for _, p, _, _, _ in loops}
    if procs != {1}:
        raise RuntimeError(f"LAMMPS ran on {sorted(procs)} processes; the comparison needs one")
    atoms = loops[-1][3]
    if atoms != state.n:
        raise RuntimeError(f"LAMMPS ended with {atoms} atoms of {state.n} (spheres lost)")
    first = log.splitlines()[0] if log else ""
    version = first.removeprefix("LAMMPS (").removesuffix(")") if first.startswith("LAMMPS (") else first
    runs = tuple(wall / steps * 1e6 for wall, _ in timed)
    cpu = min(c for _, c in timed) / steps * 1e6
    return PeerTiming(min(runs), cpu, runs, atoms, version)


def scaled_dish(scene, n: int):
    """The scene with N spheres; above 78 the dish grows to keep N = 78's area fraction.

    (the same scaling as ``replicate bench sim --large``: R ∝ √N and
    a ∝ 1/R, so the bottom's slope 2aR at the wall stays the paper's 0.004.)
    """
    if n <= 78:
        return scene.replace(**{"run.n": n})
    radius = scene.geometry.dish_radius * (n / 78) ** 0.5
    bowl = scene.geometry.bowl_coefficient * scene.geometry.dish_radius / radius
    return scene.replace(**{"run.n": n, "geometry.dish_radius": radius,
                            "geometry.bowl_coefficient": bowl})


def mapping_table(scene) -> list[str]:
    """Human-readable lines: the coefficients LAMMPS gets, then what it cannot express."""
    k = coefficients(scene)
    lines = [
        f"normal   hertz k_n = {k.kn_pair:.6g} Pa (pair), {k.kn_wall:.6g} Pa (wall); damping "
        f"viscoelastic eta_n0 = {k.eta_pair:.6g} (pair), {k.eta_wall:.6g} 1/(s m) (wall)",
        f"shear    linear_nohistory x_gamma_t = {k.x_gamma_t:.6g}, mu_s = {k.mu_s:g}",
        f"rolling  sds k = {ROLL_STIFFNESS:g} N/m, gamma = {ROLL_DAMPING:g} kg/s, mu_roll = {k.mu_roll:.6g}",
    ]
    return lines + [f"not expressible: {u}" for u in UNMAPPED]


__all__ = [
    "BINARY_ENV",
    "Coefficients",
    "LammpsNotFound",
    "PeerTiming",
    "UNMAPPED",
    "coefficients",
    "find_lammps",
    "lammps_data",
    "lammps_input",
    "mapping_table",
    "parse_loop_times",
    "run_lammps",
    "scaled_dish",
]
