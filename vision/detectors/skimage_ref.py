"""Reference detector: scikit-image ``regionprops`` intensity-weighted centroid.

The darkness below the floor's median level (0 on the floor) weights each
pixel of the thresholded tracer-sized region; ``regionprops`` gives that
region's weighted centroid. An independent, conventional reference for the
scan-line detectors (it reads every pixel, so it is slow).
"""

from __future__ import annotations

import math

import numpy as np

from .common import AMBIGUOUS, FOUND, MISSING, NAN, check_frame, floor_level, interior_mask

__all__ = ["detect_skimage", "skimage_status"]


def skimage_status(frame, calibration, threshold: float | None = None, margin_px: float = 1.0,
                   grow_px: int = 2):
    """(x, y, status) of ``detect_skimage``."""
    from scipy import ndimage
    from skimage.measure import label, regionprops

    check_frame(frame)
    mask = interior_mask(frame.shape, calibration, float(margin_px)) > 0
    floor = floor_level(frame, mask.astype(np.uint8) * 255)
    if threshold is None:
        threshold = 0.5 * floor
    labels = label((frame < threshold) & mask, connectivity=2)
    area0 = math.pi * calibration.sphere_radius_px ** 2 * calibration.axis_ratio
    regions = [p for p in regionprops(labels) if 0.3 * area0 <= p.area <= 1.6 * area0]
    if not regions:
        return NAN, NAN, MISSING
    if len(regions) > 1:
        return NAN, NAN, AMBIGUOUS
    # The region grown by a few px takes in the rim pixels (partly covered,
    # above T); the darkness weights them by how much of them is tracer.
    region = labels == regions[0].label
    grown = ndimage.binary_dilation(region, iterations=int(grow_px)) & mask
    darkness = np.clip(floor - frame.astype(np.float64), 0.0, None)
    (p,) = regionprops(grown.astype(np.int32), intensity_image=darkness)
    y, x = p.centroid_weighted
    return float(x), float(y), FOUND


def detect_skimage(frame: np.ndarray, calibration, threshold: float | None = None,
                   margin_px: float = 1.0) -> tuple[float, float]:
    """Reference: regionprops weighted centroid of the tracer-sized dark region."""
    x, y, _ = skimage_status(frame, calibration, threshold, margin_px)
    return x, y
