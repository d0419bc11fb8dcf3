"""Reference detector: threshold, OpenCV connected components, binary centroid."""

from __future__ import annotations

import math

import numpy as np

from .common import AMBIGUOUS, FOUND, MISSING, NAN, check_frame, floor_level, interior_mask

__all__ = ["detect_opencv", "opencv_status"]


def opencv_status(frame, calibration, threshold: float | None = None, margin_px: float = 1.0):
    """(x, y, status) of ``detect_opencv``."""
    import cv2

    check_frame(frame)
    mask = interior_mask(frame.shape, calibration, float(margin_px))
    if threshold is None:
        threshold = 0.5 * floor_level(frame, mask)
    _, dark = cv2.threshold(frame, threshold - 0.5, 255, cv2.THRESH_BINARY_INV)
    dark = cv2.bitwise_and(dark, mask)
    n, _, stats, centroids = cv2.connectedComponentsWithStats(dark, connectivity=8)
    area0 = math.pi * calibration.sphere_radius_px ** 2 * calibration.axis_ratio
    sized = [k for k in range(1, n) if 0.3 * area0 <= stats[k, cv2.CC_STAT_AREA] <= 1.6 * area0]
    if not sized:
        return NAN, NAN, MISSING
    if len(sized) > 1:
        return NAN, NAN, AMBIGUOUS
    k = sized[0]
    return float(centroids[k, 0]), float(centroids[k, 1]), FOUND


def detect_opencv(frame: np.ndarray, calibration, threshold: float | None = None,
                  margin_px: float = 1.0) -> tuple[float, float]:
    """Reference: centroid of the thresholded dark component (OpenCV).

    The frame is thresholded at T (None = half the median of the dish
    interior), masked to the dish interior, labelled with
    ``cv2.connectedComponentsWithStats``; a component of area 0.3 .. 1.6
    pi r^2 is the tracer, its binary centroid the answer. None is a missing
    tracer, two an ambiguous frame (NaN either way).
    """
    x, y, _ = opencv_status(frame, calibration, threshold, margin_px)
    return x, y
