"""The camera's frames: what they look like is fixed (golden frames from before the
speed-up), closed forms for what a sphere adds and what the blur keeps, the noise's
model per grey level, and the pipeline's render -> track."""

import math
from pathlib import Path

import numpy as np
import pytest

from vision import Camera, SyntheticVideo, random_scenes, render_and_track, render_frames
from vision.synthetic import cluster_scenes

# The golden frames: per 16x16-pixel block, the sum of the grey values of each frame
# (tests/data/camera_golden_blocks.npz, 20 frames per case), rendered by main at
# f37dd25, before frames were rendered in blocks by one kernel per effect set (the
# frames after were bit-identical: sha256 60fc2caa..., c8d184b9..., df73be0a...,
# e6189aa9... for pipeline, clean, effects, defocus). Block sums, not a digest: the
# camera's arithmetic is IEEE double without fastmath, but asin / exp come from the
# platform's math library, whose last bit may differ on another machine and round a
# rim pixel the other way (one grey level in one pixel). A real change of how frames
# look moves rim blocks by far more: every sphere shifted by 0.02 px, by up to 56-58;
# by 0.05 px, 139-143 (measured on the clean and pipeline cases). A deliberate change
# must regenerate the file and say so.
GOLDEN_BLOCKS = Path(__file__).parent / "data" / "camera_golden_blocks.npz"
GOLDEN = ("clean", "defocus", "effects", "pipeline")


def _golden_case(name):
    if name == "pipeline":  # the pipeline's camera on a 41-sphere swirling cluster
        pos, vel = cluster_scenes(20, 41, seed=2, speed_m_s=0.1)
        return pos, vel, Camera(motion_blur=True, noise_sigma=2.0)
    pos, vel = random_scenes(20, 12, seed=5, speed_m_s=0.1)
    cam = {"clean": Camera(),
           "effects": Camera(motion_blur=True, noise_sigma=3.0, illumination=0.2, highlight=0.8,
                             dust=10, outline_depth=20.0),
           "defocus": Camera(motion_blur=True, noise_sigma=2.0, defocus_sigma_px=1.0)}[name]
    return pos, vel, cam


@pytest.mark.parametrize("name", GOLDEN)
def test_frames_are_those_main_rendered_before_the_speed_up(name):
    pos, vel, cam = _golden_case(name)
    frames = np.stack(list(render_frames(pos, 0, cam, vel)))
    blocks = frames.reshape(len(frames), 16, 16, 16, 16).astype(np.int64).sum(axis=(2, 4))
    golden = np.load(GOLDEN_BLOCKS)[name].astype(np.int64)
    assert blocks.shape == golden.shape
    difference = np.abs(blocks - golden)
    # measured on this machine: 0 everywhere (the frames are bit-identical)
    assert difference.max() <= 16, np.unravel_index(difference.argmax(), difference.shape)
    assert difference.mean() <= 0.5


def test_frames_do_not_depend_on_the_block_they_are_rendered_in():
    # 40 frames stream in blocks of 16; each frame rendered alone (its own block) is
    # the same, noise included (seeded per frame index).
    pos, vel = random_scenes(40, 12, seed=8, speed_m_s=0.1)
    video = SyntheticVideo(pos, 0, Camera(motion_blur=True, noise_sigma=2.0), vel)
    streamed = list(video)
    assert len(streamed) == 40 and len({id(f) for f in streamed}) == 40
    for k in (0, 15, 16, 17, 31, 32, 39):
        assert np.array_equal(video.get_frame(k), streamed[k]), k


def _excess(frames, floor):
    return (np.stack(frames).astype(float) - floor).sum(axis=(1, 2))


def test_white_sphere_adds_contrast_times_its_area():
    # The signed-distance coverage clip(r + 1/2 - d, 0, 1) integrates over the plane
    # to pi (r^2 + 1/12) (closed form); the pixel sum of a smooth profile is that
    # integral, so a sphere adds contrast * pi (r^2 + 1/12) grey levels, up to the
    # 8-bit rounding of its ~80 rim pixels (< 0.2 %). Blurred, it adds the same:
    # averaging over sub-positions moves brightness, it never makes or loses any.
    cam = Camera(white_contrast=40.0, background_level=100.0)
    pos, vel = random_scenes(6, 1, seed=3, wall_fraction=0.0, speed_m_s=0.2)
    pos = pos[:, 1:]  # the white sphere alone, no tracer
    vel = vel[:, 1:]
    floor = next(render_frames(np.full((1, 1, 2), np.nan), None, cam)).astype(float)
    r = cam.sphere_radius_px
    area = math.pi * (r * r + 1.0 / 12.0)
    still = _excess(list(render_frames(pos, None, cam)), floor)
    blurred = _excess(list(render_frames(pos, None, cam.with_effects(motion_blur=True), vel)),
                      floor)
    np.testing.assert_allclose(still, 40.0 * area, rtol=2e-3)
    np.testing.assert_allclose(blurred, 40.0 * area, rtol=2e-3)


def test_motion_blur_conserves_the_tracers_darkness():
    # The tracer's exact coverage integrates to pi r^2: darkness (floor - tracer) pi r^2,
    # still and smeared over the exposure alike (8-bit rounding of the rim: 0.2 %).
    cam = Camera(white_contrast=0.0, motion_blur=True)
    pos, vel = random_scenes(6, 0, seed=4, wall_fraction=0.0, speed_m_s=0.3)
    pos = 0.6 * pos  # the smear (6 px) stays on the floor
    floor = next(render_frames(np.full((1, 1, 2), np.nan), None, cam,
                               np.zeros((1, 1, 2)))).astype(float)
    dark = -_excess(list(render_frames(pos, 0, cam, vel)), floor)
    np.testing.assert_allclose(dark, (200.0 - 30.0) * math.pi * cam.sphere_radius_px ** 2,
                               rtol=2e-3)


@pytest.mark.parametrize("level", [30.0, 127.3, 200.0])
def test_noise_model_per_grey_level(level):
    # The sensor model: out = round(v + sigma z), z ~ N(0, 1) independent per pixel
    # and frame. For a uniform floor at v, E[out] and Var[out] follow from the
    # normal distribution summed over the integer bins (closed form below, no
    # sampling); neighbouring pixels and consecutive frames are uncorrelated.
    from scipy.stats import norm

    sigma = 2.0
    cam = Camera(background_level=level, wall_level=level, outside_level=level,
                 noise_sigma=sigma)  # one grey level everywhere
    frames = np.stack(list(render_frames(np.full((24, 1, 2), np.nan), None, cam)))
    inner = frames[:, 8:-8, 8:-8].astype(float)
    k = np.arange(math.floor(level - 10 * sigma), math.ceil(level + 10 * sigma) + 1)
    p = norm.cdf((k + 0.5 - level) / sigma) - norm.cdf((k - 0.5 - level) / sigma)
    mean = (p * k).sum()
    var = (p * (k - mean) ** 2).sum()
    n = inner.size
    assert inner.mean() == pytest.approx(mean, abs=5 * math.sqrt(var / n))
    assert inner.var() == pytest.approx(var, rel=5 * math.sqrt(2.0 / n) + 1e-3)
    d = inner - inner.mean()
    for a, b in ((d[:, :, 1:], d[:, :, :-1]), (d[:, 1:], d[:, :-1]),
                 (d[:, 1:, 1:], d[:, :-1, :-1]), (d[1:], d[:-1])):
        assert abs((a * b).mean() / var) < 5 / math.sqrt(a.size)


def test_cluster_scenes_are_a_rigid_swirl_inside_the_dish():
    pos, vel = cluster_scenes(30, 78, seed=1, speed_m_s=0.1)
    r = np.hypot(pos[..., 0], pos[..., 1])
    assert pos.shape == (30, 78, 2) and r.max() <= 0.045 + 1e-12
    # sphere 0 is the farthest out and moves at the given speed; distances are kept
    assert np.all(r[:, 0] >= r.max(axis=1) - 1e-15)
    assert np.hypot(*vel[:, 0].T) == pytest.approx(0.1)
    d0 = np.hypot(*(pos[0, :, None] - pos[0, None]).transpose(2, 0, 1))
    d9 = np.hypot(*(pos[9, :, None] - pos[9, None]).transpose(2, 0, 1))
    np.testing.assert_allclose(d0, d9, atol=1e-12)
    # the positions advance by the velocities: the chord of a turn by omega dt is the
    # mean of the two end velocities times dt up to v (omega dt)^2 / 12 = 1.6e-5 m/s
    step = (pos[1] - pos[0]) / 0.02
    np.testing.assert_allclose(step, 0.5 * (vel[0] + vel[1]), atol=2e-5)
    with pytest.raises(ValueError, match="n = 0"):
        cluster_scenes(3, 0)


def test_render_and_track_follows_the_tracer_of_a_swirling_cluster():
    # What the pipeline does (render -> calibrate on frame 0 -> paper detector) against
    # the exact tracer position: the paper detector's error is < 1 px at this scale.
    cam = Camera(motion_blur=True, noise_sigma=2.0)
    pos, vel = cluster_scenes(12, 20, seed=3, speed_m_s=0.1)
    track = render_and_track(pos, 0, cam, vel, detector="paper")
    assert len(track) == 12 and track["found"].all()
    err_mm = np.hypot(track["x_mm"] - 1e3 * pos[:, 0, 0], track["y_mm"] - 1e3 * pos[:, 0, 1])
    assert err_mm.max() < 1.0 / cam.px_per_mm
    with pytest.raises(ValueError, match="no time steps"):
        render_and_track(pos[:0], 0, cam, vel[:0])


def test_frame_kernels_load_from_the_disk_cache_in_a_new_process(tmp_path):
    # Each pipeline worker is a new process: the camera's kernels must load from
    # numba's disk cache, not compile again (seconds per worker). A second process
    # rendering the same effects saves nothing new to the cache.
    import os
    import subprocess
    import sys

    code = ("import numpy as np, vision; p, v = vision.random_scenes(2, 3, speed_m_s=0.1); "
            "list(vision.render_frames(p, 0, vision.Camera(motion_blur=True, noise_sigma=2.0), v))")
    env = dict(os.environ, NUMBA_DEBUG_CACHE="1", NUMBA_CACHE_DIR=str(tmp_path))
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           check=True) for _ in range(2)]
    assert "data saved" in runs[0].stdout
    saved = [line for line in runs[1].stdout.splitlines()
             if "data saved" in line and "vision" in line.replace("\\", "/")]
    assert saved == []
