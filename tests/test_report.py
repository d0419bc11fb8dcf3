"""The report's per-claim failure paragraphs name a cause and the figure that shows it."""
import pandas as pd

from replicate.claims import DISAGREES, Claim
from replicate.report import failure_paragraph
from sim import Scene


def claim(cid, found):
    return Claim(cid, "claim", "source", "paper", 0.0, 0.0, "", DISAGREES, found)


def test_c4_off_only_at_n1_blames_the_bistable_single_sphere():
    c = claim("C4", "f_com … ; off for N = 1; N = 1 locked on the circle at f_d for 30 % of the record")
    table = pd.DataFrame({"N": [1.0, 10.0], "com_loop_radius_m": [5e-3, 4e-3]})
    cause, text, fig = failure_paragraph(c, table, Scene())
    assert cause == "model" and fig == "single_sphere" and "30 %" in text


def test_c4_off_where_the_loop_is_microns_blames_the_estimator():
    c = claim("C4", "f_com … ; off for N = 78")
    table = pd.DataFrame({"N": [10.0, 78.0], "com_loop_radius_m": [4e-3, 5e-6]})
    cause, text, fig = failure_paragraph(c, table, Scene())
    assert cause == "estimator" and fig == "com_loop" and "0.01 mm" in text


def test_every_claim_gets_a_cause_and_a_figure():
    for i in range(1, 10):
        cause, text, fig = failure_paragraph(claim(f"C{i}", "found"), pd.DataFrame({"N": [1.0]}),
                                             Scene())
        assert cause in ("model", "estimator", "paper's wording") and text and fig


def test_c7_late_inner_rings_that_show_as_peaks_blame_the_wording():
    ns = [40.0, 50.0, 57.0, 60.0, 66.0, 75.0, 78.0]
    # ring 1 sharp from 50; ring 2 dips below half its peak only from 75, to 0.9 of it from 57
    table = pd.DataFrame({"N": ns, "ring1_ratio": [0.7, 0.3, 0.2, 0.2, 0.1, 0.1, 0.1],
                          "ring2_ratio": [float("nan"), float("nan"), 0.85, 0.7, 0.6, 0.4, 0.3]})
    cause, text, fig = failure_paragraph(claim("C7", "found"), table, Scene())
    assert cause == "paper's wording" and "ring 2 at N = 75" in text and fig == "rings"
    table.loc[table["N"] < 75, "ring2_ratio"] = 0.95   # hardly a dip before 75
    cause, text, fig = failure_paragraph(claim("C7", "found"), table, Scene())
    assert cause == "model"
