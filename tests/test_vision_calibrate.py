"""The ring calibration (vision.calibrate) against the independent corpus's exact dish ellipse.

The corpus (vision.corpus) shares no drawing code with the calibration; its
truth is the image of the dish's rim circle under the camera's homography
(``dish_ellipse``, checked against closed forms in test_vision_corpus.py).
What is tested: the ring is found on off-centre, tilted, defocused and
low-lit dishes, and the reported 1 sigma of centre and scale covers the
error (|error| <= 2 sigma), also where the light makes the rim's error
systematic. Bounds on the error itself: measured values (in the comments)
with a margin of about 1.5-2x.
"""

import importlib
import math

import numpy as np
import pytest

import vision
from vision import corpus as C

cal_mod = importlib.import_module("vision.calibrate")


def render(name, seed=3, n=6, **changes):
    cam = C.SETUPS[name].with_(**{**C.EFFECTS["noise"], **changes})
    frames = C.render(C.make_scenes(n, cam, seed=seed), cam, seed=seed, dust_specks=30)[0]
    return cam, list(frames)


def assert_covered(cal, true, k=2.0):
    assert abs(cal.cx - true.cx) <= k * cal.sigma_cx_px
    assert abs(cal.cy - true.cy) <= k * cal.sigma_cy_px
    assert abs(cal.px_per_mm - true.px_per_mm) <= k * cal.sigma_px_per_mm


@pytest.mark.parametrize("name", ["offcentre", "large-tilted", "small"])
def test_ring_calibration_on_offcentre_and_tilted_dishes(name):
    # Measured (6 frames, seed 3): centre within 0.04 px, scale within 5e-4, the
    # tilted dish's axis ratio within 1e-3; the error within 0.2-0.5 sigma for the
    # centre and 0.4-1.1 sigma for the scale (before the light's term: centre
    # 2-3 sigma).
    cam, frames = render(name)
    true = C.true_calibration(cam)
    cal = vision.calibrate(frames)
    assert abs(cal.cx - true.cx) < 0.1 and abs(cal.cy - true.cy) < 0.1
    assert cal.px_per_mm == pytest.approx(true.px_per_mm, rel=1e-3)
    assert cal.axis_ratio == pytest.approx(true.axis_ratio, abs=3e-3)
    assert 0 < cal.sigma_cx_px < 0.2 and 0 < cal.sigma_cy_px < 0.2
    assert 0 < cal.sigma_px_per_mm / cal.px_per_mm < 3e-3
    assert cal.frame_shape == (cam.height, cam.width)
    assert_covered(cal, true)


def test_ring_calibration_of_a_defocused_dish():
    # A defocus makes the edge of the wall's shadow on the floor as steep as
    # the blurred rim: the rim must still be the descent that ends on the
    # wall's level (before that, on 8 frames: 3.8-4.3 px off with sigma
    # 0.03-0.05 px; now 0.02-0.04 px, within 0.1-0.4 sigma).
    for name in ("offcentre", "small"):
        cam, frames = render(name, **C.EFFECTS["defocus"])
        true = C.true_calibration(cam)
        cal = vision.calibrate(frames)
        assert math.hypot(cal.cx - true.cx, cal.cy - true.cy) < 0.3, name
        assert cal.px_per_mm == pytest.approx(true.px_per_mm, rel=5e-3), name
        assert_covered(cal, true)


def test_ring_calibration_under_a_low_light():
    # A light 40 degrees above the horizon casts an 18 px shadow band along the
    # wall: the light region is short by that much there, and the rim must
    # still be found beyond the band's edge (measured: 0.04 px, within 0.6
    # sigma; with profiles of +-10 % of the radius, 8.8 px off).
    cam, frames = render("offcentre", light_elevation_deg=40.0)
    true = C.true_calibration(cam)
    cal = vision.calibrate(frames)
    assert math.hypot(cal.cx - true.cx, cal.cy - true.cy) < 0.2
    assert cal.px_per_mm == pytest.approx(true.px_per_mm, rel=2e-3)
    assert_covered(cal, true)


def sigma_parts(frames):
    """(total sigma of cx, cy; the light's term alone) from the module's own steps."""
    img = np.median(np.stack(frames), axis=0).astype(np.float32)
    cal = vision.calibrate(frames)
    rim = cal_mod._rim_points(img)
    ellipse = (cal.cx, cal.cy, cal.dish_radius_px, cal.axis_ratio, cal.ellipse_angle_rad)
    light = np.sqrt(cal_mod._illumination_variance(ellipse, rim)[:2])
    return cal, np.array([cal.sigma_cx_px, cal.sigma_cy_px]), light


def test_the_wall_shadow_is_what_the_centre_sigma_covers():
    # An oblique light: the wall's shadow band and its penumbra lie on one side of
    # the rim, unresolved by the blur, and move the lit side's rim inwards (by
    # 0.05-0.15 px; the shadowed side's ~0): a centre shift towards the light that
    # no internal spread sees. Measured: error (-0.023, -0.029) px; sigma without
    # the light's term 0.010 px (2.3-2.9 sigma), with it 0.050 / 0.059 px.
    cam, frames = render("offcentre")
    true = C.true_calibration(cam)
    cal, total, light = sigma_parts(frames)
    err = np.abs([cal.cx - true.cx, cal.cy - true.cy])
    without = np.sqrt(total ** 2 - light ** 2)
    assert (err > 2 * without).any()  # the systematic is real ...
    assert (err <= 2 * total).all()  # ... and covered
    # Without the shadow band (same dish, light and vignetting) the rim's error
    # is small and so is the term (measured: error <= 0.008 px, term 0.005-0.007
    # px); a strong vignetting (a smooth gain) does not raise it (0.006 px).
    for changes in (dict(wall_shadow_depth=0.0), dict(wall_shadow_depth=0.0, vignetting=0.5)):
        cam0, frames0 = render("offcentre", **changes)
        true0 = C.true_calibration(cam0)
        cal0, total0, light0 = sigma_parts(frames0)
        assert (light0 < 0.25 * light).all(), changes
        assert abs(cal0.cx - true0.cx) <= 2 * total0[0] and abs(cal0.cy - true0.cy) <= 2 * total0[1]


def test_illumination_variance_of_a_first_harmonic_light():
    # Closed form: rim points on a circle, the floor beside the rim brighter by
    # a factor 1 + e cos(phi) than the floor further in, a wall of constant
    # level, blur sigma s. To first order in e, S_F = (D / C) e cos(phi) with
    # C = 0.9 D (median contrast) and the ellipse's centre moves by G = e / 0.9
    # along x per unit beta: variance s^2 / 3 (e / 0.9)^2 in x, 0 in y.
    n, r, e, s = 720, 100.0, 1e-3, 0.8
    phi = np.arange(n) * 2 * np.pi / n
    deep = np.full(n, 200.0)
    rim = cal_mod._Rim(ex=50 + r * np.cos(phi), ey=60 + r * np.sin(phi),
                       hx=np.zeros((n, 1)), hy=np.zeros((n, 1)),
                       floor=deep * (1 + e * np.cos(phi)), wall=np.full(n, 20.0), deep=deep,
                       blur=np.full(n, s), ux=np.cos(phi), uy=np.sin(phi))
    var = cal_mod._illumination_variance((50.0, 60.0, r, 1.0, 0.0), rim)
    assert math.sqrt(var[0]) == pytest.approx(s / math.sqrt(3) * e / 0.9, rel=5e-3)
    assert math.sqrt(var[1]) < 1e-3 * math.sqrt(var[0])
    assert math.sqrt(var[2]) < 1e-2 * math.sqrt(var[0])  # a cos pattern leaves the size


def test_saved_calibration_keeps_its_sigma(tmp_path):
    cam, frames = render("large-tilted", n=3)
    cal = vision.calibrate(frames)
    path = tmp_path / "cal.json"
    cal.save(path)
    back = vision.Calibration.load(path)
    assert back.source == "file"
    for f in ("cx", "cy", "px_per_mm", "axis_ratio", "ellipse_angle_rad", "sigma_cx_px",
              "sigma_cy_px", "sigma_px_per_mm"):
        assert getattr(back, f) == getattr(cal, f), f
    assert back.frame_shape == cal.frame_shape
    x, y = cal.to_px(np.array([30.0, -12.0]), np.array([5.0, 41.0]))
    np.testing.assert_allclose(back.to_mm(x, y), ([30.0, -12.0], [5.0, 41.0]), atol=1e-12)


def test_vanishing_line_survives_save_and_load_and_a_bad_one_is_refused(tmp_path):
    from vision.calibrate import Calibration

    cal = Calibration(120.0, 110.0, 2.1, 105.0, axis_ratio=0.97, ellipse_angle_rad=0.3,
                      vanishing_line=np.array([1e-4, -2e-4, 1.0]))
    assert cal.vanishing_line == (1e-4, -2e-4, 1.0)
    path = tmp_path / "cal.json"
    cal.save(path)
    back = Calibration.load(path)
    assert back.vanishing_line == cal.vanishing_line
    hash(back)   # still usable as a cache key
    with pytest.raises(ValueError, match="vanishing_line"):
        Calibration(120.0, 110.0, 2.1, 105.0, vanishing_line=(1.0, float("nan"), 1.0))
