"""Never a confident wrong answer (issue 13 item 6): frames that do not match the
calibration, two dark blobs, bit depths, float data, a saved calibration."""

import argparse
import json
import warnings

import cv2
import numpy as np
import pandas as pd
import pytest

import vision
from replicate.commands import track as track_cmd
from vision import Calibration, Camera, open_frames, render_frames, tracer_truth_px, track_frames
from vision.detectors import AMBIGUOUS, DETECTOR_STATUS, FOUND
from vision.io import BitDepthWarning

CAM = Camera()
CAL = Calibration.from_camera(CAM)


def parse(argv):
    parser = argparse.ArgumentParser()
    track_cmd.add_parser(parser.add_subparsers(dest="verb"))
    return parser.parse_args(argv)


def two_tracers(n=12, seed=4):
    """Frames with two black spheres 40 .. 70 mm apart, and with one."""
    rng = np.random.default_rng(seed)
    pos = np.zeros((n, 2, 2))
    for k in range(n):
        a = rng.uniform(0, 2 * np.pi)
        d = rng.uniform(0.04, 0.07)
        c = rng.uniform(-0.005, 0.005, 2)
        pos[k, 0] = c + 0.5 * d * np.array([np.cos(a), np.sin(a)])
        pos[k, 1] = c - 0.5 * d * np.array([np.cos(a), np.sin(a)])
    one = list(render_frames(pos, 0, CAM.with_effects(white_contrast=0.0)))
    other = list(render_frames(pos[:, ::-1], 0, CAM.with_effects(white_contrast=0.0)))
    return [np.minimum(a, b) for a, b in zip(one, other)], one, pos


@pytest.mark.parametrize("detector", ["paper", "improved", "opencv", "skimage"])
def test_two_dark_blobs_are_flagged_not_resolved(detector):
    both, one, _ = two_tracers()
    for f in both:
        x, y, status = DETECTOR_STATUS[detector](f, CAL)
        assert status == AMBIGUOUS and np.isnan(x) and np.isnan(y)
    assert all(DETECTOR_STATUS[detector](f, CAL)[2] == FOUND for f in one)


def test_track_marks_ambiguous_frames():
    both, one, pos = two_tracers(6)
    frames = both[:3] + one[3:]
    df = track_frames(frames, calibration=CAL)
    assert df["ambiguous"].tolist() == [True] * 3 + [False] * 3
    assert not df["found"][:3].any() and df["x"][:3].isna().all()
    truth = tracer_truth_px(pos[3:], 0, CAM)
    np.testing.assert_allclose(df[["x", "y"]].to_numpy()[3:], truth, atol=0.05)


def test_frames_that_change_size_are_refused(tmp_path):
    pos = np.zeros((4, 1, 2))
    small = list(render_frames(pos, 0, CAM))
    big = list(render_frames(pos, 0, CAM.with_effects(width=320, height=320)))
    for k, f in enumerate(small[:2] + big[:2]):
        cv2.imwrite(str(tmp_path / f"f{k}.png"), f)
    with pytest.raises(ValueError, match=r"frame 2 is 320 x 320 px.*256 x 256"):
        track_frames(open_frames(tmp_path))
    cal = vision.calibrate(small[0])
    with pytest.raises(ValueError, match="does not match the calibration"):
        cal.check_frame(big[0].shape)


def test_12_bit_data_in_16_bit_files(tmp_path, capsys):
    # 12-bit data (0 .. 4095) in 16-bit PNGs: taken as 12-bit (with a warning
    # saying so), so the tracer is found in every frame; without detection
    # (given 16 bits) the frames are nearly black: a warning, and no tracer
    # (the floor is below the detector's "too dark" level).
    pos = np.array([[[0.01, 0.02]], [[-0.03, 0.01]], [[0.0, -0.04]]])
    frames = list(render_frames(pos, 0, CAM))
    for k, f in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"f{k}.png"), (f.astype(np.int64) * 4095 // 255).astype(np.uint16))
    with pytest.warns(BitDepthWarning, match="taken as 12-bit"):
        seq = open_frames(tmp_path)
    assert seq.bit_depth == 12
    np.testing.assert_allclose(seq.get_frame(1).astype(int), frames[1].astype(int), atol=1)
    df = track_frames(seq, calibration=CAL)
    assert df["found"].all()
    np.testing.assert_allclose(df[["x", "y"]], tracer_truth_px(pos, 0, CAM), atol=0.05)
    args = parse(["track", str(tmp_path), "--out", str(tmp_path / "t.csv"), "--bit-depth", "16"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "nearly black" in out and "found in 0 (0.0 %)" in out


def test_float_tiffs_keep_one_scale(tmp_path):
    # Float frames in [0, 1]: one hot pixel in frame 1 must not rescale it.
    pos = np.array([[[0.01, 0.02]], [[-0.03, 0.01]]])
    frames = [f.astype(np.float32) / 255 for f in render_frames(pos, 0, CAM)]
    frames[1][5, 5] = 40.0
    for k, f in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"f{k}.tif"), f)
    seq = open_frames(tmp_path)
    a = seq.get_frame(0)
    with pytest.warns(BitDepthWarning, match="clipped"):
        b = seq.get_frame(1)
    ref = next(render_frames(pos[1:], 0, CAM))
    assert a.dtype == np.uint8 and b[5, 5] == 255
    np.testing.assert_array_equal(np.delete(b.ravel(), 5 * 256 + 5),
                                  np.delete(ref.ravel(), 5 * 256 + 5))


def test_calibration_saved_once_and_reused(tmp_path, capsys):
    pos = np.zeros((5, 2, 2))
    pos[:, 0, 0] = np.linspace(-0.03, 0.03, 5)
    pos[:, 1] = [0.02, 0.02]
    clip = tmp_path / "a.avi"
    vision.write_video(render_frames(pos, 0, CAM), clip)
    out = tmp_path / "a.csv"
    args = parse(["track", str(clip), "--out", str(out)])
    assert args.func(args) == 0
    saved = tmp_path / "a.csv.calibration.json"
    cal = Calibration.load(saved)
    assert cal.source == "file" and cal.frame_shape == (256, 256)
    assert json.loads(saved.read_text())["sigma_cx_px"] > 0
    out2 = tmp_path / "b.csv"
    args = parse(["track", str(clip), "--out", str(out2), "--calibration", str(saved)])
    assert args.func(args) == 0
    assert "source: file" in capsys.readouterr().out
    a, b = pd.read_csv(out), pd.read_csv(out2)
    np.testing.assert_allclose(a[["x_mm", "y_mm"]], b[["x_mm", "y_mm"]], atol=1e-9)
    with pytest.raises(FileNotFoundError, match="nope.json"):
        Calibration.load(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(ValueError, match="lacks"):
        Calibration.load(tmp_path / "bad.json")


def test_ellipse_calibration_maps_mm_both_ways():
    cal = Calibration(120.0, 110.0, 2.0, 100.0, axis_ratio=0.95, ellipse_angle_rad=0.4)
    x, y = cal.to_px(np.array([50.0, 0.0, -20.0]), np.array([0.0, 50.0, 7.0]))
    xm, ym = cal.to_mm(x, y)
    np.testing.assert_allclose(xm, [50.0, 0.0, -20.0], atol=1e-12)
    np.testing.assert_allclose(ym, [0.0, 50.0, 7.0], atol=1e-12)
    # the rim (50 mm) lies on the ellipse: semi-axes 100 px and 95 px
    t = np.linspace(0, 2 * np.pi, 30)
    u, v = cal.to_px(50 * np.cos(t), 50 * np.sin(t))
    r = np.hypot(u - 120, v - 110)
    assert 99.9 < r.max() <= 100 + 1e-9 and 95 - 1e-9 <= r.min() < 95.1
    with pytest.raises(ValueError, match="axis_ratio"):
        Calibration(1, 1, 1, 1, axis_ratio=1.2)
