"""The improved detector: the paper's lattice, then a fit of the tracer's outline.

Few pixels read (the paper's lattice, about 4,000 px, then up to 2 x 29
short lines through the tracer, about 1,000 px), all of them used:

1. The lattice (the paper's, but finer than 0.95 sphere diameters and
   over the whole dish: ``covering_lattice``) gives the floor level (median
   of its pixels), the threshold T = floor / 2 (unless given), and the dark
   runs; bright gaps up to 0.4
   diameters are bridged (a specular highlight splits a chord in two), runs
   shorter than 0.2 diameters are dust. A horizontal and a vertical run that
   cross within a radius make a candidate.
2. Each candidate is refined: rows and columns within 0.75 r of it give
   sub-pixel edge points (``_chord``, ``_edge``): the window about each end
   is as wide as its measured blur (``_blur_window``); a sharp end is located from the
   tracer's area in the window, a blurred one at the half-level between the
   tracer's and the floor's levels measured just inside and just outside
   (unbiased for a symmetric blur; local levels follow the sphere's shading
   and a shadow's plateau). Ends whose window or floor pixels reach the
   dish wall or the image edge give no point. The outline (a circle, or the
   calibration's ellipse; its size free, so a uniform radial bias of the
   edges does not move it) is fitted to the points with rejection of
   outliers (a touching sphere, dust): ``_fit_outline``, then weighted by
   each point's error variance, s0 + noise^2 var / contrast^2, both terms
   from the residuals (``_variance_weights``: a blurred or low-contrast edge
   counts less where noise dominates). Twice, about the new centre. Against
   the wall the arc that is left fixes the centre. A tilted camera images
   the tracer's equator with a shape that changes across the image (not the
   rim's): given the floor's vanishing line (``estimate_vanishing_line``, from
   how the outline's shape changes over frames; or the calibration's) the
   outline is fitted with its local shape (``common.local_form``). A light
   that casts the tracer's shadow a few px beyond its outline puts the
   shadow's edge inside the edge windows (the floor's level at the rim is
   not in the image): given the shadow's model (``shadow.estimate_shadow``:
   the light's direction, the penumbra, the wall's shadow band; or the
   calibration's ``shadow``) every pixel an edge's levels and crossing are
   read from is divided by the shadow's factor there (``_val``). Before any
   of this, a calibration's flat field (``flatfield``: the clip's median
   frame, what does not move with the spheres: vignetting, the wall's band,
   the floor darkening beside the wall) is taken out of the frame, affinely
   about the tracer's level (a shadow on the floor does not darken the
   tracer).
3. A refined candidate must be black (half of its central disc below a
   quarter of the floor's level, ``TRACER_DARKNESS``): a round shadow is not.
   If the black pixels about it are centred elsewhere, or the floor just
   outside its outline is below the threshold over an eighth of the way
   round, the outline took in a deep shadow beside the tracer and is refined
   again with the threshold at ``TRACER_DARKNESS``; if nothing is found at
   half the floor's level, the lattice is read again at that level (a deep
   shadow may have joined the tracer's runs into one too long for a sphere).
4. One refined candidate is the tracer; none is a missing tracer; two or more
   that lie a diameter apart make the frame ambiguous (status AMBIGUOUS),
   never resolved by picking one.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from .flatfield import flattened
from .shadow import shadow_factor, shadow_params
from .common import (AMBIGUOUS, FOUND, MISSING, NAN, axis_span, check_frame, half_chord,
                     inside_interior, interior, covering_lattice, local_form, median_u8, px,
                     rectified_metric, tracer_form)

__all__ = ["detect_improved", "improved_status", "estimate_vanishing_line", "outline_shapes",
           "with_vanishing_line"]

_MAX_RUNS = 64


@njit(cache=True, inline="always")
def _val(frame, axis, fixed, i, a0, gains):
    """Pixel i of the line, divided by the tracer's attached shadow where a shadow model
    is given (``gains``: 1 / ``shadow.shadow_factor`` at pixels a0 - h .. a0 + h, from
    ``_gains``). Without one (gains None) the branch is pruned when compiled: the pixel
    as it is, at no cost."""
    if gains is None:
        return px(frame, axis, fixed, i)
    return float(px(frame, axis, fixed, i)) * gains[i - a0 + (gains.shape[0] - 1) // 2]


@njit(cache=True)
def _gains(axis, fixed, a0, half, tx, ty, sp, buf):
    """1 / S at the pixels a0 - half .. a0 + half of the line (each read of an edge's
    window uses it: the shadow's factor is computed once a pixel), in ``buf`` (a view
    of its first 2 half + 1 entries; no allocation per edge)."""
    g = buf[:2 * half + 1]
    for k in range(-half, half + 1):
        if axis == 0:
            g[k + half] = 1.0 / shadow_factor(float(a0 + k), float(fixed), tx, ty, sp)
        else:
            g[k + half] = 1.0 / shadow_factor(float(fixed), float(a0 + k), tx, ty, sp)
    return g


_MAX_CANDIDATES = 8
_CHI2_2DOF_99 = 9.21  # the 99 % quantile of chi^2 with 2 degrees of freedom


@njit(cache=True)
def _chord(frame, axis, fixed, lo, hi, c_along, r, threshold, m, wall_px, tx, ty, sp, buf):
    """Sub-pixel chord of the dark disc on one line.

    The line is row ``fixed`` (axis 0, along x) or column ``fixed`` (axis 1,
    along y); the pixels lo..hi are inside the dish. The run below T nearest
    to ``c_along`` is taken, bridging bright gaps (a highlight) within
    r + 2 px of it. Each end is located from the area the tracer covers in a
    window of 2m pixels around the threshold crossing:

        x_left  = (a + m - 1/2) - sum_{i=a-m}^{a+m-1} c_i,
        c_i     = (bg - v_i) / (bg - dark),

    exact for an area-sampled edge of any blur narrower than the window,
    with bg the local floor just outside the window and dark the tracer's
    level inside the run. Returns (left, right, left_ok, right_ok) where an
    end whose window comes within ``wall_px`` of the interior's limit (the
    wall, its shadow, the image edge) is not ok.
    """
    n_lo = max(lo, int(math.floor(c_along - r - 2.0 * m - 4.0)))
    n_hi = min(hi, int(math.ceil(c_along + r + 2.0 * m + 4.0)))
    if n_hi - n_lo < 4:
        return NAN, NAN, False, False, 0.0, 0.0
    # Dark pixels nearest to the expected centre on each side.
    ic = min(max(int(math.floor(c_along + 0.5)), n_lo), n_hi)
    a = -1
    b = -1
    reach = int(r + 2.0)
    for i in range(max(ic - reach, n_lo), min(ic + reach, n_hi) + 1):
        if px(frame, axis, fixed, i) < threshold:
            if a < 0:
                a = i
            b = i
    if a < 0:
        return NAN, NAN, False, False, 0.0, 0.0
    # Extend each end along the run (the disc may reach beyond ic +- reach).
    while a - 1 >= n_lo and px(frame, axis, fixed, a - 1) < threshold:
        a -= 1
    while b + 1 <= n_hi and px(frame, axis, fixed, b + 1) < threshold:
        b += 1
    # Tracer level: mean of run pixels at least m inside, below T (a highlight
    # is above T and left out).
    s = 0.0
    cnt = 0
    for i in range(a + m, b - m + 1):
        v = px(frame, axis, fixed, i)
        if v < threshold:
            s += v
            cnt += 1
    if cnt == 0:
        for i in range(a, b + 1):
            v = px(frame, axis, fixed, i)
            if v < threshold:
                s += v
                cnt += 1
    dark = s / cnt
    lim_lo = int(math.ceil(lo + wall_px))
    lim_hi = int(math.floor(hi - wall_px))
    left, left_ok, wl = _edge(frame, axis, fixed, a, -1, m, dark, threshold, lim_lo, lim_hi,
                              a, b, tx, ty, sp, buf)
    right, right_ok, wr = _edge(frame, axis, fixed, b, 1, m, dark, threshold, lim_lo, lim_hi,
                                a, b, tx, ty, sp, buf)
    return left, right, left_ok, right_ok, wl, wr


@njit(cache=True)
def _crossing(frame, axis, fixed, a, sgn, reach, level, gains):
    """Where the profile from a - sgn reach outwards first rises through
    ``level`` (linear between pixel centres); NaN if it does not within 2 reach."""
    i = a - sgn * reach
    prev = _val(frame, axis, fixed, i, a, gains)
    for k in range(2 * reach + 1):
        i += sgn
        v = _val(frame, axis, fixed, i, a, gains)
        if v >= level and prev < level:
            return (i - sgn) + sgn * (level - prev) / (v - prev)
        prev = v
    return NAN


@njit(cache=True)
def _blur_window(frame, axis, fixed, a, sgn, m_max, dark_run, threshold, lim_lo, lim_hi,
                 run_a, run_b, gains):
    """(m, var): half-width m of the edge window from the edge's own blur (0 = no
    room) and var, the located end's variance along the line in units of
    noise^2 / contrast^2: 2 for a sharp edge (two pixels' area), 2 pi s^2 for
    a blurred one (the half-level crossing, the profile's slope contrast /
    sqrt(2 pi s^2) there, s^2 = sigma^2 + 1/12).

    Levels from just beyond the widest window give the 25 % and 75 %
    crossings; their distance w is 1.349 sqrt(sigma^2 + 1/12) for a Gaussian
    blur of sigma px and square pixels, and the blur's tail is below 2.3 %
    at 2 sigma: m = ceil(2 sigma + 1/2) px from the crossing (1 on a sharp
    edge).
    """
    mm = m_max
    while mm >= 1:
        o = a + sgn * (mm + 2)
        if lim_lo <= o <= lim_hi:
            break
        mm -= 1
    if mm < 1:
        return 0, 0.0
    bg = 0.5 * (_val(frame, axis, fixed, a + sgn * (mm + 1), a, gains)
                + _val(frame, axis, fixed, a + sgn * (mm + 2), a, gains))
    dark = dark_run
    i1 = a - sgn * mm
    i2 = a - sgn * (mm + 1)
    if run_a <= min(i1, i2) and max(i1, i2) <= run_b:
        v1 = _val(frame, axis, fixed, i1, a, gains)
        v2 = _val(frame, axis, fixed, i2, a, gains)
        if v1 < threshold and v2 < threshold:
            dark = 0.5 * (v1 + v2)
    if bg - dark < 10.0:
        return 0, 0.0
    x25 = _crossing(frame, axis, fixed, a, sgn, mm, dark + 0.25 * (bg - dark), gains)
    x75 = _crossing(frame, axis, fixed, a, sgn, mm, dark + 0.75 * (bg - dark), gains)
    if not (math.isfinite(x25) and math.isfinite(x75)):
        return mm, 2.0 * mm
    w = abs(x75 - x25)
    if w <= 1.0:
        return 1, 2.0  # a sharp edge: interpolated between pixel centres, w lies in [0.5, 1]
    sig2 = (w / 1.349) ** 2 - 1.0 / 12.0
    sig = math.sqrt(sig2) if sig2 > 0 else 0.0
    m = max(1, min(int(math.ceil(2.0 * sig + 0.5)), mm))
    # the edge's slope along the line is contrast / sqrt(2 pi s^2), s^2 = sigma^2 + 1/12,
    # whatever window there is room for
    return m, max(2.0 * math.pi * (w / 1.349) ** 2, 2.0)


@njit(cache=True)
def _edge(frame, axis, fixed, a, sgn, m_max, dark_run, threshold, lim_lo, lim_hi, run_a, run_b,
          tx, ty, sp, buf):
    """Sub-pixel end of a dark run whose last dark pixel is ``a``, the floor on
    the side ``sgn`` (-1: below a, +1: above a).

    The window is the 2m px about the crossing, m from the edge's own blur
    (``_blur_window``, at most m_max): a window no wider than the blur keeps a
    shadow's or a neighbour's gradient out of it, one as wide keeps the
    blur's tail out of the levels. A sharp edge (m = 1) is located from the
    tracer's area in the window (exact for square pixels); a blurred one at
    the half-level crossing (unbiased for a symmetric blur). The levels are
    local: the floor (bg) from the pixel just beyond the window, the
    tracer (dark) from the two just inside it when they are dark (its shading
    varies over the disc), else the run's mean. Not ok when the window and
    its floor pixels do not fit in lim_lo..lim_hi (the wall, the frame).
    Returns (position, ok, contrast^2 / var), var from ``_blur_window``: the
    noise's share of the position's variance along the line is noise^2 var /
    contrast^2.
    """
    if sp is None:
        gains = None
    else:
        gains = _gains(axis, fixed, a, m_max + 3, tx, ty, sp, buf)
    m, var = _blur_window(frame, axis, fixed, a, sgn, m_max, dark_run, threshold, lim_lo,
                          lim_hi, run_a, run_b, gains)
    if m < 1:
        return NAN, False, 0.0
    # the wall's edge is blurred as much as this one: the floor pixel keeps m px from it
    o2 = a + sgn * (m + 1)
    if o2 < lim_lo + (m - 1) or o2 > lim_hi - (m - 1):
        return NAN, False, 0.0
    # The floor's level at the edge: the nearest pixel the blur leaves clean. Where a
    # shadow's penumbra meets the rim the floor darkens towards the edge, and every pixel
    # farther out reads it lighter than at the edge (the half level too high, the point
    # outwards): on the held-out high-light setup the average of two pixels gave 0.070 px
    # RMS, this one 0.058.
    bg = float(_val(frame, axis, fixed, a + sgn * (m + 1), a, gains))
    # the tracer's level just inside the window
    i1 = a - sgn * m
    i2 = a - sgn * (m + 1)
    dark = dark_run
    if run_a <= min(i1, i2) and max(i1, i2) <= run_b:
        v1 = _val(frame, axis, fixed, i1, a, gains)
        v2 = _val(frame, axis, fixed, i2, a, gains)
        if v1 < threshold and v2 < threshold:
            dark = 0.5 * (v1 + v2)
    if bg - dark < 10.0 or bg < threshold:
        return NAN, False, 0.0
    # the located end's variance along the line is noise^2 var / contrast^2 (the noise
    # common to the frame): its weight in the fit
    wgt = (bg - dark) ** 2 / var
    if m > 1:
        # a blurred edge: the half-level crossing (unbiased for a symmetric blur, and
        # blind to the blur's tails that a finite window cuts)
        x = _crossing(frame, axis, fixed, a, sgn, m, 0.5 * (bg + dark), gains)
        if x != x:
            return NAN, False, 0.0
        return x, True, wgt
    inv = 1.0 / (bg - dark)
    cov = 0.0
    if sgn < 0:
        for i in range(a - m, a + m):
            cov += (bg - _val(frame, axis, fixed, i, a, gains)) * inv
        return (a + m - 0.5) - cov, True, wgt
    for i in range(a - m + 1, a + m + 1):
        cov += (bg - _val(frame, axis, fixed, i, a, gains)) * inv
    return (a - m + 0.5) + cov, True, wgt


@njit(cache=True)
def _lattice_runs(frame, cx, cy, m11, m12, m22, rows, cols, threshold, gap_max, len_max, runs):
    """Dark runs on the lattice lines; bright gaps <= gap_max are bridged.

    runs[k] = (axis, fixed, start, end); returns the number found.
    """
    h, w = frame.shape
    n = 0
    for axis in range(2):
        lines = rows if axis == 0 else cols
        for k in range(lines.shape[0]):
            fixed = lines[k]
            lo, hi, on_frame = axis_span(axis, fixed, h, w, cx, cy, m11, m12, m22)
            if not on_frame:
                continue
            start = -1
            end = -1
            for i in range(lo, hi + 2):
                dark = i <= hi and px(frame, axis, fixed, i) < threshold
                if dark:
                    if start < 0:
                        start = i
                    elif i - end - 1 > gap_max or i - start + 1 > len_max:
                        # Too far from the current run: close it, open a new one.
                        if n < runs.shape[0]:
                            runs[n, 0] = axis
                            runs[n, 1] = fixed
                            runs[n, 2] = start
                            runs[n, 3] = end
                            n += 1
                        start = i
                    end = i
                elif start >= 0 and (i > hi or i - end > gap_max):
                    if n < runs.shape[0]:
                        runs[n, 0] = axis
                        runs[n, 1] = fixed
                        runs[n, 2] = start
                        runs[n, 3] = end
                        n += 1
                    start = -1
    return n


_MAX_POINTS = 128  # 2 axes x 29 lines x 2 ends


@njit(cache=True)
def _edge_points(frame, x0, y0, cx, cy, m11, m12, m22, n11, n12, n22, r, threshold, m,
                 n_lines, span, wall_px, pts, sp):
    """Sub-pixel points of the tracer's outline on rows and columns about (x0, y0).

    Lines at integer offsets within +-span r of (x0, y0) (at most ``n_lines``
    per axis, evenly spaced): there the outline crosses the line at no more
    than asin(span) from square, so the edge window stays narrow. Each clean
    end (``_chord``: its window inside the dish and on the frame) is a point
    pts[k] = (x, y, contrast^2 / var): the last, the inverse of its error's
    variance normal to the outline in units of the noise's (``_edge``; the
    error along the line times cos); returns the count.
    """
    h, w = frame.shape
    reach = span * r
    # the shadow's gains of one edge window (m_line + 3 px either side, m_line <= 2 m)
    if sp is None:
        buf = None
    else:
        buf = np.empty(2 * (2 * m + 4) + 1)
    step = max(1, int(math.ceil(2.0 * reach / max(n_lines - 1, 1))))
    kmax = int(reach / step)
    n = 0
    for axis in range(2):
        base = y0 if axis == 0 else x0
        c_along = x0 if axis == 0 else y0
        b0 = int(math.floor(base + 0.5))
        for k in range(-kmax, kmax + 1):
            fixed = b0 + k * step
            lo, hi, on_frame = axis_span(axis, fixed, h, w, cx, cy, m11, m12, m22)
            if not on_frame or hi - lo < 4:
                continue
            d = fixed - base
            if axis == 0:
                off, hc = half_chord(d, n11, n12, n22)
            else:
                off, hc = half_chord(d, n22, n12, n11)
            if hc <= 0.0:
                continue
            # the line crosses the outline at cos(angle) = hc / r from square: a blur
            # spreads over 1 / cos as many px along it
            m_line = int(m * min(r / hc, 2.0) + 0.5)
            # the cosine of the angle between the line and the outline's normal where
            # each end is expected
            cs0 = _cos_to_line(axis, off - hc, d, n11, n12, n22)
            cs1 = _cos_to_line(axis, off + hc, d, n11, n12, n22)
            left, right, lok, rok, wl, wr = _chord(frame, axis, fixed, lo, hi, c_along + off,
                                                   r, threshold, m_line, wall_px, x0, y0, sp,
                                                   buf)
            if lok and rok and right - left < 0.3 * hc:
                continue  # a sliver, not the disc
            for e in range(2):
                ok = lok if e == 0 else rok
                if not ok or n >= pts.shape[0]:
                    continue
                pos = left if e == 0 else right
                if axis == 0:
                    pts[n, 0] = pos
                    pts[n, 1] = fixed
                else:
                    pts[n, 0] = fixed
                    pts[n, 1] = pos
                # a point's error normal to the outline is cos times its error along the line
                cs = cs0 if e == 0 else cs1
                cos2 = max(cs * cs, 0.25)  # lines within 0.75 r: cos^2 >= 0.44 on a circle
                pts[n, 2] = (wl if e == 0 else wr) / cos2
                n += 1
    return n


@njit(cache=True)
def _cos_to_line(axis, t, d, n11, n12, n22):
    """|cos| of the angle between a line of ``axis`` and the outline's normal at the
    point t along, d across the line from the centre."""
    dx = t if axis == 0 else d
    dy = d if axis == 0 else t
    gx = n11 * dx + n12 * dy
    gy = n12 * dx + n22 * dy
    g = math.hypot(gx, gy)
    if g <= 0.0:
        return 1.0
    return abs(gx if axis == 0 else gy) / g


@njit(cache=True)
def _fit_outline(pts, n, x0, y0, n11, n12, n22, r, reject_px, keep):
    """Centre of the outline of known shape N (free size) through the points.

    Gauss-Newton on the geometric residuals e_i = r (sqrt(q_i) - rho),
    q_i = (p_i - c)^T N (p_i - c): a uniform error of the edge radius (blur,
    the sphere's height above the floor) changes rho, not the centre, on a
    full outline or on an arc. Points farther than max(3 sigma, reject_px)
    from the outline are left out (a touching sphere, dust, a shadow's edge
    in the window) and the fit repeated. Once that has converged, the points
    are weighted by their own error's variance (``_variance_weights``; pts[:, 2]
    is contrast^2 / var of each point) and the fit goes on from there.
    Returns (x, y, rho, n_used).
    """
    cxf = x0
    cyf = y0
    rho = 1.0
    wts = np.ones(n)
    weighted = False
    for i in range(n):
        keep[i] = True
    used = n
    for it in range(10):
        # normal equations of the linearised residuals
        a00 = a01 = a02 = a11 = a12 = a22 = 0.0
        b0 = b1 = b2 = 0.0
        used = 0
        for i in range(n):
            if not keep[i]:
                continue
            dx = pts[i, 0] - cxf
            dy = pts[i, 1] - cyf
            gx = n11 * dx + n12 * dy
            gy = n12 * dx + n22 * dy
            q = dx * gx + dy * gy
            if q <= 1e-12:
                continue
            sq = math.sqrt(q)
            e = sq - rho
            jx = -gx / sq
            jy = -gy / sq
            wi = wts[i]
            a00 += wi * jx * jx
            a01 += wi * jx * jy
            a02 -= wi * jx
            a11 += wi * jy * jy
            a12 -= wi * jy
            a22 += wi
            b0 -= wi * jx * e
            b1 -= wi * jy * e
            b2 += wi * e
            used += 1
        if used < 5:
            return NAN, NAN, NAN, used
        # solve the 3 x 3 system (symmetric) by Cramer's rule
        c00 = a11 * a22 - a12 * a12
        c01 = a02 * a12 - a01 * a22
        c02 = a01 * a12 - a02 * a11
        det = a00 * c00 + a01 * c01 + a02 * c02
        if abs(det) < 1e-12 * (a22 / used) ** 3:
            return NAN, NAN, NAN, used
        c11 = a00 * a22 - a02 * a02
        c12 = a01 * a02 - a00 * a12
        c22 = a00 * a11 - a01 * a01
        d0 = (c00 * b0 + c01 * b1 + c02 * b2) / det
        d1 = (c01 * b0 + c11 * b1 + c12 * b2) / det
        d2 = (c02 * b0 + c12 * b1 + c22 * b2) / det
        cxf += d0
        cyf += d1
        rho += d2
        if it >= 2:
            # reject against the current fit
            res = np.empty(n)
            m_ = 0
            for i in range(n):
                if keep[i]:
                    dx = pts[i, 0] - cxf
                    dy = pts[i, 1] - cyf
                    q = dx * (n11 * dx + n12 * dy) + dy * (n12 * dx + n22 * dy)
                    res[m_] = abs(math.sqrt(max(q, 0.0)) - rho) * r
                    m_ += 1
            tol = max(3.0 * 1.4826 * np.median(res[:m_]), reject_px)
            changed = False
            for i in range(n):
                if keep[i]:
                    dx = pts[i, 0] - cxf
                    dy = pts[i, 1] - cyf
                    q = dx * (n11 * dx + n12 * dy) + dy * (n12 * dx + n22 * dy)
                    if abs(math.sqrt(max(q, 0.0)) - rho) * r > tol:
                        keep[i] = False
                        changed = True
            if not changed and abs(d0) + abs(d1) < 1e-4:
                if weighted:
                    break
                weighted = _variance_weights(pts, n, keep, cxf, cyf, rho, n11, n12, n22, r,
                                             wts)
                if not weighted:
                    break
    return cxf, cyf, rho, used


@njit(cache=True)
def _variance_weights(pts, n, keep, cxf, cyf, rho, n11, n12, n22, r, wts):
    """Weights 1 / (s0 + k u_i) of the edge points from the unweighted fit's residuals.

    A point's error has a part that a frame's noise makes, k u_i with u_i =
    var_i / contrast_i^2 (``_edge``; k the noise's variance) and a part that
    does not shrink with contrast (shading, a shadow, the pixel grid): s0.
    Both from the least-squares fit of the squared residuals e_i^2 = s0 +
    k u_i over the points kept. Where noise dominates the weights follow
    contrast^2 / var (a blurred edge counts less); where the rest does,
    they are equal. False (weights left at 1) when neither is positive.
    """
    su = suu = se = sue = 0.0
    cnt = 0
    for i in range(n):
        if not keep[i] or pts[i, 2] <= 0.0:
            continue
        dx = pts[i, 0] - cxf
        dy = pts[i, 1] - cyf
        q = dx * (n11 * dx + n12 * dy) + dy * (n12 * dx + n22 * dy)
        e = (math.sqrt(max(q, 0.0)) - rho) * r
        u = 1.0 / pts[i, 2]
        su += u
        suu += u * u
        se += e * e
        sue += u * e * e
        cnt += 1
    if cnt < 8:
        return False
    den = cnt * suu - su * su
    if den <= 0.0:
        return False
    k = (cnt * sue - su * se) / den
    s0 = (se - k * su) / cnt
    if k <= 0.0:
        return False  # no noise term: equal weights
    if s0 < 0.0:
        # all noise: refit e^2 = k u alone
        k = sue / suu
        s0 = 0.0
    for i in range(n):
        if pts[i, 2] > 0.0:
            wts[i] = 1.0 / (s0 + k / pts[i, 2])
        else:
            wts[i] = 0.0
    # scale to a mean of 1 (the singularity test's scale)
    m = 0.0
    for i in range(n):
        m += wts[i]
    m /= n
    if m <= 0.0:
        return False
    for i in range(n):
        wts[i] /= m
    return True


@njit(cache=True)
def _refine(frame, x0, y0, cx, cy, m11, m12, m22, n11, n12, n22, r, threshold, m,
            n_lines, span, reject_px, wall_px, persp, sp):
    """Sub-pixel centre from the outline's edge points about (x0, y0); (x, y, ok).

    Twice: edge points on rows and columns through the current centre, then
    the outline fitted to them (``_fit_outline``). Where the tracer touches
    the wall or the image edge the cut ends give no point and the arc that is
    left fixes the centre.
    """
    pts = np.empty((_MAX_POINTS, 3))
    keep = np.empty(_MAX_POINTS, np.bool_)
    det_n = n11 * n22 - n12 * n12
    for it in range(2):
        if persp[2] != 0.0:
            # the outline's shape where the tracer is (a tilted camera's perspective)
            n11, n12, n22 = local_form(x0, y0, persp[0], persp[1], persp[2], persp[3],
                                       persp[4], persp[5], det_n)
        n = _edge_points(frame, x0, y0, cx, cy, m11, m12, m22, n11, n12, n22, r, threshold, m,
                         n_lines, span, wall_px, pts, sp)
        if n < 6:
            return NAN, NAN, False
        xn, yn, rho, used = _fit_outline(pts, n, x0, y0, n11, n12, n22, r, reject_px, keep)
        if not (math.isfinite(xn) and math.isfinite(yn)) or used < 6:
            return NAN, NAN, False
        if not (0.8 <= rho <= 1.25):
            return NAN, NAN, False  # not a tracer-sized outline
        if abs(xn - x0) > r or abs(yn - y0) > r:
            return NAN, NAN, False  # refinement disagrees with the lattice: not the tracer
        x0 = xn
        y0 = yn
    return x0, y0, True


#: The tracer is black: at least half of its disc (radius r/2 about the fitted centre)
#: lies below this fraction of the floor's level. Measured: the independent corpus's
#: tracer 0.10-0.18 of the floor (the disc's median, every setup, clean and defocus);
#: a white sphere's shadow under one lamp at 55 degrees 0.34 (tools/raytrace_dish.py,
#: "lamp"), which half the floor's level takes for a tracer.
TRACER_DARKNESS = 0.25


@njit(cache=True)
def _dark_disc(frame, x, y, r, level):
    """True if at least half the pixels within r/2 of (x, y) are darker than ``level``."""
    h, w = frame.shape
    rr = 0.5 * r
    count = 0
    dark = 0
    for iy in range(max(int(y - rr), 0), min(int(y + rr) + 2, h)):
        for ix in range(max(int(x - rr), 0), min(int(x + rr) + 2, w)):
            if (ix - x) ** 2 + (iy - y) ** 2 <= rr * rr:
                count += 1
                if frame[iy, ix] < level:
                    dark += 1
    return count > 0 and 2 * dark >= count


@njit(cache=True)
def _dark_surround(frame, x, y, radius, level, cx, cy, m11, m12, m22):
    """True if more than an eighth of the circle of ``radius`` about (x, y), where it
    lies inside the dish interior, is darker than ``level`` (64 samples, bilinear)."""
    h, w = frame.shape
    dark = 0
    inside = 0
    for k in range(64):
        a = 2.0 * math.pi * k / 64
        sx = x + radius * math.cos(a)
        sy = y + radius * math.sin(a)
        if not inside_interior(sx, sy, cx, cy, m11, m12, m22):
            continue
        ix = int(sx)
        iy = int(sy)
        if ix < 0 or iy < 0 or ix + 1 >= w or iy + 1 >= h:
            continue
        fx = sx - ix
        fy = sy - iy
        v = ((1 - fx) * (1 - fy) * frame[iy, ix] + fx * (1 - fy) * frame[iy, ix + 1]
             + (1 - fx) * fy * frame[iy + 1, ix] + fx * fy * frame[iy + 1, ix + 1])
        inside += 1
        if v < level:
            dark += 1
    return 8 * dark > inside


@njit(cache=True)
def _black_centroid(frame, x, y, r, level, cx, cy, m11, m12, m22, passes, stride):
    """Where the black blob near (x, y) is centred: the centroid of the pixels darker
    than ``level`` within r (every ``stride``-th row and column), inside the dish
    interior (not the rim's dark ring), recentred up to ``passes`` times (a disc about
    a wrong centre clips the blob's far side)."""
    h, w = frame.shape
    for _ in range(passes):
        x_in = x
        y_in = y
        sx = 0.0
        sy = 0.0
        count = 0
        for iy in range(max(int(y - r), 0), min(int(y + r) + 2, h), stride):
            for ix in range(max(int(x - r), 0), min(int(x + r) + 2, w), stride):
                if (ix - x) ** 2 + (iy - y) ** 2 > r * r or frame[iy, ix] >= level:
                    continue
                if not inside_interior(ix, iy, cx, cy, m11, m12, m22):
                    continue
                sx += ix
                sy += iy
                count += 1
        if count == 0:
            break
        x = sx / count
        y = sy / count
        if math.hypot(x - x_in, y - y_in) < 0.01 * r:
            break   # centred
    return x, y


@njit(cache=True)
def _improved_kernel(frame, cx, cy, m11, m12, m22, n11, n12, n22, r, rows, cols,
                     threshold_in, m, n_lines, span, reject_px, wall_px, persp, sp):
    bg = median_u8(frame, cx, cy, m11, m12, m22, rows, cols)
    if bg < 20.0:
        return NAN, NAN, MISSING  # too dark to see a black tracer
    threshold = 0.5 * bg if threshold_in < 0 else threshold_in
    xs, ys, n_ok = _find(frame, cx, cy, m11, m12, m22, n11, n12, n22, r, rows, cols, threshold,
                         bg, m, n_lines, span, reject_px, wall_px, persp, sp)
    if n_ok == 0 and threshold_in < 0:
        # Nothing black at half the floor's level: a deep shadow may have joined the
        # tracer's blob (too long a run), or been all there was. Below the darkest
        # shadow the tracer stands alone.
        xs, ys, n_ok = _find(frame, cx, cy, m11, m12, m22, n11, n12, n22, r, rows, cols,
                             TRACER_DARKNESS * bg, bg, m, n_lines, span, reject_px, wall_px,
                             persp, sp)
    if n_ok == 0:
        return NAN, NAN, MISSING
    if n_ok > 1:
        return NAN, NAN, AMBIGUOUS
    return xs, ys, FOUND


@njit(cache=True)
def _find(frame, cx, cy, m11, m12, m22, n11, n12, n22, r, rows, cols, threshold, bg, m,
          n_lines, span, reject_px, wall_px, persp, sp):
    """The tracer-like blobs at one threshold: (x, y) of the last, and how many."""
    diam = 2.0 * r
    runs = np.empty((_MAX_RUNS, 4), np.int64)
    n = _lattice_runs(frame, cx, cy, m11, m12, m22, rows, cols, threshold, int(0.4 * diam),
                      int(diam + 3.0), runs)
    min_len = 0.2 * diam
    # Candidates: a horizontal and a vertical run that cross; longest pair first.
    cand = np.empty((_MAX_CANDIDATES, 3))
    nc = 0
    for p in range(n):
        if runs[p, 0] != 0:
            continue
        lp = runs[p, 3] - runs[p, 2] + 1
        if lp < min_len:
            continue
        mx = 0.5 * (runs[p, 2] + runs[p, 3])
        for q in range(n):
            if runs[q, 0] != 1:
                continue
            lq = runs[q, 3] - runs[q, 2] + 1
            if lq < min_len:
                continue
            my = 0.5 * (runs[q, 2] + runs[q, 3])
            if abs(mx - runs[q, 1]) <= r + 1.0 and abs(my - runs[p, 1]) <= r + 1.0:
                nc = _add_candidate(cand, nc, mx, my, lp + lq, diam)
    if nc == 0:
        # A single long run: the tracer's centre lies within r of it.
        for p in range(n):
            lp = runs[p, 3] - runs[p, 2] + 1
            if lp >= 0.6 * diam:
                mid = 0.5 * (runs[p, 2] + runs[p, 3])
                if runs[p, 0] == 0:
                    nc = _add_candidate(cand, nc, mid, runs[p, 1], lp, diam)
                else:
                    nc = _add_candidate(cand, nc, runs[p, 1], mid, lp, diam)
    xs = NAN
    ys = NAN
    n_ok = 0
    for c in range(nc):
        x, y, ok = _refine(frame, cand[c, 0], cand[c, 1], cx, cy, m11, m12, m22, n11, n12, n22,
                           r, threshold, m, n_lines, span, reject_px, wall_px, persp, sp)
        if not ok:
            continue
        black = TRACER_DARKNESS * bg
        if not _dark_disc(frame, x, y, r, black):
            continue  # a round dark blob, but not black: a shadow
        if threshold > black:
            # a coarse look first (every other pixel, one pass): the usual tracer is
            # centred on its black pixels and its surround is floor
            bx, by = _black_centroid(frame, x, y, r, black, cx, cy, m11, m12, m22, 1, 2)
            if (math.hypot(bx - x, by - y) > 0.1 * r
                    or _dark_surround(frame, x, y, r + 1.5, threshold, cx, cy, m11, m12, m22)):
                bx, by = _black_centroid(frame, x, y, r, black, cx, cy, m11, m12, m22, 4, 1)
                # The outline took in a deep shadow (or another dark blob) beside the
                # tracer: its black part lies off its centre, or the floor just outside
                # it is darker than the threshold over an eighth of the way round.
                # Refine below the shadow.
                x, y, ok = _refine(frame, bx, by, cx, cy, m11, m12, m22, n11, n12, n22, r,
                                   black, m, n_lines, span, reject_px, wall_px, persp, sp)
                if not (ok and _dark_disc(frame, x, y, r, black)):
                    continue
        if n_ok > 0 and math.hypot(x - xs, y - ys) <= r:
            continue  # the same blob reached from two candidates
        n_ok += 1
        xs = x
        ys = y
    return xs, ys, n_ok


@njit(cache=True)
def _add_candidate(cand, nc, x, y, score, diam):
    """Keep one candidate per blob (the best-scoring pair); returns the count."""
    for c in range(nc):
        if abs(cand[c, 0] - x) <= diam and abs(cand[c, 1] - y) <= diam:
            if score > cand[c, 2]:
                cand[c, 0] = x
                cand[c, 1] = y
                cand[c, 2] = score
            return nc
    if nc < cand.shape[0]:
        cand[nc, 0] = x
        cand[nc, 1] = y
        cand[nc, 2] = score
        nc += 1
    return nc


_NO_PERSPECTIVE = np.zeros(6)


@functools.lru_cache(maxsize=16)
def _shadow(calibration, shadow):
    from .shadow import ShadowModel

    return shadow_params(calibration, ShadowModel(*shadow))


@functools.lru_cache(maxsize=16)
def _perspective(calibration, vanishing_line):
    return np.array(rectified_metric(calibration, vanishing_line))


def improved_status(frame, calibration, threshold: float | None = None, edge_halfwidth: int = 2,
                    n_lines: int = 29, span: float = 0.75, margin_px: float = 1.0,
                    reject_px: float = 0.15, wall_px: float = 0.0, vanishing_line=None,
                    shadow=None):
    """(x, y, status) of ``detect_improved`` (status FOUND, MISSING or AMBIGUOUS)."""
    check_frame(frame)
    # a calibration that has measured the clip's flat field carries it
    frame = flattened(frame, calibration)
    if shadow is None:
        # a calibration that has measured the tracer's attached shadow carries it
        shadow = getattr(calibration, "shadow", None)
    sp = None if shadow is None else _shadow(calibration, tuple(float(v) for v in shadow))
    if vanishing_line is None:
        # a calibration that has found the floor's vanishing line carries it
        vanishing_line = getattr(calibration, "vanishing_line", None)
    persp = (_NO_PERSPECTIVE if vanishing_line is None
             else _perspective(calibration, tuple(float(v) for v in np.ravel(vanishing_line))))
    rows, cols = covering_lattice(calibration)
    cx, cy, m11, m12, m22 = interior(calibration, margin_px)
    n11, n12, n22 = tracer_form(calibration)
    r = calibration.sphere_radius_px * math.sqrt(calibration.axis_ratio)
    return _improved_kernel(frame, cx, cy, m11, m12, m22, n11, n12, n22, r, rows, cols,
                            -1.0 if threshold is None else float(threshold),
                            int(edge_halfwidth), int(n_lines), float(span),
                            float(reject_px), float(wall_px), persp, sp)


def detect_improved(frame: np.ndarray, calibration, threshold: float | None = None,
                    edge_halfwidth: int = 2, n_lines: int = 29, span: float = 0.75,
                    margin_px: float = 1.0, reject_px: float = 0.15,
                    wall_px: float = 0.0, vanishing_line=None,
                    shadow=None) -> tuple[float, float]:
    """Sub-pixel outline-fit detector (see the module docstring).

    Parameters
    ----------
    frame : (H, W) uint8
    calibration : Calibration
    threshold : float or None
        T in grey levels; None = half the floor's median level.
    edge_halfwidth : int
        m, half the widest edge window in px on a line square to the outline
        (wider on oblique lines, by 1 / cos); 2 covers a blur of sigma 0.75 px.
    n_lines : int
        At most this many rows and as many columns per refinement.
    span : float
        The lines lie within +-span radii of the centre.
    margin_px : float
        Interior limit: the dish rim minus this.
    reject_px : float
        Edge points farther than max(this, 3 sigma) from the fitted outline
        are left out.
    wall_px : float
        A chord end whose edge window comes this close to the interior limit
        is not used (the wall's shadow on the floor).
    vanishing_line : (3,) or None
        The floor's vanishing line (a, b, c), a u + b v + c = 0 px, of a
        tilted camera (``estimate_vanishing_line``): the tracer's outline is
        then fitted with the shape an imaged circle has where the tracer is
        (``common.rectified_metric``) instead of the rim's. None: the
        calibration's ``vanishing_line`` attribute if it has one, else the
        rim's shape everywhere (exact for a camera looking straight down).
        The rim's ellipse alone does not fix the line; on the corpus' tilted
        setup the rim's shape is up to 0.078 px off the outline at the wall.
    shadow : ShadowModel (six numbers) or None
        The tracer's attached shadow (``shadow.estimate_shadow``: the light's
        direction, the penumbra): every pixel an edge's levels and crossing
        are read from is divided by the shadow's factor there, so that a
        shadow's edge inside the blur does not move the edge point. None: the
        calibration's ``shadow`` attribute if it has one, else none.

    Returns
    -------
    (x, y) px, or (NaN, NaN) when there is no tracer or two candidates.
    """
    x, y, _ = improved_status(frame, calibration, threshold, edge_halfwidth, n_lines, span,
                              margin_px, reject_px, wall_px, vanishing_line, shadow)
    return x, y


def _outline_shape(pts, x0, y0, n0, r, reject_px=0.15):
    """(x, y, e1, e2, c11, c12, c22) of the ellipse (p - c)^T (N0 + E) (p - c) = rho^2
    through edge points, E = (e1 [[1, 0], [0, -1]] + e2 [[0, 1], [1, 0]]) / r^2, all five
    free (Gauss-Newton, points beyond max(3 sigma, reject_px) left out), with the
    covariance c of (e1, e2) from the residuals; None if it fails."""
    p = np.asarray(pts[:, :2], float)
    c = np.array([x0, y0], float)
    rho, e1, e2 = 1.0, 0.0, 0.0
    keep = np.ones(len(p), bool)
    for it in range(12):
        nf = n0 + np.array([[e1, e2], [e2, -e1]]) / (r * r)
        d = p[keep] - c
        g = d @ nf
        q = np.einsum("ij,ij->i", d, g)
        if (q <= 0).any() or keep.sum() < 12:
            return None
        sq = np.sqrt(q)
        jac = np.column_stack([-g[:, 0] / sq, -g[:, 1] / sq, -np.ones_like(sq),
                               0.5 * (d[:, 0] ** 2 - d[:, 1] ** 2) / (r * r * sq),
                               d[:, 0] * d[:, 1] / (r * r * sq)])
        step = np.linalg.lstsq(jac, -(sq - rho), rcond=None)[0]
        c = c + step[:2]
        rho += step[2]
        e1 += step[3]
        e2 += step[4]
        if it >= 3:
            nf = n0 + np.array([[e1, e2], [e2, -e1]]) / (r * r)
            d = p - c
            res = np.abs(np.sqrt(np.clip(np.einsum("ij,jk,ik->i", d, nf, d), 0, None)) - rho) * r
            tol = max(3.0 * 1.4826 * np.median(res[keep]), reject_px)
            keep = res <= tol
    # the shape's covariance from the last step's residuals: sigma^2 (J^T J)^-1
    dof = max(len(sq) - 5, 1)
    s2 = float(np.sum((sq - rho) ** 2)) / dof
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)[3:, 3:]
    except np.linalg.LinAlgError:
        return None
    return float(c[0]), float(c[1]), float(e1), float(e2), cov[0, 0], cov[0, 1], cov[1, 1]


def outline_shapes(frames, calibration, n_lines: int = 29, span: float = 0.75):
    """(K, 7) array of (x, y, e1, e2, c11, c12, c22): the tracer's outline shape and its
    covariance in the frames where it is found with its whole outline in view (edge
    points in every 30 degree sector), relative to the calibration's
    (``_outline_shape``); the data of ``estimate_vanishing_line``."""
    rows, cols = covering_lattice(calibration)
    cx, cy, m11, m12, m22 = interior(calibration, 1.0)
    n11, n12, n22 = tracer_form(calibration)
    n0 = np.array([[n11, n12], [n12, n22]])
    r = calibration.sphere_radius_px * math.sqrt(calibration.axis_ratio)
    out = []
    pts = np.empty((_MAX_POINTS, 3))
    for frame in frames:
        check_frame(frame)
        x, y, status = improved_status(frame, calibration)
        if status != FOUND:
            continue
        frame = flattened(frame, calibration)
        bg = median_u8(frame, cx, cy, m11, m12, m22, rows, cols)
        n = _edge_points(frame, x, y, cx, cy, m11, m12, m22, n11, n12, n22, r, 0.5 * bg, 2,
                         n_lines, span, 0.0, pts, None)
        ang = np.arctan2(pts[:n, 1] - y, pts[:n, 0] - x)
        sectors = np.bincount(((ang + np.pi) / (np.pi / 6)).astype(int) % 12, minlength=12)
        if n < 24 or sectors.min() < 2:
            continue
        shape = _outline_shape(pts[:n], x, y, n0, r)
        if shape is not None:
            out.append(shape)
    return np.array(out).reshape(-1, 7)


def estimate_vanishing_line(frames, calibration):
    """The floor's vanishing line (a, b, c) from how the tracer's outline shape
    changes across the image (``outline_shapes``): the line for which
    ``common.local_form`` predicts the measured ellipticities, up to a constant
    ellipticity common to all frames (a shadow's or the light's, not the
    camera's). (0, 0, 1), a camera that looks straight down, when the line found is
    not significant (chi^2 with 2 degrees of freedom below its 99 % quantile); None
    when fewer than 8 frames show a whole outline.

    Parameters
    ----------
    frames : iterable of (H, W) uint8
        Frames of one camera with the tracer in view in many places (a
        calibration's frames; the more whole outlines the better: on the
        corpus' tilted setups the line's error was 1-61 % from 12 whole
        outlines, a weak tilt sometimes not found, 1-28 % from about 70).
    calibration : Calibration
        The rim's ellipse (px) and the tracer's size.

    Returns
    -------
    (3,) array (a, b, c = 1), a u + b v + c = 0 px, or None.
    """
    from scipy.optimize import least_squares

    shapes = outline_shapes(frames, calibration)
    if len(shapes) < 8:
        return None
    # each frame's residual whitened by its own shape covariance: a blurred, noisy or
    # touched outline counts for what it measures
    data = np.empty_like(shapes)
    data[:, :4] = shapes[:, :4]
    for k, (c11, c12, c22) in enumerate(shapes[:, 4:]):
        try:
            low = np.linalg.cholesky(np.array([[c11, c12], [c12, c22]]))
        except np.linalg.LinAlgError:
            low = np.diag([np.inf, np.inf])
        wmat = np.linalg.inv(low)
        data[k, 4:] = wmat[0, 0], wmat[1, 0], wmat[1, 1]
    n11, n12, n22 = tracer_form(calibration)
    r = calibration.sphere_radius_px * math.sqrt(calibration.axis_ratio)
    det0 = n11 * n22 - n12 * n12
    scale = 1.0 / max(calibration.frame_shape or (1000,))

    def resid(par):
        l1, l2, c1, c2 = par
        l = (l1 * scale, l2 * scale, 1.0)
        try:
            metric = rectified_metric(calibration, l)
        except ValueError:
            return np.full(2 * len(data), 1e3)
        out = []
        for x, y, e1, e2, w11, w12, w22 in data:
            f11, f12, f22 = local_form(x, y, *metric, det0)
            d1 = e1 - (0.5 * r * r * ((f11 - n11) - (f22 - n22)) + c1)
            d2 = e2 - (r * r * (f12 - n12) + c2)
            # whitened by the frame's own shape covariance (w = its inverse Cholesky)
            out.append(w11 * d1)
            out.append(w12 * d1 + w22 * d2)
        return np.array(out)

    fit = least_squares(resid, np.zeros(4), method="lm")
    # frames whose shape is off the model by more than 3 sigma (a touching sphere that
    # bent the fit) are left out, once
    res = resid(fit.x).reshape(-1, 2)
    dist = np.hypot(res[:, 0], res[:, 1])
    good = dist <= 3.0 * 1.4826 * np.median(dist) + 1e-12
    if good.sum() >= 8 and not good.all():
        data = data[good]
        fit = least_squares(resid, fit.x, method="lm")
    # A camera that looks straight down (l = (0, 0, 1)) unless the data rule it out: the
    # line's covariance from the fit's residuals, a chi^2 test with 2 degrees of freedom
    # at 99 %; an insignificant line would only add its noise to every outline's shape.
    jac = fit.jac
    dof = max(jac.shape[0] - jac.shape[1], 1)
    s2 = float(fit.fun @ fit.fun) / dof
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)[:2, :2]
        chi2 = float(fit.x[:2] @ np.linalg.solve(cov, fit.x[:2]))
    except np.linalg.LinAlgError:
        chi2 = 0.0
    if not chi2 > _CHI2_2DOF_99:
        return np.array([0.0, 0.0, 1.0])
    return np.array([fit.x[0] * scale, fit.x[1] * scale, 1.0])


def with_vanishing_line(calibration, frames):
    """The calibration with the floor's vanishing line of a tilted camera attached.

    A camera that looks straight down images the dish's rim as a circle
    (``axis_ratio`` 1): the calibration is returned as it is. For an ellipse,
    the line is estimated from the frames (``estimate_vanishing_line``) and
    attached when it is significant; the improved detector then takes the
    tracer's outline shape at each place from it. A calibration that already
    carries a line (e.g. a saved one) is returned as it is.

    Parameters
    ----------
    calibration : Calibration
    frames : sequence of (H, W) uint8
        Frames of that camera, the tracer in many places (about 80 spread over
        a clip find a weak tilt that 28 may miss).

    Returns
    -------
    Calibration
    """
    import dataclasses

    if calibration.axis_ratio >= 1.0 or calibration.vanishing_line is not None:
        return calibration
    line = estimate_vanishing_line(frames, calibration)
    if line is None or (line[0] == 0.0 and line[1] == 0.0):
        return calibration
    return dataclasses.replace(calibration, vanishing_line=tuple(float(v) for v in line))
