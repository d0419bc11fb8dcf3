"""The synthetic camera against closed forms and its own geometric contract."""

import math
import types

import numpy as np
import pytest

from vision import Camera, render_frame, render_frames, tracer_truth_px
from vision.camera import _disc_image_coverage

CAM = Camera()


@pytest.mark.parametrize("cx,cy,r", [(19.3, 20.71, 10.7), (20.0, 20.0, 3.2), (18.55, 21.05, 0.6)])
def test_exact_coverage_area_is_pi_r2(cx, cy, r):
    cov = _disc_image_coverage(42, 42, cx, cy, r)
    assert cov.min() >= 0 and cov.max() <= 1 + 1e-12
    assert cov.sum() == pytest.approx(math.pi * r * r, rel=1e-12)


def test_coverage_of_quarter_discs():
    # A small disc centred on a pixel corner: a quarter disc in each of the
    # four pixels (closed form pi r^2 / 4); one centred on a pixel edge with
    # r = 0.5 reaches it from two pixels: half the disc each.
    cov = _disc_image_coverage(41, 41, 20.5, 20.5, 0.4)
    np.testing.assert_allclose(cov[20:22, 20:22], math.pi * 0.16 / 4, rtol=1e-12)
    cov = _disc_image_coverage(41, 41, 20.5, 20.0, 0.5)
    np.testing.assert_allclose(cov[20, 20:22], math.pi * 0.25 / 2, rtol=1e-12)


def test_tracer_darkness_centroid_is_ground_truth():
    # The darkness image's first moment is the disc centroid up to the
    # pixel-moment error sum f(1-f)/2 / area (< 3e-4 px here, measured 1e-4).
    cam = CAM.with_effects(white_contrast=0.0)
    pos = np.array([[[0.0123, -0.0311, 0.005]]])
    truth = tracer_truth_px(pos, 0, cam)[0]
    bg = next(render_frames(np.full((1, 1, 2), np.nan), None, cam)).astype(float)
    frame = next(render_frames(pos, 0, cam)).astype(float)
    d = bg - frame
    jj, ii = np.mgrid[0:256, 0:256]
    # 8-bit rounding adds up to 0.5 grey level per rim pixel: 2e-3 px bound.
    assert (d * ii).sum() / d.sum() == pytest.approx(truth[0], abs=2e-3)
    assert (d * jj).sum() / d.sum() == pytest.approx(truth[1], abs=2e-3)
    assert d.sum() == pytest.approx((200 - 30) * math.pi * cam.sphere_radius_px ** 2, rel=2e-3)


def test_mapping_convention_x_right_y_up():
    pos = np.array([[[0.02, 0.03]]])
    x, y = tracer_truth_px(pos, 0, CAM)[0]
    assert x == pytest.approx(127.5 + 20 * 2.14)
    assert y == pytest.approx(127.5 - 30 * 2.14)
    frame = render_frame(pos[0], 0, CAM)
    assert frame[int(round(y)), int(round(x))] < 60
    assert frame[int(round(127.5 + 30 * 2.14)), int(round(x))] > 150


def test_frames_stream_one_at_a_time():
    pos = np.zeros((5, 2, 3))
    pos[:, 1, 0] = 0.02
    gen = render_frames(pos, 0, CAM)
    assert isinstance(gen, types.GeneratorType)
    frames = list(gen)
    assert len(frames) == 5 and frames[0].dtype == np.uint8 and frames[0].shape == (256, 256)
    assert frames[0] is not frames[1]


def test_wall_and_floor_levels():
    frame = render_frame(np.full((1, 2), np.nan), None, CAM)
    assert frame[128, 128] == 200
    assert frame[128, 127 + 110] == 20  # inside the wall ring (R = 107 px)
    assert frame[0, 0] == 110


def test_motion_blur_keeps_centroid_and_is_free_without_motion():
    cam = CAM.with_effects(white_contrast=0.0, motion_blur=True)
    pos = np.array([[[0.01, 0.01]]])
    still = render_frame(pos[0], 0, cam, np.zeros((1, 2)))
    assert np.array_equal(still, render_frame(pos[0], 0, CAM.with_effects(white_contrast=0.0)))
    moving = render_frame(pos[0], 0, cam, np.array([[0.2, -0.1]])).astype(float)
    bg = render_frame(np.full((1, 2), np.nan), None, cam, np.zeros((1, 2))).astype(float)
    d = bg - moving
    jj, ii = np.mgrid[0:256, 0:256]
    truth = tracer_truth_px(pos, 0, cam)[0]
    # Uniform motion centred on the frame time: the smear's centroid is the
    # position at the frame time (8-bit rounding: 2e-3 px as above).
    assert (d * ii).sum() / d.sum() == pytest.approx(truth[0], abs=3e-3)
    assert (d * jj).sum() / d.sum() == pytest.approx(truth[1], abs=3e-3)


def test_effects_change_the_frame_and_are_seeded():
    pos = np.array([[[0.01, 0.0], [-0.02, 0.02]]])
    clean = render_frame(pos[0], 0, CAM)
    for kw in (dict(noise_sigma=3.0), dict(illumination=0.2), dict(highlight=0.8),
               dict(defocus_sigma_px=1.0), dict(jpeg_quality=50), dict(dust=20),
               dict(outline_depth=20.0)):
        a = render_frame(pos[0], 0, CAM.with_effects(**kw))
        assert not np.array_equal(a, clean), kw
        assert np.array_equal(a, render_frame(pos[0], 0, CAM.with_effects(**kw))), kw


@pytest.mark.parametrize("kw,match", [
    (dict(px_per_mm=-1.0), "px_per_mm"), (dict(exposure_s=0.5), "exposure_s"),
    (dict(jpeg_quality=101), "jpeg_quality"), (dict(tracer_level=300.0), "tracer_level"),
])
def test_camera_validation_names_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        Camera(**kw)


def test_render_validation():
    with pytest.raises(ValueError, match="pos_m"):
        render_frames(np.zeros((3, 2)), 0, CAM)
    with pytest.raises(ValueError, match="tracer"):
        render_frames(np.zeros((3, 2, 2)), 5, CAM)
    with pytest.raises(ValueError, match="vel_m_s"):
        render_frames(np.zeros((3, 2, 2)), 0, CAM.with_effects(motion_blur=True))


def _scene(n=40, seed=4):
    from vision import random_scenes

    return random_scenes(n, 12, seed=seed, speed_m_s=0.1)


def test_noise_statistics_match_a_numpy_gaussian():
    # The sensor noise (two precomputed normal tables, per-frame offsets) against
    # the independent reference, numpy's normal generator added to the same
    # noiseless frames and quantised the same way: same mean, same std, same
    # distribution (two-sample KS), no correlation between neighbouring pixels
    # or between frames at the same pixel.
    from scipy import stats

    pos, vel = _scene(20)
    cam = CAM.with_effects(noise_sigma=3.0, motion_blur=True)
    noisy = np.stack(list(render_frames(pos, 0, cam, vel))).astype(float)
    clean = np.stack(list(render_frames(pos, 0, cam.with_effects(noise_sigma=0.0),
                                        vel))).astype(float)
    rng = np.random.default_rng(1)
    ref = np.clip(np.floor(clean + rng.normal(0, 3.0, clean.shape) + 0.5), 0, 255)
    d_new, d_ref = (noisy - clean).ravel(), (ref - clean).ravel()
    assert abs(d_new.mean()) < 0.01 and abs(d_new.std() / d_ref.std() - 1) < 0.01
    assert stats.ks_2samp(d_new[::7], d_ref[::7]).pvalue > 1e-3
    resid = noisy - clean
    assert abs(np.corrcoef(resid[:, :, :-1].ravel(), resid[:, :, 1:].ravel())[0, 1]) < 0.01
    assert abs(np.corrcoef(resid[:-1].ravel(), resid[1:].ravel())[0, 1]) < 0.01


def test_a_frame_rendered_alone_equals_the_streamed_one():
    from vision import SyntheticVideo

    pos, vel = _scene(6)
    video = SyntheticVideo(pos, 0, CAM.with_effects(noise_sigma=2.0, motion_blur=True), vel)
    streamed = list(video)
    assert all(np.array_equal(video.get_frame(k), streamed[k]) for k in (0, 3, 5))


def test_rim_band_drawing_equals_the_full_per_pixel_sum():
    # The white spheres are drawn by integrating only each disc's rim band;
    # the reference evaluates the signed-distance coverage at every pixel of
    # the frame for every sub-position (numpy, no shortcuts).
    from vision.camera import _background, _sub_positions_px

    pos, vel = _scene(3)
    cam = CAM.with_effects(motion_blur=True, outline_depth=25.0, white_contrast=6.0)
    frames = list(render_frames(pos, None, cam, vel))
    k_mm = 1000 * cam.px_per_mm
    pos_px = cam.to_px(pos)
    vel_px = np.stack([k_mm * vel[..., 0], -k_mm * vel[..., 1]], axis=-1)
    sub = _sub_positions_px(pos_px, vel_px, cam)
    stride = -(-sub.shape[2] // 4)
    sub = sub[:, :, stride // 2::stride] if stride > 1 else sub
    albedo, _ = _background(cam)
    jj, ii = np.mgrid[0:256, 0:256]
    r, r_in = cam.sphere_radius_px, cam.sphere_radius_px - cam.outline_width_px
    for f in range(len(frames)):
        img = albedo.astype(np.float64).copy()
        for s in range(sub.shape[1]):
            acc = np.zeros((256, 256))
            for q in range(sub.shape[2]):
                d = np.hypot(ii - sub[f, s, q, 0], jj - sub[f, s, q, 1])
                a = np.clip(r + 0.5 - d, 0, 1)
                a_in = np.clip(r_in + 0.5 - d, 0, 1)
                acc += cam.white_contrast * a - cam.outline_depth * (a - a_in)
            img += acc / sub.shape[2]
        ref = np.clip(np.floor(img + 0.5), 0, 255)
        diff = np.abs(ref - frames[f])
        assert diff.max() <= 1 and (diff > 0).mean() < 1e-3  # float32 buffer vs float64
