"""The tracer's attached shadow: the light's direction measured from a clip.

A distant light at elevation el casts the sphere's shadow on the floor: the
sphere's projection along the light, an ellipse of semi-axes r / sin(el)
(along the light's horizontal direction) by r (across it), centred r cot(el)
from the point where the sphere touches the floor, away from the light. Under
the sphere's outline the shadow is hidden; beyond it a crescent shows, and
where the shadow's edge runs a few px outside the outline it lies inside the
edge's blur: the floor's level at the rim is then not in the image and the
outline's edge points move (towards the shadow: the centre's bias of the
high-light corpus setup, 0.03-0.07 px). With the shadow's geometry and its
penumbra known, the floor's level at every pixel near the outline is
predicted, and the edge is located in the frame with the shadow divided out.

The shadow as seen (``shadow_factor``): S(p) = 1 - depth Phi(s(p) / width),
s = (1 - d) r the distance inside the ellipse's edge (d = 1 on it), Phi the
normal distribution (a penumbra blurred by the optics); the ellipse drawn in
floor px (the calibration's affine map undone), its contact point the
outline's centre moved towards the nadir (taken at the dish's centre) by the
parallax kappa = r / (camera's height). Six numbers, common to every frame
of a clip (one light, one camera), and three for the wall's band
(``ShadowModel``). They are measured (``estimate_shadow``) from the tracer's
own shadow in the frames where it lies free on the floor: each frame divided
by the clip's median frame (the empty floor: the tracer moves, the wall's
shadow, vignetting and dust do not) leaves the shadow's factor, fitted with
the tracer's blurred edge. The wall's shadow on the floor (a band inside the
rim on the light's side, as wide as the wall's height times cot(elevation)
where the light faces the wall square) is fitted, with the light's azimuth
just found, to the median frame near the rim (``_fit_band``) and divided out
the same way: where the tracer lies against the wall its edges cross the
band's edge.

Public API
----------
ShadowModel                        the nine numbers (a tuple: calibrations hash)
estimate_shadow(frames, calibration) -> ShadowModel or None
shadow_params(calibration, model) -> (21,) array the detector's kernel reads
shadow_factor(x, y, tx, ty, params) -> S at image point (x, y) (numba)
with_shadow(calibration, frames) -> the calibration with the model attached
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .common import FOUND, inside_interior, interior, tracer_form
from .flatfield import flattened

__all__ = ["ShadowModel", "estimate_shadow", "shadow_params", "shadow_factor",
           "with_shadow"]


class ShadowModel(NamedTuple):
    """The tracer's attached shadow in one clip.

    azimuth_rad : direction from the tracer away from the light, in floor px
        (the image's x axis, towards +y down, after the calibration's
        ellipse is made a circle)
    elevation_rad : the light's elevation above the floor
    depth : the shadow's fractional darkening of the floor (0 .. 1)
    width_px : the penumbra's width as seen (the sigma of its normal profile,
        the optics' blur included), px
    parallax : the contact point's shift towards the nadir per px of distance
        from it (r / the camera's height)
    rms : the fit's residual rms (fraction of the floor's level)
    band_px, band_depth, band_width_px : the wall's shadow on the floor: a band
        inside the rim on the light's side, band_px cos(angle from the light)
        wide (the wall's height times cot(elevation), floor px), its
        darkening and its penumbra's sigma (0, 0, 1: none found)
    """

    azimuth_rad: float
    elevation_rad: float
    depth: float
    width_px: float
    parallax: float
    rms: float
    band_px: float = 0.0
    band_depth: float = 0.0
    band_width_px: float = 1.0


def _floor_metric(cal):
    """2 x 2 M: floor px displacement = M (image displacement) (the rim made a circle)."""
    c, s = math.cos(cal.ellipse_angle_rad), math.sin(cal.ellipse_angle_rad)
    rot = np.array([[c, -s], [s, c]])
    return rot @ np.diag([1.0, 1.0 / cal.axis_ratio]) @ rot.T


def shadow_params(cal, model: ShadowModel) -> np.ndarray:
    """(21,) array for ``shadow_factor``:
    [1, nadir x, y, M11, M12, M22, u x, y, r px, cot(el), sin(el), depth, width px, parallax,
    dish radius px, band px, band depth, band width px, three squared limits beyond
    which the profiles are flat] (the nadir taken at the dish's centre).
    """
    m = _floor_metric(cal)
    el = model.elevation_rad
    r = cal.sphere_radius_px
    # where the normal profiles are within erfc(4 / sqrt 2) / 2 = 3e-5 of their ends (a
    # 0.3 deep shadow: 2e-3 grey on a floor of 200): the squared ellipse norm and squared
    # floor radius beyond which no erfc is needed
    lo = max(1.0 - 4.0 * model.width_px / r, 0.0)
    hi = 1.0 + 4.0 * model.width_px / r
    band_in = max(cal.dish_radius_px - model.band_px - 4.0 * model.band_width_px, 0.0)
    return np.array([1.0, cal.cx, cal.cy, m[0, 0], m[0, 1], m[1, 1],
                     math.cos(model.azimuth_rad), math.sin(model.azimuth_rad),
                     r, math.cos(el) / math.sin(el), math.sin(el),
                     model.depth, model.width_px, model.parallax,
                     cal.dish_radius_px, model.band_px, model.band_depth,
                     model.band_width_px, lo * lo, hi * hi, band_in * band_in])


NO_SHADOW = np.zeros(21)


@njit(cache=True)
def shadow_factor(x, y, tx, ty, sp):
    """S at image point (x, y) for the tracer's outline centred at (tx, ty)
    (``shadow_params`` sp; 1 where sp[0] == 0)."""
    if sp[0] == 0.0:
        return 1.0
    k = sp[13]
    # the contact point: the outline's centre moved towards the nadir by the parallax
    cx0 = tx - k * (tx - sp[1])
    cy0 = ty - k * (ty - sp[2])
    dx = x - cx0
    dy = y - cy0
    fx = sp[3] * dx + sp[4] * dy
    fy = sp[4] * dx + sp[5] * dy
    r = sp[8]
    along = fx * sp[6] + fy * sp[7] - r * sp[9]
    across = -fx * sp[7] + fy * sp[6]
    a = along * sp[10] / r
    b = across / r
    d2 = a * a + b * b
    if d2 >= sp[19]:
        out = 1.0
    elif d2 <= sp[18]:
        out = 1.0 - sp[11]
    else:
        t = (1.0 - math.sqrt(d2)) * r / sp[12]
        out = 1.0 - sp[11] * 0.5 * math.erfc(-t / math.sqrt(2.0))
    if sp[16] > 0.0:
        out *= _band(x, y, sp)
    return out


@njit(cache=True, inline="always")
def _band(x, y, sp):
    """The wall's shadow band's factor at image point (x, y)."""
    dx = x - sp[1]
    dy = y - sp[2]
    fx = sp[3] * dx + sp[4] * dy
    fy = sp[4] * dx + sp[5] * dy
    rho2 = fx * fx + fy * fy
    if rho2 <= sp[20] or rho2 <= 0.0:
        return 1.0
    rho = math.sqrt(rho2)
    depth_in = sp[14] - rho
    # towards the light: minus the shadow's direction
    c = -(fx * sp[6] + fy * sp[7]) / rho
    t = (sp[15] * max(c, 0.0) - depth_in) / sp[17]
    return 1.0 - sp[16] * 0.5 * math.erfc(-t / math.sqrt(2.0))


#: the parallax r / D's prior (mean, sigma): a camera D = 0.4 .. 2 m above 4-6 mm spheres
#: (it trades with the azimuth where few frames are far apart; bound 0 .. 0.03)
_PARALLAX = (0.006, 0.004)
#: the ratio's noise per pixel the prior is weighed against (the fits' residual rms, 0.05)
_NOISE = 0.05
#: the fit's pixels start this far outside the outline (px): the blurred edge's tail in
#: the fit fixes the edge's model (starting 1 or 2 px out refused good fits on seeds 0-1)
_RHO_MIN = -1.0


def _model_ratio(par, pts, nadir, mmat, r_s):
    """The predicted frame / floor ratio at the points (see ``estimate_shadow``), before
    each frame's gain."""
    from scipy.special import ndtr

    az, el, depth, width, kappa, e0, sig_e, t = par
    x, y, tx, ty, rho = pts.T
    cx0 = tx - kappa * (tx - nadir[0])
    cy0 = ty - kappa * (ty - nadir[1])
    dx, dy = x - cx0, y - cy0
    fx = mmat[0, 0] * dx + mmat[0, 1] * dy
    fy = mmat[0, 1] * dx + mmat[1, 1] * dy
    u = (math.cos(az), math.sin(az))
    along = fx * u[0] + fy * u[1] - r_s * math.cos(el) / math.sin(el)
    across = -fx * u[1] + fy * u[0]
    d = np.hypot(along * math.sin(el) / r_s, across / r_s)
    s = 1.0 - depth * ndtr((1.0 - d) * r_s / width)
    b = ndtr(-(rho - e0) / sig_e)
    return b * t + (1.0 - b) * s


def estimate_shadow(frames, calibration, max_frames: int = 40) -> ShadowModel | None:
    """The tracer's attached shadow measured from a clip (see the module docstring).

    Parameters
    ----------
    frames : sequence of (H, W) uint8
        Frames of one camera and light, the tracer in many places (at least
        8 frames; the median frame must be the empty floor, so the tracer
        must move).
    calibration : Calibration

    Returns
    -------
    ShadowModel, or None where no shadow is found (fewer than 3 frames with
    the tracer free on the floor, the fit fails, or the shadow is not
    significant: depth below 3 times its own error or below 0.02).
    """
    from scipy.optimize import least_squares

    from .improved import improved_status

    frames = [np.asarray(f) for f in frames]
    if len(frames) < 8:
        return None
    # the clip's flat field, where the calibration carries one, is divided out of what the
    # fits read, as the detector divides it out of what it reads (the wall's band is then in
    # the field, and the band's fit finds none)
    stack = np.stack([flattened(f, calibration) for f in frames]).astype(np.float32)
    floor = np.median(stack, axis=0)
    cx, cy, m11, m12, m22 = interior(calibration, 2.0)
    n11, n12, n22 = tracer_form(calibration)
    r_t = calibration.sphere_radius_px * math.sqrt(calibration.axis_ratio)
    r_s = calibration.sphere_radius_px
    reach = 3.6 * r_s
    h, w = floor.shape
    pts, vals, idx = [], [], []
    nf = 0
    step = max(1, len(frames) // max_frames)
    for k in range(0, len(frames), step):
        x, y, status = improved_status(frames[k], calibration)
        if status != FOUND:
            continue
        dx0, dy0 = x - cx, y - cy
        q0 = m11 * dx0 * dx0 + 2 * m12 * dx0 * dy0 + m22 * dy0 * dy0
        # the tracer clear of the wall (its patch's pixels beyond the rim are left out:
        # requiring the whole patch inside the dish left 3-5 frames of 28 on the corpus'
        # small setup, whose fits leaned on the parallax's bound)
        if math.sqrt(q0) * (calibration.dish_radius_px - 2.0) + r_s + 3.0 > (
                calibration.dish_radius_px - 2.0):
            continue
        i0, i1 = int(max(x - reach, 0)), int(min(x + reach, w - 1))
        j0, j1 = int(max(y - reach, 0)), int(min(y + reach, h - 1))
        vv, uu = np.mgrid[j0:j1 + 1, i0:i1 + 1].astype(float)
        ddx, ddy = uu - x, vv - y
        qq = n11 * ddx * ddx + 2 * n12 * ddx * ddy + n22 * ddy * ddy
        rho = (np.sqrt(qq) - 1.0) * r_t
        ok = (rho >= _RHO_MIN) & (np.hypot(ddx, ddy) <= reach)
        fl = floor[j0:j1 + 1, i0:i1 + 1]
        # the floor only (the wall's band, static, is in the median frame too: divided out)
        ok &= (fl > 20.0) & inside_interior(uu, vv, cx, cy, m11, m12, m22)
        ratio = np.asarray(stack[k, j0:j1 + 1, i0:i1 + 1], float) / np.maximum(fl, 1.0)
        pts.append(np.column_stack([uu[ok], vv[ok], np.full(ok.sum(), x), np.full(ok.sum(), y),
                                    rho[ok]]))
        vals.append(ratio[ok])
        idx.append(np.full(ok.sum(), nf))
        nf += 1
    if nf < 3:
        return None
    pts = np.vstack(pts)
    vals = np.concatenate(vals)
    idx = np.concatenate(idx)
    nadir = (calibration.cx, calibration.cy)
    mmat = _floor_metric(calibration)
    # the darkest direction of the near annulus: where the shadow points
    far = (pts[:, 4] > 1.5) & (pts[:, 4] < 0.8 * r_s)
    ang = np.arctan2(pts[far, 1] - pts[far, 3], pts[far, 0] - pts[far, 2])
    dark = np.clip(1.0 - vals[far], 0, None)
    fv = mmat @ np.array([np.sum(dark * np.cos(ang)), np.sum(dark * np.sin(ang))])
    az0 = math.atan2(fv[1], fv[0])

    counts = np.bincount(idx, minlength=nf).astype(float)

    def resid(par):
        # each frame's gain (its floor's level against the median's) in closed form
        m = _model_ratio(par, pts, nadir, mmat, r_s)
        gain = np.bincount(idx, m * vals, nf) / np.maximum(np.bincount(idx, m * m, nf), 1e-12)
        # the parallax trades with the azimuth (both move the shadow sideways): a prior,
        # a camera 0.5 .. 2 m above 5 mm spheres, in units of the pixels' noise
        prior = _NOISE * (par[4] - _PARALLAX[0]) / _PARALLAX[1]
        return np.append(gain[idx] * m - vals, prior)

    lo = [-np.inf, math.radians(10), 0.0, 0.2, 0.0, -3.0, 0.3, 0.0]
    hi = [np.inf, math.radians(89), 0.9, 4.0 * r_s, 0.03, 3.0, 4.0, 1.0]
    # the elevation's start from a coarse scan (the cost has local minima in it)
    scan = []
    for el0 in range(15, 90, 5):
        x0 = [az0, math.radians(el0), 0.15, 1.0, _PARALLAX[0], 0.0, 1.0, 0.2]
        e = resid(np.array(x0))
        scan.append((float(np.sum(np.sqrt(1 + (e / 0.03) ** 2) - 1)), x0))
    x0 = min(scan, key=lambda c: c[0])[1]
    fit = least_squares(resid, x0, bounds=(lo, hi), loss="soft_l1", f_scale=0.03,
                        x_scale="jac")
    del counts
    res = fit.fun
    rms = float(np.sqrt(np.mean(np.minimum(res * res, (5 * 0.03) ** 2))))
    # the depth's error from the fit's Jacobian (robust residual scale)
    try:
        jac = fit.jac
        s2 = float(np.median(res * res)) / 0.455
        cov = s2 * np.linalg.inv(jac.T @ jac)
        sig_depth = math.sqrt(max(cov[2, 2], 0.0))
    except np.linalg.LinAlgError:
        return None
    az, el, depth, width, kappa = fit.x[:5]
    if not (depth > max(3.0 * sig_depth, 0.02)):
        return None
    on_bound = [kappa >= 0.999 * hi[4], el >= 0.999 * hi[1], el <= 1.001 * lo[1],
                width <= 1.001 * lo[3], width >= 0.999 * hi[3], depth >= 0.999 * hi[2]]
    if any(on_bound):
        # a fit that leans on its bound is not this model's (a shadow narrower than the
        # blur hugging the outline: a blurred edge that is not a normal one, as on our own
        # renderer's motion blur; a shadow moved in a way a distant light and a camera
        # above the dish cannot move it): no model
        return None
    az = float(math.remainder(az, 2 * math.pi))
    band = _fit_band(floor, calibration, az)
    return ShadowModel(az, float(el), float(depth), float(width), float(kappa), rms, *band)


def _fit_band(floor, cal, az):
    """(band_px, band_depth, band_width_px) of the wall's shadow on the floor, from the
    clip's median frame; (0, 0, 1) where none is significant.

    Near the rim, at depth t inside it and at angle psi (floor px), the median frame
    is fitted with

        P(x, y) (1 - o exp(-t / lam)) (1 - depth Phi((band cos+(psi - psi_light) - t) / width))

    P a quadratic in the image (vignetting), the middle factor the wall's shading of
    the floor next to it (ambient occlusion; symmetric about the dish), the last the
    band whose orientation is the light's (``estimate_shadow``'s azimuth).
    """
    from scipy.optimize import least_squares
    from scipy.special import ndtr

    mmat = _floor_metric(cal)
    R = cal.dish_radius_px
    h, w = floor.shape
    v, u = np.mgrid[0:h, 0:w].astype(float)
    dx, dy = u - cal.cx, v - cal.cy
    fx = mmat[0, 0] * dx + mmat[0, 1] * dy
    fy = mmat[0, 1] * dx + mmat[1, 1] * dy
    rho = np.hypot(fx, fy)
    t = R - rho
    sel = (t >= 2.5) & (t <= 0.35 * R) & (floor > 20.0)
    sel[::2, :] = False  # every other row: enough pixels
    if sel.sum() < 200:
        return 0.0, 0.0, 1.0
    t = t[sel]
    cosl = -(fx[sel] * math.cos(az) + fy[sel] * math.sin(az)) / rho[sel]
    val = floor[sel].astype(float)
    xs, ys = (u[sel] - cal.cx) / R, (v[sel] - cal.cy) / R
    basis = np.column_stack([np.ones_like(xs), xs, ys, xs * xs, xs * ys, ys * ys])

    def shape(par):
        o, lam, band, depth, width = par
        return (1.0 - o * np.exp(-t / lam)) * (
            1.0 - depth * ndtr((band * np.clip(cosl, 0.0, None) - t) / width))

    def resid(par):
        g = shape(par)
        a = basis * g[:, None]
        coef = np.linalg.lstsq(a, val, rcond=None)[0]
        return (a @ coef - val) / np.median(val)

    lo = [0.0, 0.5, 0.0, 0.0, 0.2]
    hi = [0.5, 0.2 * R, 0.3 * R, 0.9, 10.0]
    scan = []
    for b0 in np.linspace(0.02, 0.28, 14) * R:
        x0 = [0.1, 5.0, b0, 0.2, 1.0]
        e = resid(np.array(x0))
        scan.append((float(e @ e), x0))
    x0 = min(scan, key=lambda c: c[0])[1]
    fit = least_squares(resid, x0, bounds=(lo, hi), x_scale="jac")
    o, lam, band, depth, width = fit.x
    try:
        jac = fit.jac
        s2 = float(fit.fun @ fit.fun) / max(len(fit.fun) - 11, 1)
        sig_depth = math.sqrt(max((s2 * np.linalg.inv(jac.T @ jac))[3, 3], 0.0))
    except np.linalg.LinAlgError:
        return 0.0, 0.0, 1.0
    on_bound = [band >= 0.999 * hi[2], band <= 1e-3, depth >= 0.999 * hi[3],
                width <= 1.001 * lo[4], width >= 0.999 * hi[4]]
    if not (depth > max(3.0 * sig_depth, 0.02)) or any(on_bound):
        return 0.0, 0.0, 1.0
    return float(band), float(depth), float(width)


def with_shadow(calibration, frames):
    """The calibration with the tracer's attached shadow (``estimate_shadow``)
    attached, or as it is where none is found or it already carries one."""
    import dataclasses

    if getattr(calibration, "shadow", None) is not None:
        return calibration
    model = estimate_shadow(frames, calibration)
    if model is None:
        return calibration
    return dataclasses.replace(calibration, shadow=tuple(float(v) for v in model))
