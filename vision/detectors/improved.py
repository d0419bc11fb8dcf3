"""The improved detector: the paper's lattice, then sub-pixel chords.

Few pixels read (the paper's lattice, about 4,000 px, then 2 x n_chords
short chords, about 500 px), all of them used:

1. The lattice gives the floor level (median of its pixels), the threshold
   T = floor / 2 (unless given), and the dark runs; bright gaps up to 0.4
   diameters are bridged (a specular highlight splits a chord in two), runs
   shorter than 0.2 diameters are dust. A horizontal and a vertical run that
   cross within a radius make a candidate.
2. Each candidate is refined: ``n_chords`` rows and columns through it;
   each chord's ends are found to sub-pixel accuracy from the tracer's area
   in a window around the threshold crossing (``_chord``); the midpoints of
   chords with two clean ends give the centre. Near the dish wall (and its
   shadow) and at the image edge a chord end is not clean; then the clean
   ends and the known outline (a circle, or the calibration's ellipse) give
   it. Repeated once about the new centre.
3. One refined candidate is the tracer; none is a missing tracer; two or more
   that lie a diameter apart make the frame ambiguous (status AMBIGUOUS),
   never resolved by picking one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .common import (AMBIGUOUS, FOUND, MISSING, NAN, axis_span, check_frame, half_chord,
                     interior, lattice_lines, median_u8, px, tracer_form)

__all__ = ["detect_improved", "improved_status"]

_MAX_RUNS = 64
_MAX_CANDIDATES = 8


@njit(cache=True)
def _chord(frame, axis, fixed, lo, hi, c_along, r, threshold, m, wall_px):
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
        return NAN, NAN, False, False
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
        return NAN, NAN, False, False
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
    left_ok = a - m - 2 >= lo + wall_px
    right_ok = b + m + 2 <= hi - wall_px
    left = NAN
    right = NAN
    if left_ok:
        left, left_ok = _edge(frame, axis, fixed, a, -1, m, dark, threshold)
    if right_ok:
        right, right_ok = _edge(frame, axis, fixed, b, 1, m, dark, threshold)
    return left, right, left_ok, right_ok


@njit(cache=True, inline="always")
def _edge(frame, axis, fixed, a, sgn, m_max, dark, threshold):
    """Sub-pixel end of a dark run whose last dark pixel is ``a``, the floor on
    the side ``sgn`` (-1: below a, +1: above a); (position, ok).

    The window is 2m px about the crossing: m = 1 when the edge is sharp (the
    pixel two out is already floor), else m_max (a blurred edge). The narrow
    window keeps a shadow's or a neighbour's gradient in the floor out of it.
    """
    m = m_max
    if m_max > 1:
        bg_far = 0.5 * (px(frame, axis, fixed, a + sgn * (m_max + 1))
                        + px(frame, axis, fixed, a + sgn * (m_max + 2)))
        if bg_far - dark > 10.0:
            cov2 = (bg_far - px(frame, axis, fixed, a + 2 * sgn)) / (bg_far - dark)
            if cov2 < 0.08:
                m = 1
    bg = 0.5 * (px(frame, axis, fixed, a + sgn * (m + 1)) + px(frame, axis, fixed, a + sgn * (m + 2)))
    if bg - dark < 10.0 or bg < threshold:
        return NAN, False
    inv = 1.0 / (bg - dark)
    cov = 0.0
    if sgn < 0:
        for i in range(a - m, a + m):
            cov += (bg - px(frame, axis, fixed, i)) * inv
        return (a + m - 0.5) - cov, True
    for i in range(a - m + 1, a + m + 1):
        cov += (bg - px(frame, axis, fixed, i)) * inv
    return (a - m + 0.5) + cov, True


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


@njit(cache=True)
def _robust_mean(mids, wts, tol):
    """Weighted mean of the chord midpoints within ``tol`` of their median.

    A dust speck or a touching outline inside one chord's edge window moves
    that chord alone; the median of the chords tells it apart.
    """
    n = mids.shape[0]
    if n == 0:
        return NAN
    med = np.median(mids)
    s = 0.0
    sw = 0.0
    for i in range(n):
        if abs(mids[i] - med) <= tol:
            s += wts[i] * mids[i]
            sw += wts[i]
    return s / sw if sw > 0 else med


@njit(cache=True)
def _from_lengths(fixed, half, nf, kappa):
    """The centre across a set of full chords from their lengths alone.

    A chord at ``f`` (its line's coordinate) across an ellipse centred at c
    has half-length h with h^2 = A - kappa (f - c)^2, so
    h^2 + kappa f^2 = (A - kappa c^2) + 2 kappa c f is linear in f: a least
    squares line gives c, and A (the outline's size: A = r^2 for a circle).
    Needs three chords. Returns (c, A).
    """
    if nf < 3:
        return NAN, NAN
    sf = 0.0
    sy = 0.0
    for i in range(nf):
        sf += fixed[i]
        sy += half[i] * half[i] + kappa * fixed[i] * fixed[i]
    mf = sf / nf
    my = sy / nf
    sxx = 0.0
    sxy = 0.0
    for i in range(nf):
        df = fixed[i] - mf
        sxx += df * df
        sxy += df * (half[i] * half[i] + kappa * fixed[i] * fixed[i] - my)
    if sxx < 1e-9:
        return NAN, NAN
    slope = sxy / sxx
    c = 0.5 * slope / kappa
    return c, (my - slope * mf) + kappa * c * c


@njit(cache=True, inline="always")
def _cut_axis(from_lengths, from_ends):
    """A cut axis' coordinate: the mean of the two estimates where both exist
    (their errors, from chord-length and edge biases, partly cancel)."""
    if math.isfinite(from_lengths) and math.isfinite(from_ends):
        return 0.5 * (from_lengths + from_ends)
    return from_lengths if math.isfinite(from_lengths) else from_ends


@njit(cache=True)
def _refine(frame, x0, y0, cx, cy, m11, m12, m22, n11, n12, n22, r, threshold, m,
            n_chords, step, outlier_px, wall_px):
    """Sub-pixel centre from chords about (x0, y0); (x, y, ok).

    Each coordinate comes from the midpoints of the chords along it that have
    two clean ends; where there are none (the tracer against the wall or at
    the image edge cuts them), from the lengths of the other axis' full
    chords (``_from_lengths``), else from the clean ends and the outline.
    """
    h, w = frame.shape
    diam = 2.0 * r
    half = n_chords // 2
    nmax = 2 * half + 1
    mids = np.empty((2, nmax))
    wts = np.empty((2, nmax))
    fixv = np.empty((2, nmax))
    lenv = np.empty((2, nmax))
    one = np.empty((2, 2 * nmax))
    onew = np.empty((2, 2 * nmax))
    oside = np.empty((2, 2 * nmax))
    od = np.empty((2, 2 * nmax))
    one_est = np.empty(2 * nmax)
    det = n11 * n22 - n12 * n12
    kappa0 = det / (n11 * n11)  # rows: half-length^2 falls with the row's offset
    kappa1 = det / (n22 * n22)
    for it in range(2):
        nm = np.zeros(2, np.int64)
        no = np.zeros(2, np.int64)
        for axis in range(2):
            base = y0 if axis == 0 else x0
            c_along = x0 if axis == 0 else y0
            for k in range(-half, half + 1):
                fixed = int(math.floor(base + k * step + 0.5))
                lo, hi, on_frame = axis_span(axis, fixed, h, w, cx, cy, m11, m12, m22)
                if not on_frame or hi - lo < 4:
                    continue
                d = fixed - base
                if axis == 0:
                    off, hc = half_chord(d, n11, n12, n22)
                else:
                    off, hc = half_chord(d, n22, n12, n11)
                left, right, lok, rok = _chord(frame, axis, fixed, lo, hi, c_along + off, r,
                                               threshold, m, wall_px)
                if lok and rok:
                    length = right - left
                    if 0.3 * diam <= length <= diam + 2.0:
                        mids[axis, nm[axis]] = 0.5 * (left + right) - off
                        wts[axis, nm[axis]] = length
                        fixv[axis, nm[axis]] = fixed
                        lenv[axis, nm[axis]] = 0.5 * length
                        nm[axis] += 1
                        continue
                # One end cut by the wall: keep the clean end, its side and offset.
                if lok != rok and hc > 0.6 * r:
                    one[axis, no[axis]] = left - off if lok else right - off
                    oside[axis, no[axis]] = 1.0 if lok else -1.0
                    od[axis, no[axis]] = d
                    no[axis] += 1
        xn = _robust_mean(mids[0, :nm[0]], wts[0, :nm[0]], outlier_px)
        yn = _robust_mean(mids[1, :nm[1]], wts[1, :nm[1]], outlier_px)
        for axis in range(2):
            if nm[axis] > 0:
                continue
            # The cut axis: from the other axis' full chords' lengths, and from the
            # clean ends with the outline scaled to the size those lengths measure
            # (a sphere is nearer the camera than the floor the scale is set on).
            other = 1 - axis
            kap = kappa1 if axis == 0 else kappa0
            c_len, a_len = _from_lengths(fixv[other], lenv[other], nm[other], kap)
            a_model = 1.0 / (n22 if axis == 0 else n11)
            s2 = 1.0
            if math.isfinite(a_len) and a_len > 0:
                s2 = min(max(a_len / a_model, 0.94), 1.06)
            for k in range(no[axis]):
                if axis == 0:
                    off2, hc2 = half_chord(od[axis, k], n11 / s2, n12 / s2, n22 / s2)
                else:
                    off2, hc2 = half_chord(od[axis, k], n22 / s2, n12 / s2, n11 / s2)
                one_est[k] = one[axis, k] + oside[axis, k] * hc2
                onew[axis, k] = hc2
            c_end = _robust_mean(one_est[:no[axis]], onew[axis, :no[axis]], 2.0 * outlier_px)
            est = _cut_axis(c_len, c_end)
            if axis == 0:
                xn = est
            else:
                yn = est
        if not (math.isfinite(xn) and math.isfinite(yn)):
            return NAN, NAN, False
        if abs(xn - x0) > r or abs(yn - y0) > r:
            return NAN, NAN, False  # refinement disagrees with the lattice: not the tracer
        x0 = xn
        y0 = yn
    return x0, y0, True


@njit(cache=True)
def _improved_kernel(frame, cx, cy, m11, m12, m22, n11, n12, n22, r, rows, cols,
                     threshold_in, m, n_chords, step, outlier_px, wall_px):
    bg = median_u8(frame, cx, cy, m11, m12, m22, rows, cols)
    if bg < 20.0:
        return NAN, NAN, MISSING  # too dark to see a black tracer
    threshold = 0.5 * bg if threshold_in < 0 else threshold_in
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
    if nc == 0:
        return NAN, NAN, MISSING
    xs = NAN
    ys = NAN
    n_ok = 0
    for c in range(nc):
        x, y, ok = _refine(frame, cand[c, 0], cand[c, 1], cx, cy, m11, m12, m22, n11, n12, n22,
                           r, threshold, m, n_chords, step, outlier_px, wall_px)
        if not ok:
            continue
        if n_ok > 0 and math.hypot(x - xs, y - ys) <= r:
            continue  # the same blob reached from two candidates
        n_ok += 1
        xs = x
        ys = y
    if n_ok == 0:
        return NAN, NAN, MISSING
    if n_ok > 1:
        return NAN, NAN, AMBIGUOUS
    return xs, ys, FOUND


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


def improved_status(frame, calibration, threshold: float | None = None, edge_halfwidth: int = 2,
                    n_chords: int = 7, chord_step_px: float = 3.0, margin_px: float = 1.0,
                    outlier_px: float = 0.3, wall_px: float = 0.0):
    """(x, y, status) of ``detect_improved`` (status FOUND, MISSING or AMBIGUOUS)."""
    check_frame(frame)
    rows, cols = lattice_lines(calibration.cx, calibration.cy, calibration.px_per_mm)
    cx, cy, m11, m12, m22 = interior(calibration, margin_px)
    n11, n12, n22 = tracer_form(calibration)
    r = calibration.sphere_radius_px * math.sqrt(calibration.axis_ratio)
    return _improved_kernel(frame, cx, cy, m11, m12, m22, n11, n12, n22, r, rows, cols,
                            -1.0 if threshold is None else float(threshold),
                            int(edge_halfwidth), int(n_chords), float(chord_step_px),
                            float(outlier_px), float(wall_px))


def detect_improved(frame: np.ndarray, calibration, threshold: float | None = None,
                    edge_halfwidth: int = 2, n_chords: int = 7, chord_step_px: float = 3.0,
                    margin_px: float = 1.0, outlier_px: float = 0.3,
                    wall_px: float = 0.0) -> tuple[float, float]:
    """Sub-pixel scan-line detector (see the module docstring).

    Parameters
    ----------
    frame : (H, W) uint8
    calibration : Calibration
    threshold : float or None
        T in grey levels; None = half the floor's median level.
    edge_halfwidth : int
        m, half the edge window in px; 2 covers blur up to about 2 px.
    n_chords : int
        Chords per axis in the refinement (odd).
    chord_step_px : float
        Spacing of refinement chords.
    margin_px : float
        Interior limit: the dish rim minus this.
    outlier_px : float
        Chord midpoints farther than this from their median are outliers.
    wall_px : float
        A chord end whose edge window comes this close to the interior limit
        is not used (the wall's shadow on the floor).

    Returns
    -------
    (x, y) px, or (NaN, NaN) when there is no tracer or two candidates.
    """
    x, y, _ = improved_status(frame, calibration, threshold, edge_halfwidth, n_chords,
                              chord_step_px, margin_px, outlier_px, wall_px)
    return x, y
