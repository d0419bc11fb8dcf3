"""The accuracy-vs-cost study runs on a tiny configuration and writes its outputs.

No timing is asserted (speed lives in ``replicate bench study``); the one
physical check is the study's own independent reference: the DOP853
restitution coefficient of Eq. (2) against the value MODEL.md derives
(e = 0.683 clipped, 0.672 literal, at 0.1 m/s).
"""
from __future__ import annotations

import json

import pandas as pd
import pytest


def test_dop853_reference_matches_the_model():
    from replicate.study.reference import restitution_dop853

    mass = 4.0 / 3.0 * 3.141592653589793 * 0.005**3 * 2500.0
    assert restitution_dop853(0.1, mass, 1.0e5, 30.0, clipped=True) == pytest.approx(0.683, abs=1e-3)
    assert restitution_dop853(0.1, mass, 1.0e5, 30.0, clipped=False) == pytest.approx(0.672, abs=1e-3)
    assert restitution_dop853(0.1, mass, 1.0e5, 0.0) == pytest.approx(1.0, abs=1e-8)


def test_tiny_study_writes_its_outputs_and_resumes(tmp_path):
    import dataclasses

    from replicate.study import TINY, run_study, study_section_html, write_outputs

    cfg = dataclasses.replace(TINY, protocol_workers=())   # no Dask cluster in a unit test
    out = tmp_path / "study"
    frames = run_study(cfg, out, progress=False)
    for part in ("p1_restitution", "p1_energy", "p1_cost", "p1_obs", "p2_cost", "p2_obs",
                 "p3_scale", "p4_camera", "p4_e2e"):
        assert (out / f"{part}.csv").is_file(), part
        assert len(frames[part]) > 0, part
    rest = frames["p1_restitution"]
    assert (rest.e_err.abs() < 0.01).all()        # the kernel's e against DOP853
    s = write_outputs(cfg, out, docs=tmp_path / "docs")
    meta = json.loads((out / "meta.json").read_text())
    assert {"machine", "commit", "date"} <= set(meta)
    for fig in ("pareto", "order", "effects", "scale", "camera"):
        png = tmp_path / "docs" / "study" / f"{fig}.png"
        assert png.is_file() and png.stat().st_size < 200_000, fig
    text = (tmp_path / "docs" / "STUDY.md").read_text()
    assert text.splitlines()[2].startswith("**Which settings to pick.**")
    assert "study/pareto.png" in text
    assert "<h2 id='study'>" in study_section_html(out)
    assert s["answer"]["sentence"]
    # a rerun finds every unit done and computes nothing
    before = {p: pd.read_csv(out / f"{p}.csv") for p in ("p1_obs", "p3_scale")}
    run_study(cfg, out, progress=False)
    for p, df in before.items():
        pd.testing.assert_frame_equal(pd.read_csv(out / f"{p}.csv"), df)
