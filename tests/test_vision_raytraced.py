"""Deep shadows, on frames of a third renderer (``tools/raytrace_dish.py``: ray-cast
spheres under one lamp at 55 degrees, whose cast shadows lie at a third of the floor's
level), which shares no code with ``vision.camera`` or ``vision.corpus``. Truth: the
renderer's exact image of the tracer's equator."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from vision import calibrate
from vision.detectors.improved import improved_status

TOOL = Path(__file__).resolve().parents[1] / "tools" / "raytrace_dish.py"


@pytest.fixture(scope="module")
def lamp():
    spec = importlib.util.spec_from_file_location("raytrace_dish", TOOL)
    module = importlib.util.module_from_spec(spec)
    sys.modules["raytrace_dish"] = module
    spec.loader.exec_module(module)
    rig = module.RIGS["lamp"]
    shots = module.scenes(rig, 3, np.random.default_rng(0))

    def frame(k, tracer=True):
        sub, index, _ = shots[k]
        img = module.render(rig, sub[1], index if tracer else -1)
        img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.6)
        truth = module.equator_centre(rig, sub[1][index])
        return np.clip(np.rint(img), 0, 255).astype(np.uint8), truth

    frame.module = module
    frame.rig = rig
    return frame


def test_the_dish_ring_is_found_behind_the_walls_deep_shadow(lamp):
    # The 8 mm wall's shadow lies along the lit side of the floor at a third of its
    # level, darker than half-way to the ring: its edge was taken for the rim, the centre
    # 6 px off with a false ellipse (axis ratio 0.96), sigma 0.16 px. Exact: the image of
    # the floor's edge (rho = R, z = 0). Measured now: (-0.08, +0.03) px.
    import dataclasses

    module, rig = lamp.module, lamp.rig
    img = module.render(rig, np.zeros((0, 3)), -1)
    frame = np.clip(np.rint(cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.6)), 0,
                    255).astype(np.uint8)
    cal = calibrate(frame)
    rim = module.equator_centre(dataclasses.replace(rig, sphere_radius_mm=rig.dish_radius_mm),
                                np.zeros(3))
    assert abs(cal.cx - rim[0]) < 2 * cal.sigma_cx_px and abs(cal.cy - rim[1]) < 2 * cal.sigma_cy_px
    assert abs(cal.cx - rim[0]) < 0.3 and abs(cal.cy - rim[1]) < 0.3
    assert cal.axis_ratio > 0.995


@pytest.mark.parametrize("k", [0, 2])
def test_a_deep_shadow_is_not_taken_into_the_tracer(lamp, k):
    # At half the floor's level the tracer's own shadow (and a touching sphere's) is
    # dark too: frame 0 was found 4.9 px towards its shadow, frame 2 (the tracer
    # touching a white sphere) reported a white sphere's shadow 137 px away. Measured
    # now: 0.06 and 0.18 px.
    frame, truth = lamp(k)
    x, y, status = improved_status(frame, calibrate(frame))
    assert status == 0, status
    assert np.hypot(x - truth[0], y - truth[1]) < 0.4


def test_a_shadow_alone_is_no_tracer(lamp):
    # the scene of frame 2 with the tracer white: only white spheres' shadows are
    # dark; they were reported as the tracer (found, 85 px from anything black)
    frame, _ = lamp(2, tracer=False)
    x, y, status = improved_status(frame, calibrate(frame))
    assert status == 1 and np.isnan(x), (x, y, status)
