"""The benchmark runs on a tiny case and returns a sensible table and plot."""

import numpy as np

from vision.bench import bench_track, plot_bench


def test_bench_tiny_case(tmp_path):
    df = bench_track(n_frames=6, n_white=3, detectors=("paper", "improved", "opencv"),
                     effects=("clean", "noise"), repeat=1, corpus_frames=7,
                     corpus_effects=("clean", "mjpeg"), corpus_folder=tmp_path,
                     corpus_setups=("small",), pipeline_ns=(4,), pipeline_frames=6)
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
    # the pipeline's camera alone and its render + track, at the scene size asked for
    pipe = df[df.kind == "pipeline"]
    assert list(pipe["detector"]) == ["render", "paper"] and (pipe["n_spheres"] == 4).all()
    assert (pipe["frames_per_s"] > 0).all() and (pipe["n_frames"] == 6).all()
    assert (pipe["cpu_us_per_frame"] > 0).all()
    path = plot_bench(df, tmp_path / "b.png")
    assert (tmp_path / "b.png").stat().st_size > 1000 and path.endswith("b.png")


def test_the_bench_films_with_the_pipelines_camera():
    # the pipeline rows time what `replicate run` films and tracks with: the same
    # Camera, and by default the same detector
    import inspect

    from replicate.pipeline import PipelineOptions
    from vision import Camera
    from vision.bench import EFFECTS, PIPELINE_EFFECT

    assert PipelineOptions().camera() == Camera().with_effects(**EFFECTS[PIPELINE_EFFECT])
    default = inspect.signature(bench_track).parameters["pipeline_detector"].default
    assert default == PipelineOptions().detector


def test_bench_refuses_a_bad_pipeline_request():
    import pytest

    with pytest.raises(ValueError, match="pipeline_ns"):
        bench_track(n_frames=2, effects=("clean",), detectors=("paper",), corpus_frames=0,
                    pipeline_ns=(0,))
