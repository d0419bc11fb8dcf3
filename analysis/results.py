"""One N's full result record, and the phase boundaries of a results table.

The pipeline calls :func:`result_record` once per N with the run's arrays and
the camera's Track, collects the dicts into a DataFrame (one row per N, the
columns :data:`RESULT_COLUMNS`), and hands that table to the figure functions
of :mod:`analysis.figures` and to :func:`phase_boundaries` /
:func:`fcc_sign_change`.

Columns (SI: Hz, J, s, m; ``*_err`` one block-averaged standard error):

===========================  ================================================
``N``                        number of spheres
``duration_s, dt_s``         trajectory length and sampling interval
``n_frames``                 trajectory frames
``fcc, fcc_err``             Eq. (6), all spheres (Hz)
``fcm, fcm_err``             Eqs. (7)–(8), spheres farther than R_STAR_MIN_RADII r_p
                             from the centre of mass (Hz; NaN for N = 1)
``fcm_all[_err]``            the same with every sphere (the earlier reading)
``fcom, fcom_err``           centre of mass's winding about the dish centre (Hz; the
                             earlier reading of C4)
``fcom_loop[_err]``          centre of mass's winding about its running mean over
                             COM_WINDOW_PERIODS drive periods (Hz; ≈ f_d)
``com_loop_radius_m``        ``|⟨r_cm e^{−iωt}⟩|`` (m), the f_d loop's radius
``com_offset_m``             rms distance of the running mean from the centre (m)
``fcc_sphere_spread``        robust spread of per-sphere f_cc (Hz; half the 16–84 % range)
``fcc_sphere_corr_r``        Pearson r of per-sphere f_cc with mean radius
``fcc_sphere_q025, _median, _q975`` quantiles of per-sphere f_cc (Hz): the central 95 %
``fcc_tracer_sphere``        the tracer's own per-sphere f_cc (Eq. 6 term, Hz)
``ring<k>_ratio, ring<k>_r_m`` ring k from the wall (k = 1…6): trough/peak and radius
``n_rings_formed``           rings with trough/peak < FORMED_RATIO
``path_loop_fraction``       true tracer path: fraction of drive periods with a loop
``path_curvature_changes``   true tracer path: curvature sign changes per drive period
``n1_locked_fraction`` …     N = 1 only: fraction of drive periods locked on the circle
                             at f_d, the first such (s), winding rate and mean radius in
                             each state (``n1_f_locked, n1_f_wall, n1_r_locked_m,
                             n1_r_wall_m, n1_first_locked_s``)
``fhyp_cub, fhyp_rlp``       Eq. (10), p = π/4 and π²/12 (Hz)
``ekin, ekin_err``           Eq. (11), translation, per sphere (J)
``ekin_rot, ekin_rot_err``   rotational, per sphere (J; NaN without omega)
``fcc_tracer_true[_err]``    tracer's true positions → unwrapped-angle f_cc (Hz)
``ekin_tracer_true[_err]``   tracer's true positions → Eq. (12) at 20 ms (J)
``fcc_tracer[_err]``         camera Track → unwrapped-angle f_cc (Hz)
``ekin_tracer[_err]``        camera Track → Eq. (12) at 20 ms (J)
``n_track_frames``           frames the Track spans
``n_found``                  frames with the tracer found
``n_steps_fcc_tracer``       angle steps used for fcc_tracer
``n_pairs_ekin_tracer``      20 ms pairs used for ekin_tracer
``*_block_s``                block length used for fcc, ekin, fcc_tracer, ekin_tracer (s)
``ekin_bias_<part>[_err]``   ekin_tracer − ekin split into parts (J), part in
                             ``total, sampling, fd, noise, gaps`` (see
                             :class:`analysis.estimators.BiasParts`)
``fcc_bias_<part>[_err]``    the same for fcc_tracer − fcc (Hz)
``sigma_track_m``            rms 2-D tracker error against the true tracer path (m)
``ekin_noise_predicted``     (m/2)·2σ²/Δt² with that σ (J)
``notes``                    the notes of every estimate, joined (str; the only non-float)
===========================  ================================================

Columns that a call cannot fill (no Track, no omega, no trajectory) are NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import _checks
from .estimators import (FD_LAG_S, path_f_cc, path_kinetic_energy, track_positions,
                         tracer_bias, tracer_f_cc, tracer_kinetic_energy)
from .observables import (DISH_RADIUS_M, DRIVE_FREQUENCY_HZ, R_STAR_MIN_RADII, SPHERE_MASS_KG,
                          SPHERE_RADIUS_M, com_orbit_frequency, f_cc, f_cm, f_hyp,
                          kinetic_energy, rotational_kinetic_energy)
from .orbits import com_loop, path_shape, per_sphere_f_cc, single_sphere_states
from .rings import MAX_RINGS, ring_profile
from .statistics import Estimate, PiecewiseLinearFit, fit_piecewise_linear, zero_crossing

__all__ = ["RESULT_COLUMNS", "BIAS_PARTS", "result_record", "results_table",
           "PhaseBoundaries", "phase_boundaries", "fcc_sign_change"]

BIAS_PARTS = ("total", "sampling", "fd", "noise", "gaps")
_PART_FIELDS = {"total": "total", "sampling": "sampling", "fd": "finite_difference",
                "noise": "camera_noise", "gaps": "camera_gaps"}

RESULT_COLUMNS = (
    ["N", "duration_s", "dt_s", "n_frames",
     "fcc", "fcc_err", "fcm", "fcm_err", "fcom", "fcom_err", "fhyp_cub", "fhyp_rlp",
     "ekin", "ekin_err", "ekin_rot", "ekin_rot_err",
     "fcc_tracer_true", "fcc_tracer_true_err", "ekin_tracer_true", "ekin_tracer_true_err",
     "fcc_tracer", "fcc_tracer_err", "ekin_tracer", "ekin_tracer_err",
     "n_track_frames", "n_found", "n_steps_fcc_tracer", "n_pairs_ekin_tracer",
     "fcc_block_s", "ekin_block_s", "fcc_tracer_block_s", "ekin_tracer_block_s"]
    + [f"{q}_bias_{p}{e}" for q in ("ekin", "fcc") for p in BIAS_PARTS for e in ("", "_err")]
    + ["sigma_track_m", "ekin_noise_predicted",
       "fcm_all", "fcm_all_err", "fcom_loop", "fcom_loop_err", "com_loop_radius_m",
       "com_offset_m", "fcc_sphere_spread", "fcc_sphere_corr_r", "fcc_tracer_sphere",
       "fcc_sphere_q025", "fcc_sphere_median", "fcc_sphere_q975"]
    + [f"ring{k}_{q}" for k in range(1, MAX_RINGS + 1) for q in ("ratio", "r_m")]
    + ["n_rings_formed", "path_loop_fraction", "path_curvature_changes",
       "n1_locked_fraction", "n1_first_locked_s", "n1_f_locked", "n1_f_wall",
       "n1_r_locked_m", "n1_r_wall_m", "notes"]
)

#: Radial bin (m) of the all-sphere density that the rings are read from.
RING_BIN_M = 0.25e-3


def radial_area_density(pos, dish_radius: float, bin_m: float = RING_BIN_M):
    """All-sphere positions → (r_mid (K,), density per unit area (K,)), m and m⁻²."""
    r = np.hypot(pos[..., 0], pos[..., 1]).ravel()
    edges = np.arange(0.0, dish_radius + bin_m, bin_m)
    counts, _ = np.histogram(r, edges)
    area = math.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
    return 0.5 * (edges[1:] + edges[:-1]), counts / max(r.size, 1) / area


def _orbit_columns(rec, notes, t, pos, vel, tracer_index, sphere_radius, dish_radius,
                   drive_frequency):
    n = pos.shape[1]
    loop = com_loop(t, pos, drive_frequency=drive_frequency)
    _put(rec, notes, "fcom_loop", loop.frequency)
    rec.update(com_loop_radius_m=loop.loop_radius_m, com_offset_m=loop.offset_rms_m)
    ps = per_sphere_f_cc(pos, vel)
    rec.update(fcc_sphere_spread=ps.spread, fcc_sphere_corr_r=ps.corr_r,
               fcc_tracer_sphere=float(ps.f_cc[int(tracer_index)]),
               fcc_sphere_q025=ps.quantiles[0], fcc_sphere_median=ps.quantiles[1],
               fcc_sphere_q975=ps.quantiles[2])
    rp = ring_profile(*radial_area_density(pos, dish_radius), sphere_radius=sphere_radius)
    for k in range(rp.n_rings):
        rec[f"ring{k + 1}_ratio"] = float(rp.ratio[k])
        rec[f"ring{k + 1}_r_m"] = float(rp.radius_m[k])
    rec["n_rings_formed"] = float(rp.n_formed)
    shape = path_shape(t, pos[:, int(tracer_index), :2], drive_frequency=drive_frequency)
    rec.update(path_loop_fraction=shape.loop_fraction,
               path_curvature_changes=shape.curvature_changes_per_period)
    if n == 1:
        st = single_sphere_states(t, pos[:, 0, :2], dish_radius=dish_radius,
                                  drive_frequency=drive_frequency)
        rec.update(n1_locked_fraction=st.locked_fraction, n1_first_locked_s=st.first_locked_s,
                   n1_f_locked=st.f_locked, n1_f_wall=st.f_wall, n1_r_locked_m=st.r_locked_m,
                   n1_r_wall_m=st.r_wall_m)


def _put(rec, notes, key, est: Estimate, block_key=None):
    rec[key] = est.value
    rec[key + "_err"] = est.stderr
    if block_key:
        rec[block_key] = est.block_length_s
    if est.note:
        notes.append(f"{key}: {est.note}")


def result_record(t=None, pos=None, vel=None, omega=None, track: pd.DataFrame | None = None, *,
                  n_spheres: int | None = None, mass: float = SPHERE_MASS_KG,
                  sphere_radius: float = SPHERE_RADIUS_M, tracer_index: int = 0,
                  lag_s: float = FD_LAG_S, dish_radius: float = DISH_RADIUS_M,
                  drive_frequency: float = DRIVE_FREQUENCY_HZ, align: str = "auto") -> dict:
    """Every number of Sec. III for one N, as one flat dict (:data:`RESULT_COLUMNS`).

    Parameters
    ----------
    t : array_like, shape (T,), optional
        Trajectory times (s, uniform, 20 ms).
    pos, vel : array_like, shape (T, N, 3), optional
        Dish-frame positions (m, relative to the dish centre) and velocities (m/s).
    omega : array_like, shape (T, N, 3), optional
        Angular velocities (rad/s) for the rotational energy.
    track : DataFrame, optional
        The camera's Track of the tracer (``frame, t_s, x_mm, y_mm, found``).
    n_spheres : int, optional
        N when no trajectory is given (a camera-only run).
    mass, sphere_radius : float
        kg, m.
    tracer_index : int
        Which sphere of ``pos`` the camera tracks.
    lag_s : float
        Δt of Eq. (12) in s.
    dish_radius, drive_frequency : float
        R (m) and f_d (Hz) for f_hyp.
    align : {'auto', 'time', 'frame'}
        How the bias decomposition matches track frames to trajectory samples
        (:func:`analysis.estimators.tracer_bias`).

    Returns
    -------
    dict
        Keys :data:`RESULT_COLUMNS`; floats (NaN where not computable) and a
        ``notes`` string.
    """
    rec = {k: math.nan for k in RESULT_COLUMNS}
    notes: list[str] = []
    have_traj = pos is not None
    if have_traj:
        if t is None or vel is None:
            raise ValueError("t, pos and vel must be given together")
        t, dt = _checks.time_grid(t)
        pos = _checks.vectors(pos, "pos", t.size)
        vel = _checks.vectors(vel, "vel", t.size)
        n = pos.shape[1]
        if n_spheres is not None and int(n_spheres) != n:
            raise ValueError(f"n_spheres = {n_spheres} but pos holds {n} spheres")
        rec.update(N=float(n), n_frames=float(t.size), dt_s=dt,
                   duration_s=float(t[-1] - t[0]) + (dt if np.isfinite(dt) else 0.0))
        _put(rec, notes, "fcc", f_cc(t, pos, vel), "fcc_block_s")
        _put(rec, notes, "fcm", f_cm(t, pos, vel, r_min=R_STAR_MIN_RADII * sphere_radius))
        _put(rec, notes, "fcm_all", f_cm(t, pos, vel))
        _put(rec, notes, "fcom", com_orbit_frequency(t, pos))
        _put(rec, notes, "ekin", kinetic_energy(t, vel, mass), "ekin_block_s")
        if omega is not None:
            _put(rec, notes, "ekin_rot", rotational_kinetic_energy(t, omega, mass, sphere_radius))
        if not 0 <= int(tracer_index) < n:
            raise ValueError(f"tracer_index must be in 0..{n - 1}, got {tracer_index!r}")
        true_xy = pos[:, int(tracer_index), :2]
        _orbit_columns(rec, notes, t, pos, vel, tracer_index, sphere_radius, dish_radius,
                       drive_frequency)
        _put(rec, notes, "fcc_tracer_true", path_f_cc(t, true_xy, what="true tracer"))
        _put(rec, notes, "ekin_tracer_true",
             path_kinetic_energy(t, true_xy, mass, lag_s=lag_s, what="true tracer"))
    else:
        if n_spheres is None:
            raise ValueError("n_spheres is required when no trajectory (pos) is given")
        n = int(n_spheres)
        if n < 1:
            raise ValueError(f"n_spheres must be >= 1, got {n_spheres!r}")
        rec["N"] = float(n)
    rec["fhyp_cub"] = f_hyp(n, "cubic", dish_radius=dish_radius, sphere_radius=sphere_radius,
                            drive_frequency=drive_frequency)
    rec["fhyp_rlp"] = f_hyp(n, "rlp", dish_radius=dish_radius, sphere_radius=sphere_radius,
                            drive_frequency=drive_frequency)
    if track is not None:
        _, xy, _ = track_positions(track)
        rec["n_track_frames"] = float(xy.shape[0])
        rec["n_found"] = float(np.all(np.isfinite(xy), axis=1).sum())
        fe = tracer_f_cc(track)
        ee = tracer_kinetic_energy(track, mass, lag_s=lag_s)
        _put(rec, notes, "fcc_tracer", fe, "fcc_tracer_block_s")
        _put(rec, notes, "ekin_tracer", ee, "ekin_tracer_block_s")
        rec["n_steps_fcc_tracer"] = float(fe.n_samples)
        rec["n_pairs_ekin_tracer"] = float(ee.n_samples)
        if have_traj and t.size >= 2:
            try:
                b = tracer_bias(t, pos, vel, track, mass, tracer_index=tracer_index, lag_s=lag_s,
                                align=align)
            except ValueError as err:  # e.g. camera on another time grid
                notes.append(f"bias decomposition skipped: {err}")
            else:
                for q, parts in (("ekin", b.ekin), ("fcc", b.fcc)):
                    for p in BIAS_PARTS:
                        est = getattr(parts, _PART_FIELDS[p])
                        rec[f"{q}_bias_{p}"] = est.value
                        rec[f"{q}_bias_{p}_err"] = est.stderr
                if b.alignment != "time":
                    notes.append(f"bias: track matched to the trajectory by {b.alignment}")
                rec["sigma_track_m"] = b.sigma_m
                rec["ekin_noise_predicted"] = b.ekin_noise_predicted
    rec["notes"] = " | ".join(notes)
    return rec


def results_table(records) -> pd.DataFrame:
    """Records (dicts from :func:`result_record`) → DataFrame sorted by N."""
    df = pd.DataFrame(list(records))
    missing = [c for c in ("N",) if c not in df.columns]
    if missing:
        raise ValueError(f"records lack column(s) {missing}")
    return df.sort_values("N").reset_index(drop=True)


@dataclass(frozen=True)
class PhaseBoundaries:
    """The three E_kin phases of Fig. 10 from a 3-segment piecewise-linear fit.

    Attributes
    ----------
    boundaries, boundaries_err : ndarray, shape (2,)
        The N of the two breakpoints and their errors.
    slopes, slopes_err : ndarray, shape (3,)
        dE_kin/dN in each phase (J per sphere).
    fit : PiecewiseLinearFit
    matches_paper : bool
        Slope 1 within 2σ of 0, slope 2 > 0 by 2σ, slope 3 <= 0 within 2σ
        (the paper's zero → positive → non-positive, claim C8).
    note : str
    """

    boundaries: np.ndarray
    boundaries_err: np.ndarray
    slopes: np.ndarray
    slopes_err: np.ndarray
    fit: PiecewiseLinearFit
    matches_paper: bool
    note: str = ""


def _columns(results, y, yerr):
    if not isinstance(results, pd.DataFrame):
        raise ValueError(f"results must be a DataFrame, got {type(results).__name__}")
    for c in ("N", y) + ((yerr,) if yerr else ()):
        if c not in results.columns:
            raise ValueError(f"results lacks column {c!r}")
    x = results["N"].to_numpy(float)
    yy = results[y].to_numpy(float)
    ee = results[yerr].to_numpy(float) if yerr else None
    if ee is not None:
        # a zero or NaN error bar (e.g. a frozen cluster) would get infinite weight
        bad = ~(np.isfinite(ee) & (ee > 0))
        if bad.all():
            # no error bar at all: an unweighted fit, its errors from the scatter
            # (a made-up floor would set the errors' scale, and with it the verdicts)
            ee = None
        elif bad.any():
            ee = np.where(bad, np.nanmedian(np.where(bad, np.nan, ee)), ee)
    return x, yy, ee


def phase_boundaries(results: pd.DataFrame, column: str = "ekin",
                     err_column: str | None = "ekin_err", *, n_boot: int = 0,
                     seed: int = 0) -> PhaseBoundaries:
    """The N where dE_kin/dN changes (Fig. 10), no hand-picked N.

    Fits E_kin(N) by a continuous 3-segment piecewise-linear function with
    both breakpoints free (:func:`analysis.statistics.fit_piecewise_linear`)
    and reports the breakpoints with their errors.

    Parameters
    ----------
    results : DataFrame
        Columns ``N``, ``column`` and ``err_column``.
    column, err_column : str
        Which E_kin (``ekin`` for the ensemble, ``ekin_tracer`` for the camera).
    n_boot : int
        Parametric-bootstrap replicates for the breakpoint errors (0: Jacobian).
    """
    x, y, e = _columns(results, column, err_column)
    fit = fit_piecewise_linear(x, y, e, n_breaks=2, n_boot=n_boot, seed=seed)
    s, se = fit.slopes, fit.slopes_err
    ok = bool(abs(s[0]) <= 2 * se[0] and s[1] > 2 * se[1] and s[2] <= 2 * se[2])
    return PhaseBoundaries(fit.breakpoints, fit.breakpoints_err, s, se, fit, ok, fit.note)


def fcc_sign_change(results: pd.DataFrame, column: str = "fcc",
                    err_column: str | None = "fcc_err", *, n_breaks: int = 2) -> Estimate:
    """The N where f_cc changes sign from rotation (> 0) to reptation (< 0), Fig. 8.

    The root of a continuous piecewise-linear fit to f_cc(N) (breakpoints
    free), with a delta-method error from the fit's covariance.
    """
    x, y, e = _columns(results, column, err_column)
    fit = fit_piecewise_linear(x, y, e, n_breaks=n_breaks)
    return zero_crossing(fit, direction="down")
