"""The benchmark runs on a tiny case and returns a sensible table and plot."""

import numpy as np

from vision.bench import bench_track, plot_bench


def test_bench_tiny_case(tmp_path):
    df = bench_track(n_frames=6, n_white=3, detectors=("paper", "improved", "opencv"),
                     effects=("clean", "noise"), repeat=1, corpus_frames=7,
                     corpus_effects=("clean", "mjpeg"), corpus_folder=tmp_path,
                     corpus_setups=("small",))
    det = df[df.kind == "detect"]
    # 2 corpora x 3 detectors x 2 effects x (all, wall)
    assert len(det) == 24 and len(df[df.kind == "render"]) == 2
    assert set(det["corpus"]) == {"camera", "independent"}
    assert set(det["subset"]) == {"all", "wall"}
    assert (det["us_per_frame"] > 0).all() and np.isfinite(det["rms_px"]).all()
    imp = det[(det.detector == "improved") & (det.effect == "clean") & (det.corpus == "camera")
              & (det.subset == "all")]
    assert float(imp["rms_px"].iloc[0]) < 0.05
    # the frames without a tracer, and the calibration of each independent setup
    assert (det["n_false_frames"] > 0).all()
    assert len(df[df.kind == "calibrate"]) == 1
    path = plot_bench(df, tmp_path / "b.png")
    assert (tmp_path / "b.png").stat().st_size > 1000 and path.endswith("b.png")
