"""Part 4: the camera side, per frame and end to end.

``camera_bench``: :func:`vision.bench.bench_track` (every detector on every
image effect, RMS error against the renderer's exact ground truth, µs per
frame) repeated on independent random scenes, so each number has a spread.

``e2e``: what the tracker's error does to the experiment-side estimators. A
swirled-dish run is filmed with each image effect and tracked with each
detector (the pipeline's path: ``vision.render_frames`` →
``vision.track_frames``, calibrated from the images); f_cc and E_kin from the
track (``analysis.tracer_f_cc``, ``analysis.tracer_kinetic_energy``) are
compared with the same estimators on the true tracer path
(``analysis.path_f_cc``, ``analysis.path_kinetic_energy``).
"""
from __future__ import annotations

import time

import numpy as np

from replicate.study.config import StudyConfig

__all__ = ["camera_units", "run_camera", "e2e_units", "run_e2e", "effects"]


def effects(cfg: StudyConfig) -> tuple:
    from vision.bench import EFFECTS

    return tuple(EFFECTS) if cfg.name != "tiny" else ("clean", "noise")


def camera_units(cfg: StudyConfig) -> list[dict]:
    return [dict(repeat=r) for r in range(cfg.camera_repeats)]


def run_camera(cfg: StudyConfig, repeat: int) -> list[dict]:
    from vision.bench import bench_track

    df = bench_track(n_frames=cfg.camera_frames, detectors=cfg.camera_detectors,
                     effects=effects(cfg), seed=1000 + repeat, repeat=1,
                     trackpy_frames=min(40, cfg.camera_frames))
    df["repeat"] = repeat
    return df.to_dict("records")


def e2e_units(cfg: StudyConfig) -> list[dict]:
    return [dict(n=n, seed=s) for n in cfg.e2e_ns for s in range(cfg.e2e_seeds)]


def run_e2e(cfg: StudyConfig, n: int, seed: int) -> list[dict]:
    """One run filmed with every effect, tracked by every detector."""
    import analysis
    import vision
    from sim import Scene, simulate
    from vision.bench import EFFECTS

    from replicate.pipeline import choose_tracer

    scene = Scene().replace(**{"run.n": n, "run.seed": seed, "run.relax": cfg.e2e_relax,
                               "run.record": cfg.e2e_record})
    traj = simulate(scene, progress=False)
    t = traj.t - traj.t[0]
    tracer = choose_tracer(traj.pos[0])
    true_xy = traj.pos[:, tracer, :2]
    true_fcc = analysis.path_f_cc(t, true_xy).value
    true_ekin = analysis.path_kinetic_energy(t, true_xy, scene.mass).value
    rows = []
    for effect in effects(cfg):
        camera = vision.Camera().with_effects(**EFFECTS[effect])
        t0 = time.perf_counter()
        frames = list(vision.render_frames(traj.pos, tracer, camera, traj.vel))
        render_us = 1e6 * (time.perf_counter() - t0) / len(frames)
        for detector in cfg.e2e_detectors:
            t0 = time.perf_counter()
            track = vision.track_frames(frames, detector=detector,
                                        frame_interval_s=scene.run.sample_interval,
                                        total=len(frames))
            track_us = 1e6 * (time.perf_counter() - t0) / len(frames)
            xy = np.column_stack([track["x_mm"].to_numpy(float), track["y_mm"].to_numpy(float)])
            err = np.hypot(*(xy - 1e3 * true_xy).T)
            fcc = analysis.tracer_f_cc(track).value
            ekin = analysis.tracer_kinetic_energy(track, scene.mass).value
            rows.append(dict(n=n, seed=seed, effect=effect, detector=detector,
                             frames=len(frames), found=float(track["found"].mean()),
                             rms_mm=float(np.sqrt(np.nanmean(err**2))),
                             fcc_true=true_fcc, fcc_track=fcc, fcc_err=fcc - true_fcc,
                             ekin_true=true_ekin, ekin_track=ekin, ekin_err=ekin - true_ekin,
                             ekin_rel_err=(ekin - true_ekin) / true_ekin,
                             render_us_per_frame=render_us, track_us_per_frame=track_us))
    return rows
