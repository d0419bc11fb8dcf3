"""The improved detector next to a shadow on the floor, against the exact centre.

Frames drawn here in closed form, independently of both renderers: a dark disc
(area-sampled, 8 x 8 samples a pixel) on a floor that a shadow darkens by 30 %
on the disc's left half, out to ``shadow_px`` beyond the rim (an erfc edge of
1 px), then a Gaussian blur (scipy). A sphere under a high light casts such a
shadow that hugs its rim (the corpus' held-out high-light setup).
"""

import numpy as np
from scipy import ndimage, special

from vision.calibrate import Calibration
from vision.detectors.improved import detect_improved

N_PX = 120
# a dish much larger than the frame: every pixel is inside it
CAL = Calibration(60.0, 60.0, 2.0, 200.0, 6.0, 100.0, "closed form", axis_ratio=1.0,
                  ellipse_angle_rad=0.0, frame_shape=(N_PX, N_PX))


def _frame(cx, cy, r, shadow_px, sigma, s=8):
    off = (np.arange(s) + 0.5) / s - 0.5
    v, u = np.mgrid[0:N_PX, 0:N_PX].astype(float)
    acc = np.zeros((N_PX, N_PX))
    for dv in off:
        for du in off:
            x, y = u + du - cx, v + dv - cy
            rho = np.hypot(x, y)
            shade = 0.5 * special.erfc((rho - r - shadow_px) / 1.0) * (x < 0)
            acc += np.where(rho < r, 10.0, 200.0 * (1.0 - 0.3 * shade))
    img = ndimage.gaussian_filter(acc / (s * s), sigma, mode="nearest")
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _rms(shadow_px, sigma):
    err = []
    for k in range(6):
        cx, cy = 60.0 + 0.17 * k, 58.3 + 0.23 * k
        x, y = detect_improved(_frame(cx, cy, 12.0, shadow_px, sigma), CAL)
        err.append((x - cx, y - cy))
    return float(np.sqrt((np.array(err) ** 2).sum(1).mean()))


def test_floor_read_clear_of_a_shadow_that_begins_beyond_the_blur():
    """The shadow's edge 4 px beyond the rim (its 1 px erfc: darker from about 2.5 px),
    blur sigma 0.6 px: the floor is read at the nearest pixel 2 sigma beyond the edge's
    crossing, clear of the shadow (measured 0.015 px RMS over 6 sub-pixel positions;
    0.032 when read m + 1 px beyond the last dark pixel whatever the crossing)."""
    assert _rms(4.0, 0.6) < 0.022


def test_no_shadow_no_error():
    """The same frames without the shadow (measured 0.008 px: the reference the shadow's
    0.015 is to be read against)."""
    assert _rms(-50.0, 0.6) < 0.015
