"""Estimators of how the cluster and its spheres move: the centre of mass's f_d loop,
per-sphere rotation, the shape of the tracer's path, the single sphere's two states.

These are the numbers behind claims C2, C3, C4, C7 and the N = 1 verdicts
(``../shared/MODEL.md`` sections 5 and 6). Inputs follow the project contract
(SI, dish frame, relative to the dish centre; ``t`` (T,) uniform, ``pos``/``vel``
(T, N, 2 or 3)).

* :func:`com_loop`: the centre of mass's winding about its own running mean
  over a few drive periods, and the loop radius ``|⟨r_cm e^{−iωt}⟩|``. At high
  N the f_d loop (≈ 0.4 mm) rides on a slowly turning offset that can exceed
  it, so the winding about the dish centre (:func:`analysis.com_orbit_frequency`)
  counts the offset's slow turn instead of the loop.
* :func:`per_sphere_f_cc`: each sphere's time-averaged Eq. (6) term and mean
  radius, the distribution a single tracer is drawn from.
* :func:`path_shape`: loops and curvature sign changes of a path per drive
  period, a number for the "hypocycloid-like" paths of Fig. 5.
* :func:`single_sphere_states`: which of the two states a single sphere is in,
  period by period (wall-bouncing, or locked on the circle at f_d).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _checks
from .observables import DRIVE_FREQUENCY_HZ, R_MIN_M, angular_frequency_from_path
from .statistics import Estimate

__all__ = ["ComLoop", "com_loop", "COM_WINDOW_PERIODS", "PerSphere", "per_sphere_f_cc",
           "robust_spread", "PathShape", "path_shape", "SingleSphereStates",
           "single_sphere_states", "LOCK_RADIUS_FRACTION", "LOCK_FREQUENCY_TOLERANCE"]

#: Running-mean window for the centre of mass's offset, in drive periods: long
#: enough to average one f_d loop out (a whole number of periods removes it
#: exactly), short enough to follow the offset's slow turn (≳ 10 s at N = 78).
COM_WINDOW_PERIODS = 3


def _period_samples(dt: float, drive_frequency: float) -> float:
    # one frame has no time step (dt NaN): no whole period fits in it
    return 1.0 / (drive_frequency * dt) if dt > 0 else math.inf


@dataclass(frozen=True)
class ComLoop:
    """The centre of mass's f_d loop.

    Attributes
    ----------
    frequency : Estimate
        Winding rate (Hz) of ``r_cm − ⟨r_cm⟩_window`` about 0.
    loop_radius_m : float
        ``|⟨z_cm e^{−iωt}⟩_t|`` (m), z = x + iy, ω = 2π f_d: the amplitude of the
        centre of mass's motion at f_d (the radius of a circular f_d loop).
    offset_rms_m : float
        rms distance of the running mean from the dish centre (m): how far the
        loop rides off-centre.
    window_s : float
        Running-mean window (s).
    """

    frequency: Estimate
    loop_radius_m: float
    offset_rms_m: float
    window_s: float


def _running_mean(z: np.ndarray, w: int) -> np.ndarray:
    """Centred running mean over w samples; NaN where the window is incomplete."""
    out = np.full(z.shape, np.nan + 0j if np.iscomplexobj(z) else np.nan, dtype=z.dtype)
    if z.size < w:
        return out
    c = np.concatenate([[0], np.cumsum(z)])
    m = (c[w:] - c[:-w]) / w
    h = w // 2
    out[h:h + m.size] = m
    return out


def com_loop(t, pos, *, drive_frequency: float = DRIVE_FREQUENCY_HZ,
             window_periods: int = COM_WINDOW_PERIODS) -> ComLoop:
    """The centre of mass's orbit frequency about its running mean, and its loop radius.

    ``r_cm(t) = (1/N) Σ_i r_i``; its running mean over ``window_periods``
    drive periods (centred, the ends where the window is incomplete dropped)
    is the slowly moving offset; the winding of ``r_cm − offset`` about 0
    (:func:`analysis.angular_frequency_from_path`) is the loop's frequency.

    Parameters
    ----------
    t : array_like, shape (T,)
        s, uniform; the drive's phase is ``ω t`` (the simulation's clock).
    pos : array_like, shape (T, N, 2 or 3)
        m, dish frame.
    drive_frequency : float
        f_d (Hz), for the window and the loop radius.
    window_periods : int
        Running-mean window in drive periods (>= 1).

    Returns
    -------
    ComLoop
    """
    t, dt = _checks.time_grid(t)
    pos = _checks.vectors(pos, "pos", t.size)
    drive_frequency = _checks.positive(drive_frequency, "drive_frequency")
    if int(window_periods) != window_periods or window_periods < 1:
        raise ValueError(f"window_periods must be an integer >= 1, got {window_periods!r}")
    if t.size < 2:
        return ComLoop(Estimate.invalid("centre-of-mass loop: one frame, no time step"),
                       math.nan, math.nan, math.nan)
    z = pos[:, :, 0].mean(axis=1) + 1j * pos[:, :, 1].mean(axis=1)
    w = int(round(window_periods * _period_samples(dt, drive_frequency)))
    w = max(w, 1)
    window_s = w * dt
    omega = 2 * math.pi * drive_frequency
    # whole drive periods only, so that the offset's mean does not leak into the f_d term
    n_whole = int(math.floor(t.size / _period_samples(dt, drive_frequency)))
    m = int(round(n_whole * _period_samples(dt, drive_frequency))) if n_whole else t.size
    m = min(max(m, 1), t.size)
    loop = float(abs(np.mean(z[:m] * np.exp(-1j * omega * t[:m]))))
    if t.size < w + 2:
        return ComLoop(Estimate.invalid(f"centre-of-mass loop: {t.size} frames, fewer than the "
                                        f"{w}-frame window + 2"), loop, math.nan, window_s)
    offset = _running_mean(z, w)
    ok = np.isfinite(offset)
    resid = z[ok] - offset[ok]
    freq = angular_frequency_from_path(t[ok], np.column_stack([resid.real, resid.imag]),
                                       r_min=R_MIN_M, what="centre of mass about its running mean")
    return ComLoop(freq, loop, float(np.sqrt(np.mean(np.abs(offset[ok]) ** 2))), window_s)


def robust_spread(values) -> float:
    """Half the 16–84 % interpercentile range (= σ for a normal law); NaN for < 2 finite."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return math.nan
    lo, hi = np.percentile(v, [15.865525, 84.134475])
    return float(0.5 * (hi - lo))


@dataclass(frozen=True)
class PerSphere:
    """Each sphere's rotation about the dish centre.

    Attributes
    ----------
    f_cc : ndarray, shape (N,)
        ``(1/2π) ⟨(r_i × v_i)_z / |r_i|²⟩_t`` per sphere (Hz); frames where the
        sphere is within ``r_min`` of the centre are left out.
    r_mean_m : ndarray, shape (N,)
        ``⟨|r_i|⟩_t`` (m).
    spread : float
        :func:`robust_spread` of ``f_cc`` (Hz): the scatter between spheres.
    corr_r : float
        Pearson correlation of ``f_cc`` with ``r_mean_m`` (NaN for N < 3).
    quantiles : tuple of float
        The 2.5 %, 50 % and 97.5 % quantiles of ``f_cc`` (Hz): the central 95 %
        of the spheres, the range one sphere (a tracer) is drawn from.
    """

    f_cc: np.ndarray
    r_mean_m: np.ndarray
    spread: float
    corr_r: float
    quantiles: tuple = (math.nan, math.nan, math.nan)


def per_sphere_f_cc(pos, vel, *, r_min: float = R_MIN_M) -> PerSphere:
    """Per-sphere f_cc and mean radius (see :class:`PerSphere`).

    The mean over spheres of ``f_cc`` is Eq. (6)'s f_cc when no sphere is ever
    within ``r_min`` of the centre.

    Parameters
    ----------
    pos, vel : array_like, shape (T, N, 2 or 3)
        m and m/s, dish frame.
    r_min : float
        Radius (m) below which a sphere's angle is undefined.
    """
    pos = _checks.vectors(pos, "pos")
    vel = _checks.vectors(vel, "vel", pos.shape[0])
    x, y, vx, vy = pos[..., 0], pos[..., 1], vel[..., 0], vel[..., 1]
    r2 = x * x + y * y
    ok = r2 > r_min * r_min
    term = np.where(ok, (x * vy - y * vx) / np.where(ok, r2, 1.0), 0.0)
    n_ok = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(n_ok > 0, term.sum(axis=0) / np.maximum(n_ok, 1), np.nan) / (2 * math.pi)
    r_mean = np.sqrt(r2).mean(axis=0)
    good = np.isfinite(f)
    corr = (float(np.corrcoef(f[good], r_mean[good])[0, 1])
            if good.sum() >= 3 and np.std(f[good]) > 0 and np.std(r_mean[good]) > 0 else math.nan)
    q = (tuple(float(x) for x in np.percentile(f[good], [2.5, 50.0, 97.5])) if good.any()
         else (math.nan, math.nan, math.nan))
    return PerSphere(f, r_mean, robust_spread(f), corr, q)


#: A drive period holds a loop when the direction of motion turns by at least
#: this fraction of 2π in it (a circle at f_d turns by exactly 2π; a wavy path
#: without loops by the slow drift's turn only).
LOOP_TURN_FRACTION = 0.9


@dataclass(frozen=True)
class PathShape:
    """Loops and wiggles of a path, per drive period.

    Attributes
    ----------
    loop_fraction : float
        Fraction of drive periods over which the path's direction of motion
        turns through at least ``LOOP_TURN_FRACTION`` of a full turn (in either
        sense): a loop (or, at the limit, a cusp) in that period.
    curvature_changes_per_period : float
        Sign changes of the curvature ``(ẋ ÿ − ẏ ẍ)`` per drive period: 0 on
        circles and looped paths, 2 on a wavy path without loops, high on an
        irregular (reptating) one.
    n_periods : int
        Whole drive periods used.
    """

    loop_fraction: float
    curvature_changes_per_period: float
    n_periods: int


def path_shape(t, xy, *, drive_frequency: float = DRIVE_FREQUENCY_HZ,
               min_speed: float = 1e-5) -> PathShape:
    """How looped and how irregular a (tracer's) path is, per drive period.

    Velocities and accelerations by central differences on the 20 ms grid;
    the direction of motion ``arg(ż)`` is unwrapped step by step. Steps where
    the speed is below ``min_speed`` (a frozen sphere; the direction is
    undefined) add no turn and no sign change.

    Parameters
    ----------
    t : array_like, shape (T,)
        s, uniform.
    xy : array_like, shape (T, ≥2)
        Positions (m); NaN rows (missing) break the path.
    drive_frequency : float
        f_d (Hz).
    min_speed : float
        m/s.

    Returns
    -------
    PathShape
    """
    t, dt = _checks.time_grid(t)
    xy = np.asarray(xy, float)
    if xy.ndim != 2 or xy.shape[0] != t.size or xy.shape[1] < 2:
        raise ValueError(f"xy must have shape ({t.size}, 2), got {xy.shape}")
    drive_frequency = _checks.positive(drive_frequency, "drive_frequency")
    spp = _period_samples(dt, drive_frequency)
    n_periods = int(math.floor((t.size - 2) / spp))
    if n_periods < 1:
        return PathShape(math.nan, math.nan, 0)
    z = xy[:, 0] + 1j * xy[:, 1]
    v = (z[2:] - z[:-2]) / (2 * dt)
    a = (z[2:] - 2 * z[1:-1] + z[:-2]) / dt ** 2
    moving = np.isfinite(v) & (np.abs(np.nan_to_num(v)) > min_speed)
    turn = np.where(moving[1:] & moving[:-1],
                    np.angle(np.where(moving[1:], v[1:], 1) / np.where(moving[:-1], v[:-1], 1)), 0.0)
    curv = np.where(moving & np.isfinite(a), (np.conj(np.nan_to_num(v)) * np.nan_to_num(a)).imag, 0.0)
    s = np.sign(curv)
    change = (s[1:] * s[:-1] < 0).astype(float)
    loops, changes = 0, 0.0
    for k in range(n_periods):
        i0, i1 = int(round(k * spp)), int(round((k + 1) * spp))
        # the period's turn from the mean turn per step (a period is not a whole
        # number of 20 ms steps: 13.3 at f_d = 1.5 Hz)
        if abs(turn[i0:i1].mean()) * spp >= LOOP_TURN_FRACTION * 2 * math.pi:
            loops += 1
        changes += change[i0:i1].sum()
    return PathShape(loops / n_periods, changes / n_periods, n_periods)


#: A single sphere is "locked" in a drive period when it stays within this
#: fraction of the dish radius from the centre (the circle is 5A/7 = 6.8 mm =
#: 0.14 R; the wall state's chords reach 10–45 mm) …
LOCK_RADIUS_FRACTION = 0.3
#: … and winds about the centre at f_d within this relative tolerance.
LOCK_FREQUENCY_TOLERANCE = 0.1


@dataclass(frozen=True)
class SingleSphereStates:
    """The single sphere's two states over the record.

    Attributes
    ----------
    locked : ndarray of bool, shape (n_periods,)
        Per drive period: locked on the central circle at f_d.
    locked_fraction : float
        Fraction of the periods locked.
    first_locked_s : float
        Time (s, from the record's start) of the first locked period; NaN if none.
    f_locked, f_wall : float
        Mean winding rate about the centre (Hz) in each state (NaN if absent).
    r_locked_m, r_wall_m : float
        Mean radius in each state (m).
    """

    locked: np.ndarray
    locked_fraction: float
    first_locked_s: float
    f_locked: float
    f_wall: float
    r_locked_m: float
    r_wall_m: float


def single_sphere_states(t, xy, *, dish_radius: float, drive_frequency: float = DRIVE_FREQUENCY_HZ,
                         radius_fraction: float = LOCK_RADIUS_FRACTION,
                         frequency_tolerance: float = LOCK_FREQUENCY_TOLERANCE
                         ) -> SingleSphereStates:
    """Classify each drive period of a single sphere's path: locked or wall-bouncing.

    Locked: ``max |r| < radius_fraction · R`` over the period and the period's
    winding rate about the centre within ``frequency_tolerance · f_d`` of f_d.
    Everything else counts as the wall state.

    Parameters
    ----------
    t : array_like, shape (T,)
    xy : array_like, shape (T, ≥2)
        m, dish frame.
    dish_radius : float
        R (m).
    drive_frequency : float
        Hz.
    """
    t, dt = _checks.time_grid(t)
    xy = np.asarray(xy, float)
    if xy.ndim != 2 or xy.shape[0] != t.size or xy.shape[1] < 2:
        raise ValueError(f"xy must have shape ({t.size}, 2), got {xy.shape}")
    dish_radius = _checks.positive(dish_radius, "dish_radius")
    spp = _period_samples(dt, _checks.positive(drive_frequency, "drive_frequency"))
    n_periods = int(math.floor((t.size - 1) / spp))
    z = xy[:, 0] + 1j * xy[:, 1]
    r = np.abs(z)
    with np.errstate(invalid="ignore", divide="ignore"):
        dth = np.angle(z[1:] / z[:-1])
    locked = np.zeros(n_periods, bool)
    rate = np.full(n_periods, np.nan)
    rbar = np.full(n_periods, np.nan)
    for k in range(n_periods):
        i0, i1 = int(round(k * spp)), int(round((k + 1) * spp))
        seg = dth[i0:i1]
        rate[k] = np.nansum(seg) / (2 * math.pi * dt * max(np.isfinite(seg).sum(), 1))
        rbar[k] = np.nanmean(r[i0:i1 + 1])
        locked[k] = (np.nanmax(r[i0:i1 + 1]) < radius_fraction * dish_radius
                     and abs(rate[k] - drive_frequency) <= frequency_tolerance * drive_frequency)
    mean = lambda a, m: float(np.nanmean(a[m])) if m.any() else math.nan  # noqa: E731
    first = float(np.argmax(locked) * spp * dt) if locked.any() else math.nan
    return SingleSphereStates(locked, float(locked.mean()) if n_periods else math.nan, first,
                              mean(rate, locked), mean(rate, ~locked), mean(rbar, locked),
                              mean(rbar, ~locked))
