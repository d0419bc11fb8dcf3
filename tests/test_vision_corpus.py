"""The independent corpus (vision.corpus) against closed forms, and the tracker on it.

The corpus shares no drawing code with vision.camera: its truth is checked
here against closed forms (the centre of an imaged circle, the dish's
ellipse) and brute-force sampling, then the detectors and the ring
calibration are measured on it. Bounds: measured values (in the comments)
with a margin of about 1.5-2x.
"""

import math

import numpy as np
import pytest

import vision
from vision import corpus as C
from vision.detectors import AMBIGUOUS, DETECTOR_STATUS

TILTED = C.SETUPS["large-tilted"]


def test_imaged_circle_centre_is_the_sampled_centroid():
    # Sample the circle's interior on a fine polar grid, map every sample
    # through the homography and weight it by the image-area Jacobian: the
    # centroid of the image region is the conic's centre to < 1e-4 px.
    h = C.homography(TILTED, 5.0)
    x0, y0, r = 31.0, -22.0, 5.0
    rho, phi = np.meshgrid((np.arange(400) + 0.5) / 400 * r, np.arange(800) / 800 * 2 * np.pi)
    x, y = x0 + rho * np.cos(phi), y0 + rho * np.sin(phi)
    w = h[2, 0] * x + h[2, 1] * y + h[2, 2]
    u = (h[0, 0] * x + h[0, 1] * y + h[0, 2]) / w
    v = (h[1, 0] * x + h[1, 1] * y + h[1, 2]) / w
    jac = rho * abs(np.linalg.det(h)) / np.abs(w) ** 3  # image area per (rho, phi) cell
    c = C.imaged_circle_centre(h, x0, y0, r)[0]
    assert (jac * u).sum() / jac.sum() == pytest.approx(c[0], abs=1e-4)
    assert (jac * v).sum() / jac.sum() == pytest.approx(c[1], abs=1e-4)


def test_dish_ellipse_passes_through_the_imaged_rim():
    cx, cy, a, b, ang = C.dish_ellipse(TILTED)
    h = C.homography(TILTED, 0.0)
    t = np.linspace(0, 2 * np.pi, 50)
    p = h @ np.vstack([50 * np.cos(t), 50 * np.sin(t), np.ones_like(t)])
    u, v = p[0] / p[2] - cx, p[1] / p[2] - cy
    cs, sn = math.cos(ang), math.sin(ang)
    q = ((u * cs + v * sn) / a) ** 2 + ((-u * sn + v * cs) / b) ** 2
    np.testing.assert_allclose(q, 1.0, atol=1e-9)
    assert b / a < 0.995  # the tilt makes an ellipse, not a circle


def test_rendered_tracer_centroid_is_the_truth():
    # A uniformly dark tracer (no shading, highlight, shadow, vignetting):
    # (floor - frame) / (floor - tracer level) is its coverage, whose centroid
    # is the truth; 12 x 12 samples a px leave < 3e-3 px of coverage error.
    cam = TILTED.with_(ambient=1.0, tracer_specular=0.0, shadow_depth=0.0,
                       wall_shadow_depth=0.0, vignetting=0.0)
    scenes = C.make_scenes(2, cam, cases=("free",), n_white=0, seed=2)
    frames, truth, n_black = C.render(scenes, cam.with_(bit_depth=16))
    empty = C.Scenes(np.full((1, 1, 2), np.nan), np.zeros((1, 1), bool), np.zeros((1, 1, 2)),
                     np.array(["missing"]), [np.zeros((0, 4))])
    bg = C.render(empty, cam.with_(bit_depth=16))[0][0].astype(float)
    jj, ii = np.mgrid[0:cam.height, 0:cam.width]
    for k in range(len(frames)):
        dark = cam.tracer_albedo * cam.exposure_grey * 65535 / 255
        cov = (bg - frames[k]) / (bg - dark)
        d = cov * (np.hypot(ii - truth[k, 0], jj - truth[k, 1]) < 22)
        assert (d * ii).sum() / d.sum() == pytest.approx(truth[k, 0], abs=3e-3)
        assert (d * jj).sum() / d.sum() == pytest.approx(truth[k, 1], abs=3e-3)
    assert (n_black == 1).all()


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    folder = tmp_path_factory.mktemp("corpus")
    return (list(C.corpus(14, setups=("offcentre", "large-tilted"), effects=("noise",)))
            + list(C.corpus(14, setups=("small",), effects=("mjpeg",), folder=folder)))


def errors(clip, detector):
    cal = C.true_calibration(clip.camera)
    res = [DETECTOR_STATUS[detector](f, cal) for f in clip.frames]
    est = np.array([r[:2] for r in res], float)
    return est, np.array([r[2] for r in res]), est - clip.truth_px


@pytest.mark.parametrize("detector,rms_max,max_max", [
    # measured on these clips (rms, max px; noise and MJPEG, 3 setups):
    # improved 0.03-0.04 / 0.10 (before the outline fit: 0.07 / 0.23)
    ("improved", 0.08, 0.2),
    ("paper", 1.2, 3.0),
    ("opencv", 0.45, 1.0),
])
def test_detectors_on_the_independent_corpus(clips, detector, rms_max, max_max):
    for clip in clips:
        est, status, e = errors(clip, detector)
        one = clip.n_black == 1
        assert np.isfinite(e[one]).all(), f"{clip.setup}/{clip.effect}: a tracer in view is lost"
        d = np.hypot(e[one, 0], e[one, 1])
        assert np.sqrt(np.mean(d ** 2)) < rms_max and d.max() < max_max, (clip.setup, clip.effect)
        # never a tracer in a frame without one; two black spheres are flagged
        assert np.isnan(est[clip.n_black == 0]).all()
        assert (status[clip.n_black == 2] == AMBIGUOUS).all()


def test_ring_calibration_on_offcentre_and_tilted_dishes(clips):
    # Measured: centre within 0.1 px, scale within 0.2 %, the tilted dish's
    # axis ratio within 1e-3.
    for clip in clips:
        if clip.effect != "noise":
            continue
        true = C.true_calibration(clip.camera)
        cal = vision.calibrate(list(clip.frames[:6]))
        assert abs(cal.cx - true.cx) < 0.3 and abs(cal.cy - true.cy) < 0.3, clip.setup
        assert cal.px_per_mm == pytest.approx(true.px_per_mm, rel=5e-3), clip.setup
        assert cal.axis_ratio == pytest.approx(true.axis_ratio, abs=3e-3), clip.setup
        assert 0 < cal.sigma_cx_px < 0.3 and 0 < cal.sigma_px_per_mm < 0.01
        assert cal.frame_shape == clip.frames.shape[1:]
        # the reported 1 sigma is of the size of the error (measured, 4 effects x 3
        # setups: centre within 0.1-3.1 sigma, scale within 0.3-1.1 sigma; the
        # bootstrap sigma of before: centre 0.8-6.8 sigma, scale 1.9-7.2 sigma)
        assert abs(cal.cx - true.cx) < 4 * cal.sigma_cx_px + 0.01, clip.setup
        assert abs(cal.cy - true.cy) < 4 * cal.sigma_cy_px + 0.01, clip.setup
        assert abs(cal.px_per_mm - true.px_per_mm) < 2.5 * cal.sigma_px_per_mm, clip.setup


def test_ring_calibration_of_a_defocused_dish():
    # A defocus makes the edge of the wall's shadow on the floor as steep as
    # the blurred rim: the rim must still be the descent that ends on the
    # wall's level (before, on 8 frames: 3.8-4.3 px off with sigma 0.03-0.05 px; now
    # 0.03 px, within 0.4 sigma).
    for name in ("offcentre", "small"):
        cam = C.SETUPS[name].with_(**C.EFFECTS["defocus"])
        scenes = C.make_scenes(6, cam, seed=3)
        frames = C.render(scenes, cam, seed=3, dust_specks=30)[0]
        true = C.true_calibration(cam)
        cal = vision.calibrate(list(frames))
        err = math.hypot(cal.cx - true.cx, cal.cy - true.cy)
        assert err < 0.3, name
        assert err < 3 * math.hypot(cal.sigma_cx_px, cal.sigma_cy_px), name
        assert cal.px_per_mm == pytest.approx(true.px_per_mm, rel=5e-3), name


def test_ring_calibration_under_a_low_light():
    # A light 40 degrees above the horizon casts an 18 px shadow band along the
    # wall: the light region is short by that much there, and the rim must
    # still be found beyond the band's edge (measured: 0.04 px; with profiles
    # of +-10 % of the radius, 8.8 px off).
    cam = C.SETUPS["offcentre"].with_(light_elevation_deg=40.0, **C.EFFECTS["noise"])
    frames = C.render(C.make_scenes(6, cam, seed=3), cam, seed=3)[0]
    true = C.true_calibration(cam)
    cal = vision.calibrate(list(frames))
    assert math.hypot(cal.cx - true.cx, cal.cy - true.cy) < 0.2
    assert cal.px_per_mm == pytest.approx(true.px_per_mm, rel=2e-3)


def test_held_out_setups_are_dishes_in_view():
    # The held-out setups (reported apart) keep their dish's wall inside the
    # frame, with another sphere size in px than the default setups'.
    sizes = [C.SETUPS[s].sphere_radius_mm * C.SETUPS[s].px_per_mm for s in C.DEFAULT_SETUPS]
    for name in C.HELDOUT_SETUPS:
        cam = C.SETUPS[name]
        cx, cy, a, b, ang = C.dish_ellipse(cam)
        outer = a * (cam.dish_radius_mm + cam.wall_thickness_mm) / cam.dish_radius_mm
        assert outer < cx < cam.width - 1 - outer and outer < cy < cam.height - 1 - outer
        assert name not in C.DEFAULT_SETUPS
        assert all(abs(cam.sphere_radius_mm * cam.px_per_mm - r) > 0.5 for r in sizes)


def test_improved_finds_spheres_smaller_than_the_lattice_spacing():
    # 3 mm spheres at 1.6 px/mm (9.6 px across) fit between the paper's lines
    # (15 px apart at this scale): the covering lattice is finer than a sphere
    # and reaches the wall, so every tracer is found (measured: 0 of 14 missed,
    # worst 0.12 px; before: 3 missed, worst 0.31 px).
    cam = C.SETUPS["small"].with_(sphere_radius_mm=3.0, **C.EFFECTS["noise"])
    scenes = C.make_scenes(14, cam, cases=("free", "wall"), seed=5)
    frames, truth, _ = C.render(scenes, cam, seed=5)
    cal = C.true_calibration(cam)
    est = np.array([vision.detect_improved(f, cal) for f in frames])
    d = np.hypot(*(est - truth).T)
    assert np.isfinite(d).all() and d.max() < 0.3


def test_improved_under_deep_shadows():
    # The "harsh" setup (low light: deep sphere and wall shadows, dark sphere
    # rims) is a stress case the default corpus does not hold. Measured on
    # these 14 frames: 0.070 px RMS, worst 0.19 px (main's detector: 0.13 /
    # 0.23).
    cam = C.SETUPS["harsh"]
    scenes = C.make_scenes(14, cam, cases=("free", "wall", "touching", "edge"), seed=11)
    frames, truth, _ = C.render(scenes, cam, seed=11)
    cal = C.true_calibration(cam)
    d = np.hypot(*(np.array([vision.detect_improved(f, cal) for f in frames]) - truth).T)
    assert np.sqrt(np.mean(d ** 2)) < 0.1 and d.max() < 0.35
