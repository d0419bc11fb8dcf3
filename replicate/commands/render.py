"""``replicate render RUN --out clip.mp4``: film a simulated trajectory with the synthetic camera.

RUN is a trajectory HDF5 file (datasets ``t`` (T,), ``pos`` (T, N, 3) m in the
dish frame, ``vel`` (T, N, 3) m/s; attribute ``scene_toml``). The output is a
video any player opens (.mp4, .avi, .mov) or, for a path without a video
suffix, a folder of PNGs; ``--truth`` writes the exact tracer position per
frame as CSV (the Track's columns).
"""

from __future__ import annotations


def add_parser(subparsers):
    p = subparsers.add_parser("render", help="render a trajectory to a video with the synthetic camera",
                              description=__doc__)
    p.add_argument("run", help="trajectory HDF5 file")
    p.add_argument("--out", required=True, help="output video (.mp4/.avi/.mov) or PNG folder")
    p.add_argument("--tracer", type=int, default=None,
                   help="index of the black tracer (default: the sphere farthest from the "
                        "dish centre in the first frame)")
    p.add_argument("--frames", default=None, metavar="START:STOP",
                   help="render only this slice of frames")
    p.add_argument("--truth", default=None, help="write the exact tracer position CSV here")
    g = p.add_argument_group("image effects (all off by default)")
    g.add_argument("--blur", action="store_true", help="exposure motion blur (1/100 s)")
    g.add_argument("--noise", type=float, default=0.0, metavar="SIGMA", help="sensor noise, grey levels")
    g.add_argument("--illumination", type=float, default=0.0, metavar="A",
                   help="non-uniform illumination, relative amplitude")
    g.add_argument("--highlight", type=float, default=0.0, metavar="H",
                   help="specular highlight on the tracer, 0..1")
    g.add_argument("--defocus", type=float, default=0.0, metavar="SIGMA", help="defocus, px")
    g.add_argument("--jpeg", type=int, default=0, metavar="Q", help="JPEG quality (0 = off)")
    g.add_argument("--dust", type=int, default=0, metavar="N", help="dark specks on the optics")
    g.add_argument("--outline", type=float, default=0.0, metavar="DEPTH",
                   help="faint outline of the white spheres, grey levels")
    g.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)
    return p


def _slice(text, n):
    if text is None:
        return slice(0, n)
    try:
        a, b = (text.split(":") + [""])[:2]
        return slice(int(a) if a else 0, int(b) if b else n)
    except ValueError:
        raise ValueError(f"--frames {text!r} is not allowed: START:STOP with integers") from None


def run(args) -> int:
    from pathlib import Path

    from replicate.outputs import check_output_file, check_video_output

    check_video_output(args.out, "--out")
    check_output_file(args.truth, "--truth")

    import numpy as np
    import pandas as pd

    import vision
    from sim.trajectory import open_trajectory_file

    path = Path(args.run)
    if not path.exists():
        raise FileNotFoundError(f"no such trajectory file: {path}")
    try:
        # also a killed run's .partial (its datasets may differ by one block)
        with open_trajectory_file(path) as f:
            missing = [k for k in ("t", "pos") if k not in f]
            if missing:
                raise ValueError(f"{path}: not a trajectory file, missing datasets {missing}")
            n_t = min(f["pos"].shape[0], f["t"].shape[0])
            sl = slice(*_slice(args.frames, n_t).indices(n_t))
            t = f["t"][sl]
            pos = f["pos"][sl]
            vel = f["vel"][sl] if (args.blur and "vel" in f) else None
    except OSError as exc:
        raise ValueError(f"cannot read trajectory {path}: {exc}") from None
    if len(t) == 0:
        raise ValueError(f"{path}: no frames in the slice {args.frames!r}")
    if args.blur and vel is None:
        raise ValueError(f"{path}: --blur needs the dataset 'vel'")
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.02
    if args.tracer is None:
        r0 = np.hypot(pos[0, :, 0], pos[0, :, 1])
        tracer = int(np.nanargmax(r0))
    else:
        tracer = args.tracer
    cam = vision.Camera(frame_interval_s=dt, exposure_s=min(0.01, dt), motion_blur=args.blur,
                        noise_sigma=args.noise, illumination=args.illumination,
                        highlight=args.highlight, defocus_sigma_px=args.defocus,
                        jpeg_quality=args.jpeg, dust=args.dust, outline_depth=args.outline,
                        seed=args.seed)
    frames = vision.render_frames(pos, tracer, cam, vel)
    n = vision.write_video(frames, args.out, fps=1.0 / dt, progress=True, total=len(t))
    print(f"rendered {n} frames of {path} (tracer {tracer}, {1 / dt:g} frames/s) to {args.out}")
    if args.truth:
        xy = vision.tracer_truth_px(pos, tracer, cam)
        cal = vision.Calibration.from_camera(cam)
        x_mm, y_mm = cal.to_mm(xy[:, 0], xy[:, 1])
        pd.DataFrame({"frame": np.arange(len(t)), "x": xy[:, 0], "y": xy[:, 1],
                      "t_s": t - t[0], "x_mm": x_mm, "y_mm": y_mm,
                      "found": np.isfinite(xy).all(axis=1)}).to_csv(args.truth, index=False)
        print(f"ground truth written to {args.truth}")
    return 0
