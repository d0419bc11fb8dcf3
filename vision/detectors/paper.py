"""The paper's scan-line detector (Scherer et al. 2000, Fig. 3, Eq. 1), three ways.

10 horizontal and 10 vertical lines 20 px apart at +-10, +-30, ..., +-90 px
from the dish centre, restricted to the dish interior. Horizontal lines are
scanned left -> right (lines taken from the bottom of the dish up), vertical
lines bottom -> top (lines taken left to right); on the first line that has
one, x1 is the first pixel below T and x2 the next pixel above T; likewise
y1, y2. A dark run that reaches the end of the interior is closed there.

"paper-literal" (``literal=True, robust=False``)
    Eq. (1) read literally: x2 is the first pixel back above T, one past the
    tracer, which biases x_c by +1/2 px and y_c by 1/2 px upwards (rows are
    scanned bottom -> top).
"paper-plain" (``robust=False``)
    The faithful reading: x2, y2 the last pixel below T (the tracer's
    boundary pixel, what "right boundary" means), removing that bias. Any
    dark run is the tracer: a dust speck is taken for it, and a specular
    highlight splits the tracer's run in two.
"paper" (default, ``robust=True``)
    The same scan with three cheap checks: T is half the floor's median
    level on the lattice (not a fixed 100, which is wrong for another
    camera's exposure), bright gaps shorter than 0.4 diameters inside a run
    are bridged (the highlight), and a run must be 0.25 .. 1.3 diameters
    long to be the tracer (dust specks are a few px; a run the dish's
    interior limit closes, 3 px).
    All lines are scanned: tracer-sized runs that lie more than a diameter
    from the chosen one mean two dark blobs, and the frame is reported
    ambiguous rather than resolved by scan order.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .common import (AMBIGUOUS, FOUND, MISSING, NAN, axis_span, check_frame, interior,
                     lattice_lines, median_u8, px)

__all__ = ["detect_paper", "detect_paper_plain", "detect_paper_literal", "paper_status",
           "PAPER_THRESHOLD"]

# The paper's fixed threshold T (grey levels) for its 8-bit camera.
PAPER_THRESHOLD = 100.0


@njit(cache=True)
def _scan_axis(frame, axis, lines, cx, cy, m11, m12, m22, threshold, literal, robust,
               min_len, max_len, gap_max, diam):
    """Centre coordinate along ``axis`` and the status, from the lattice lines.

    Rows (axis 0) are read left -> right, columns (axis 1) bottom -> top.
    """
    h, w = frame.shape
    found = False
    best_mid = NAN
    best_line = 0
    for k in range(lines.shape[0]):
        fixed = lines[k]
        lo, hi, on_frame = axis_span(axis, fixed, h, w, cx, cy, m11, m12, m22)
        if not on_frame or hi < lo:
            continue
        n = hi - lo + 1
        start = -1  # first dark pixel of the current run (scan index)
        end = -1    # last dark pixel so far
        for s in range(n + 1):
            dark = False
            if s < n:
                i = lo + s if axis == 0 else hi - s
                v = px(frame, axis, fixed, i)
                # a pixel at exactly T neither opens nor closes a run (the paper's x2 is
                # the first pixel *above* T)
                dark = v < threshold if start < 0 else v <= threshold
            if dark:
                if start < 0:
                    start = s
                end = s
                continue
            if start < 0:
                continue
            # s is bright (or past the end): does the run close here?
            if s < n and robust and s - end <= gap_max:
                # a short bright gap (a highlight): is there dark beyond it?
                more = False
                for t in range(s + 1, min(end + gap_max + 2, n)):
                    j = lo + t if axis == 0 else hi - t
                    if px(frame, axis, fixed, j) < threshold:
                        more = True
                        break
                if more:
                    continue
            # the run is [start, end] in scan order; x2 one past it (literal) or its end
            length = end - start + 1
            if robust:
                # a run the wall closes is cut short: any length but a speck's
                ok = (min_len if s < n else 3.0) <= length <= max_len
            else:
                ok = length <= max_len
            if ok:
                last = end + 1 if literal else end
                mid_scan = 0.5 * (start + last)
                mid = lo + mid_scan if axis == 0 else hi - mid_scan
                if not found:
                    found = True
                    best_mid = mid
                    best_line = fixed
                elif abs(mid - best_mid) > diam or abs(fixed - best_line) > diam:
                    return NAN, AMBIGUOUS
            start = -1
            end = -1
            if not robust:
                break  # the paper reads the first run of a line only
        if found and not robust:
            return best_mid, FOUND
    if not found:
        return NAN, MISSING
    return best_mid, FOUND


@njit(cache=True)
def _paper_kernel(frame, cx, cy, m11, m12, m22, rows, cols, threshold, literal, robust, diam):
    if threshold < 0:
        floor = median_u8(frame, cx, cy, m11, m12, m22, rows, cols)
        if floor < 20.0:
            return NAN, NAN, MISSING  # too dark to see a black tracer
        threshold = 0.5 * floor
    min_len = 0.25 * diam
    max_len = 1.3 * diam if robust else 1.5 * diam
    gap_max = int(0.4 * diam)
    xc, sx = _scan_axis(frame, 0, rows, cx, cy, m11, m12, m22, threshold, literal, robust,
                        min_len, max_len, gap_max, diam)
    yc, sy = _scan_axis(frame, 1, cols, cx, cy, m11, m12, m22, threshold, literal, robust,
                        min_len, max_len, gap_max, diam)
    if sx == AMBIGUOUS or sy == AMBIGUOUS:
        return NAN, NAN, AMBIGUOUS
    if sx != FOUND or sy != FOUND:
        return NAN, NAN, MISSING
    return xc, yc, FOUND


def paper_status(frame, calibration, threshold: float | None = None, literal: bool = False,
                 robust: bool = True, margin_px: float = 2.0):
    """(x, y, status): the detector and its status code (FOUND, MISSING, AMBIGUOUS)."""
    check_frame(frame)
    if threshold is None:
        threshold = -1.0 if robust else PAPER_THRESHOLD
    rows, cols = lattice_lines(calibration.cx, calibration.cy, calibration.px_per_mm)
    cx, cy, m11, m12, m22 = interior(calibration, margin_px)
    return _paper_kernel(frame, cx, cy, m11, m12, m22, rows, cols, float(threshold),
                         bool(literal), bool(robust), 2.0 * calibration.sphere_radius_px)


def detect_paper(frame: np.ndarray, calibration, threshold: float | None = None,
                 literal: bool = False, robust: bool = True,
                 margin_px: float = 2.0) -> tuple[float, float]:
    """The paper's 10 x 10 scan-line detector (Fig. 3, Eq. 1).

    Parameters
    ----------
    frame : (H, W) uint8
    calibration : Calibration
        Dish centre and radius in px; lines sit at about the centre +-10
        ... +-90 px, an integer spacing of 20 px (scaled by px_per_mm / 2.14
        for other cameras) from one rounded origin (``lattice_lines``).
    threshold : float or None
        T, grey levels; a pixel is tracer where it is below T. None: half
        the median grey level of the lattice's pixels (robust), the paper's
        T = 100 (``robust=False``).
    literal : bool
        Eq. (1) read literally: x2, y2 are the first pixels back above T
        (bias +1/2 px in x, -1/2 px in y). Default: the boundary pixel.
    robust : bool
        Bridge highlight gaps, reject runs that are not tracer-sized, flag
        two blobs (see the module docstring). False: the paper's rule, with
        only a run longer than 1.5 diameters skipped (a frame too dark).
    margin_px : float
        The scan stays this far inside the dish's inner rim, so the black
        wall is never taken for the tracer.

    Returns
    -------
    (x, y) px, or (NaN, NaN) when no horizontal or no vertical line finds a
    run, or when the frame is ambiguous (``paper_status`` tells which).
    """
    x, y, _ = paper_status(frame, calibration, threshold, literal, robust, margin_px)
    return x, y


def detect_paper_plain(frame, calibration, threshold: float = 100.0, margin_px: float = 2.0):
    """The paper's rule as it stands (faithful boundary pixel, no checks)."""
    return detect_paper(frame, calibration, threshold, literal=False, robust=False,
                        margin_px=margin_px)


def detect_paper_literal(frame, calibration, threshold: float = 100.0, margin_px: float = 2.0):
    """Eq. (1) read literally (x2 one past the tracer), no checks."""
    return detect_paper(frame, calibration, threshold, literal=True, robust=False,
                        margin_px=margin_px)
