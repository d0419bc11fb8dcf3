"""Figures build from the documented inputs, carry units, and mark what they claim."""
import io
import math

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from analysis.figures import (PAPER_WINDOWS_S, fig5_trajectories, fig6_probability,
                              fig7_radial_distribution, fig8_fcc, fig9_frequencies,
                              fig10_kinetic_energy)
from analysis.observables import position_histogram, radial_profile
from analysis.results import phase_boundaries


def saved(fig):
    assert isinstance(fig, Figure)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=50)
    assert buf.tell() > 1000
    return fig


def labels(fig):
    return [ax.get_xlabel() for ax in fig.axes] + [ax.get_ylabel() for ax in fig.axes]


def circle_path(t, r, w):
    return np.stack([r * np.cos(w * t), r * np.sin(w * t)], axis=1)


def table():
    rng = np.random.default_rng(0)
    n = np.arange(1, 79, dtype=float)
    ek = np.where(n < 33, 2e-6, 2e-6 + 4e-8 * (n - 33))
    ek = np.where(n > 60, ek[59] - 3e-8 * (n - 60), ek) + rng.normal(0, 4e-8, n.size)
    fcc = 0.4 - 0.012 * n + rng.normal(0, 0.01, n.size)
    return pd.DataFrame({"N": n, "fcc": fcc, "fcc_err": 0.01, "fcm": 0.3 * fcc, "fcm_err": 0.01,
                         "fcc_tracer": fcc + 0.02, "fcc_tracer_err": 0.03,
                         "ekin": ek, "ekin_err": 4e-8, "ekin_tracer": ek * 1.1,
                         "ekin_tracer_err": 8e-8})


def test_fig5_windows_start_cross_and_units():
    t = np.arange(0, 30, 0.02)
    sim = {n: (t, circle_path(t, 0.01 + 0.0005 * n, 2.0)) for n in PAPER_WINDOWS_S}
    cam = {}
    for n in PAPER_WINDOWS_S:
        xy = circle_path(t, 0.01, 2.0) * 1e3
        found = np.ones(t.size, bool)
        found[10:20] = False
        cam[n] = pd.DataFrame({"t_s": t, "x_mm": xy[:, 0], "y_mm": xy[:, 1], "found": found})
    fig = saved(fig5_trajectories(cam, sim))
    assert len(fig.axes) == 8
    assert "x (mm)" in labels(fig) and any("y (mm)" in s for s in labels(fig))
    # the N = 10 simulation panel shows exactly its 20 s window at 20 ms: 1001 samples
    ax = fig.axes[4 + 1]
    n_pts = max(len(l.get_xdata()) for l in ax.lines)
    assert n_pts == int(round(20 / 0.02)) + 1
    with pytest.raises(ValueError, match="path"):
        fig5_trajectories({1: np.zeros((3, 2))})


def test_fig6_and_fig7_from_histograms():
    rng = np.random.default_rng(1)
    hists, profs = {}, {}
    for n in (1, 10, 45, 63):
        xy = rng.normal(0, 0.002 * (1 + n / 10), (20000, 2))
        hists[n] = position_histogram(xy)
        profs[n] = radial_profile(hists[n])
    saved(fig6_probability(hists, hists))
    fig = saved(fig7_radial_distribution(profs, profs))
    assert "r (mm)" in labels(fig) and "N" in labels(fig)
    img = fig.axes[0].images[0].get_array()
    # rows N = 2..9 have no data: set to 0 (white)
    assert img.shape[0] == 63 and np.all(np.asarray(img)[1:9] == 0)
    long = pd.DataFrame([{"N": n, "r_m": r, "G": g} for n, p in profs.items()
                         for r, g in zip(p.r_m, p.G)])
    saved(fig7_radial_distribution(long))


def test_fig8_to_fig10_from_results_table():
    df = table()
    fig = saved(fig8_fcc(df, sign_change=33.3))
    assert "(Hz)" in fig.axes[0].get_ylabel() and "N" in fig.axes[0].get_xlabel()
    fig = saved(fig8_fcc(df, sign_change="fit"))
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(s.startswith("sign change N = 3") for s in legend)  # truth: 0.4/0.012 = 33.3
    fig = saved(fig9_frequencies(df))
    assert "(Hz)" in fig.axes[0].get_ylabel()
    fig = saved(fig10_kinetic_energy(df))
    assert "µJ" in fig.axes[0].get_ylabel()
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert sum("boundary" in s for s in legend) == 2
    pb = phase_boundaries(df)
    fig = saved(fig10_kinetic_energy(df, boundaries=pb, camera_boundaries=[(40.0, 2.0)]))
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert sum("boundary" in s for s in legend) == 3
    # a simulation-only table still plots; the camera series is left out
    sim_only = df.drop(columns=["fcc_tracer", "fcc_tracer_err", "ekin_tracer", "ekin_tracer_err"])
    saved(fig8_fcc(sim_only))
    saved(fig10_kinetic_energy(sim_only, boundaries=None))
    with pytest.raises(ValueError, match="lacks column 'N'"):
        fig8_fcc(df.drop(columns="N"))


def test_claims_figures_build_with_units():
    from analysis.figures import fig_com_loop, fig_per_sphere_fcc, fig_rings, fig_single_sphere

    rng = np.random.default_rng(2)
    per = {n: (rng.uniform(0, 0.045, n), rng.normal(0, 0.05, n), 0) for n in (4, 45)}
    fig = saved(fig_per_sphere_fcc(per))
    assert "mean radius (mm)" in labels(fig) and "per-sphere $f_{cc}$ (Hz)" in labels(fig)
    with pytest.raises(ValueError, match="empty"):
        fig_per_sphere_fcc({})
    n = np.array([10.0, 40.0, 60.0, 78.0])
    df = pd.DataFrame({"N": n, "fcom": [1.5, 1.4, 0.9, 0.3], "fcom_err": 0.01,
                       "fcom_loop": 1.5, "fcom_loop_err": 0.005,
                       "com_loop_radius_m": [5e-3, 3e-3, 1e-3, 4e-4], "com_offset_m": 3e-4,
                       "ring1_ratio": [0.8, 0.4, 0.2, 0.1], "ring1_r_m": 0.0446,
                       "ring2_ratio": [np.nan, 0.7, 0.4, 0.2], "ring2_r_m": 0.036,
                       "path_loop_fraction": [1.0, 0.9, 0.8, 0.6],
                       "path_curvature_changes": [0.0, 2.0, 8.0, 17.0]})
    fig = saved(fig_com_loop(df))
    assert "centre-of-mass orbit (Hz)" in labels(fig)
    fig = saved(fig_rings(df, formation_n=[40.0, 60.0]))
    assert "trough / peak (ring from the wall)" in labels(fig)
    t = np.arange(0, 20, 0.02)
    fig = saved(fig_single_sphere(t, circle_path(t, 6.8e-3, 2 * math.pi * 1.5),
                                  np.ones(29, bool), circle_radius=6.8e-3))
    assert "|r| (mm)" in labels(fig)
