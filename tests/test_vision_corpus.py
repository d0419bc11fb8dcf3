"""The independent corpus (vision.corpus) against closed forms, and the tracker on it.

The corpus shares no drawing code with vision.camera: its truth is checked
here against closed forms (the centre of an imaged circle, the dish's
ellipse) and brute-force sampling, then the detectors are measured on it (the ring
calibration: test_vision_calibrate.py). Bounds: measured values (in the comments)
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
