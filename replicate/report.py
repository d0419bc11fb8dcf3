"""The report of a sweep: ``DIR/report/index.html`` and its figures and tables.

``index.html`` is self-contained (figures embedded as base64 PNG, no
scripts, no external links) and opens offline. Beside it:

* ``figures/fig5_trajectories…fig10_kinetic_energy, cost`` as PNG and PDF
  (Figs. 5–10 from :mod:`analysis.figures`);
* ``tables/results.{csv,parquet}`` (one row per N, seeds averaged),
  ``tables/results_by_seed.{csv,parquet}`` (one row per N and seed, every
  column of the pipeline's record), ``tables/claims.{csv,parquet}``,
  ``tables/cost.{csv,parquet}`` (wall time per N, µs per step, frames tracked
  per second).
"""
from __future__ import annotations

import base64
import html
import io
import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["write_report", "build_figures"]

_PX_PER_MM = 2.14
_SHAPE = (256, 256)
_CENTRE = ((_SHAPE[1] - 1) / 2.0, (_SHAPE[0] - 1) / 2.0)
_PAPER_WINDOWS = {1: 6.0, 10: 20.0, 45: 14.0, 63: 8.0}


def _hist(counts):
    from analysis.observables import PositionHistogram

    counts = np.asarray(counts)
    n = int(counts.sum())
    P = counts / n if n else np.full(counts.shape, np.nan)
    return PositionHistogram(P, counts, n, 0, _PX_PER_MM, _CENTRE)


def _figure_ns(available):
    """The sweep's N nearest to the paper's 1, 10, 45, 63, with the paper's windows."""
    avail = sorted(available)
    chosen = {}
    for n, w in _PAPER_WINDOWS.items():
        near = min(avail, key=lambda a: (abs(a - n), a))
        chosen.setdefault(near, w)
    return chosen


def build_figures(table: pd.DataFrame, data: dict, seed: int, by_seed: pd.DataFrame) -> dict:
    """{name: matplotlib Figure} for Figs. 5–10 and the cost plot."""
    from matplotlib.figure import Figure

    from analysis import figures as F
    from analysis import radial_profile

    figs = {}
    pts = {n: v for (n, s), v in data.items() if s == seed}
    if pts:
        windows = _figure_ns(pts)
        cam, sim_paths, cam_P, sim_P = {}, {}, {}, {}
        for n in windows:
            meta, a = pts[n]
            t = a["t"]
            cam[n] = pd.DataFrame({"t_s": t, "x_mm": a["track_xy_mm"][:, 0],
                                   "y_mm": a["track_xy_mm"][:, 1],
                                   "found": np.isfinite(a["track_xy_mm"][:, 0])})
            sim_paths[n] = (t, a["tracer_true_xy"])
            cam_P[n] = _hist(a["P_cam_counts"])
            sim_P[n] = _hist(a["P_sim_counts"])
        figs["fig5_trajectories"] = F.fig5_trajectories(cam, sim_paths, windows_s=windows)
        figs["fig6_probability"] = F.fig6_probability(cam_P, sim_P, n_values=tuple(windows))
        cam_G = {n: radial_profile(_hist(a["P_cam_counts"])) for n, (m, a) in pts.items()}
        sim_G = {n: radial_profile(_hist(a["P_sim_counts"])) for n, (m, a) in pts.items()}
        figs["fig7_radial_distribution"] = F.fig7_radial_distribution(cam_G, sim_G)
    if len(table):
        for name, fn, kw in (("fig8_fcc", F.fig8_fcc, {"sign_change": "fit"}),
                             ("fig9_frequencies", F.fig9_frequencies, {}),
                             ("fig10_kinetic_energy", F.fig10_kinetic_energy, {})):
            try:
                figs[name] = fn(table, **kw)
            except ValueError:  # too few N for the fits: draw without them
                kw = {k: None for k in kw}
                if name == "fig10_kinetic_energy":
                    kw = {"boundaries": None}
                figs[name] = fn(table, **kw)
    if len(by_seed):
        fig = Figure(figsize=(9, 3.2), constrained_layout=True)
        ax1, ax2, ax3 = fig.subplots(1, 3)
        ax1.plot(by_seed["N"], by_seed["wall_total_s"], "o", ms=3)
        ax1.set(xlabel="N", ylabel="wall time per run (s)")
        ax2.plot(by_seed["N"], by_seed["us_per_step"], "o", ms=3)
        ax2.set(xlabel="N", ylabel="µs per time step")
        ax3.plot(by_seed["N"], by_seed["frames_per_s"], "o", ms=3)
        ax3.set(xlabel="N", ylabel="frames rendered+tracked per s")
        figs["cost"] = fig
    return figs


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def _write_table(df: pd.DataFrame, folder: Path, name: str):
    from replicate.sweep import write_atomic

    write_atomic(folder / f"{name}.csv", df.to_csv(index=False).encode())
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    write_atomic(folder / f"{name}.parquet", buf.getvalue())


_VERDICT_STYLE = {"agrees": "#d8f0d8", "does not agree": "#f6d3d3", "not tested": "#eeeeee"}


def _html_table(df: pd.DataFrame, fmt=None) -> str:
    fmt = fmt or {}
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    rows = []
    for _, r in df.iterrows():
        cells = []
        for c in df.columns:
            v = r[c]
            if c in fmt and isinstance(v, (float, int, np.floating)):
                s = fmt[c](v) if np.isfinite(v) else "–"
            elif isinstance(v, (float, np.floating)):
                s = "–" if not np.isfinite(v) else f"{v:.4g}"
            else:
                s = html.escape(str(v))
            style = ""
            if c == "verdict":
                style = f' style="background:{_VERDICT_STYLE.get(str(v), "#fff")}"'
            cells.append(f"<td{style}>{s}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(rows)}</table>"


_CSS = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;font-size:0.85em;margin:0.5em 0 1.5em}
td,th{border:1px solid #bbb;padding:3px 6px;vertical-align:top}th{background:#f0f0f0}
img{max-width:100%}code{background:#f4f4f4;padding:0 3px}.small{font-size:0.85em;color:#555}"""


def write_report(out, spec, outcome=None, *, paper_values=None) -> Path:
    """Write ``out/report/`` from the sweep's finished points; return the index path.

    Parameters
    ----------
    out : path
        The sweep's folder.
    spec : replicate.sweep.SweepSpec
    outcome : replicate.sweep.SweepOutcome, optional
        For the failures and the sweep's wall time.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)

    from replicate.claims import aggregate, check_claims, claims_table
    from replicate.sweep import COST_COLUMNS, load_results, write_atomic

    out = Path(out)
    rep = out / "report"
    (rep / "figures").mkdir(parents=True, exist_ok=True)
    (rep / "tables").mkdir(parents=True, exist_ok=True)
    by_seed, data = load_results(out, spec)
    table = aggregate(by_seed)
    base = spec.base()
    claims = check_claims(table, base, paper_values)
    ctab = claims_table(claims)

    cost_cols = ["N", "seed", "n_steps", "wall_sim_s", "us_per_step", "frames_tracked",
                 "wall_track_s", "frames_per_s", "wall_analysis_s", "wall_total_s"]
    cost = by_seed[[c for c in cost_cols if c in by_seed]] if len(by_seed) else pd.DataFrame()
    _write_table(by_seed, rep / "tables", "results_by_seed")
    _write_table(table, rep / "tables", "results")
    _write_table(ctab, rep / "tables", "claims")
    _write_table(cost, rep / "tables", "cost")

    figs = build_figures(table, data, spec.seeds[0], by_seed)
    pngs = {}
    for name, fig in figs.items():
        pngs[name] = _png(fig)
        write_atomic(rep / "figures" / f"{name}.png", pngs[name])
        pdf = io.BytesIO()
        fig.savefig(pdf, format="pdf")
        write_atomic(rep / "figures" / f"{name}.pdf", pdf.getvalue())

    # ---- the page
    r = base.run
    planned = len(spec.ns) * len(spec.seeds)
    failed = dict(outcome.failed) if outcome else {}
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>Replication of "
             f"Scherer et al. PRE 61 (2000)</title><style>{_CSS}</style></head><body>",
             "<h1>Swirling granular solidlike clusters: replication report</h1>",
             "<p>Scherer, Kötter, Markus, Goles, Rehberg, Phys. Rev. E 61 (2000). "
             "Simulation side: our 3-D soft-sphere DEM; experiment side: a synthetic camera "
             "filming the simulation (tracer black, the others white) and the tracker.</p>",
             "<h2>Run</h2><ul>",
             f"<li>N: {', '.join(map(str, spec.ns))}; seeds {list(spec.seeds)}; protocol "
             f"<code>{spec.protocol}</code></li>",
             f"<li>relax {r.relax:g} s, record {r.record:g} s sampled every "
             f"{r.sample_interval * 1e3:g} ms; integrator {r.integrator}, dt = {r.dt:g} s; "
             f"normal force <code>{base.contact.normal_force}</code>, shear "
             f"<code>{base.contact.shear_treatment}</code></li>",
             f"<li>camera: 256×256 px, 2.14 px/mm, motion blur {spec.options.motion_blur}, "
             f"noise σ = {spec.options.noise_sigma:g} grey levels; detector "
             f"<code>{spec.options.detector}</code>. Tracer: the sphere farthest from the dish "
             "centre in the first recorded sample (the paper's tracer starts at the cluster's "
             "wall).</li>",
             f"<li>points finished: {len(by_seed)} of {planned}"
             + (f"; <b>failed: {len(failed)}</b>" if failed else "") + "</li>",
             f"<li>report written {time.strftime('%Y-%m-%d %H:%M:%S')}</li></ul>"]
    if failed:
        parts.append("<h3>Failures</h3><ul>" + "".join(
            f"<li>{html.escape(k)}: {html.escape(v['error'])}</li>" for k, v in sorted(failed.items()))
            + "</ul>")
    counts = ctab["verdict"].value_counts().to_dict() if len(ctab) else {}
    parts.append("<h2>Claims</h2><p>" + ", ".join(f"{v} {k}" for k, v in counts.items())
                 + ". Tolerances are our readings of the paper's words, fixed in "
                 "<code>data/paper_values.toml</code> before the runs.</p>")
    show = ctab[["id", "claim", "paper", "measured", "uncertainty", "unit", "verdict", "found",
                 "source"]]
    parts.append(_html_table(show))

    parts.append("<h2>Figures</h2>")
    captions = {
        "fig5_trajectories": "Fig. 5: tracer paths, camera (a) and true (b), over the paper's windows",
        "fig6_probability": "Fig. 6: P(r, N), tracer (camera) and all spheres (simulation)",
        "fig7_radial_distribution": "Fig. 7: ln G(r, N)",
        "fig8_fcc": "Fig. 8: f_cc vs N, camera (tracer) and simulation (ensemble)",
        "fig9_frequencies": "Fig. 9: f_cc, f_cm and f_hyp vs N",
        "fig10_kinetic_energy": "Fig. 10: E_kin vs N, camera and simulation, phase boundaries",
        "cost": "Cost of the run (this machine)",
    }
    for name, png in pngs.items():
        b64 = base64.b64encode(png).decode()
        parts.append(f"<h3>{html.escape(captions.get(name, name))}</h3>"
                     f"<img alt='{name}' src='data:image/png;base64,{b64}'>"
                     f"<p class='small'>figures/{name}.png, figures/{name}.pdf</p>")

    parts.append("<h2>Results per N</h2>")
    cols = [c for c in ["N", "n_seeds", "fcc", "fcc_err", "fcc_tracer", "fcc_tracer_err", "fcm",
                        "fcm_err", "fcom", "fcom_err", "fhyp_cub", "fhyp_rlp", "ekin", "ekin_err",
                        "ekin_tracer", "ekin_tracer_err", "r95_m", "n_rings", "ring_contrast",
                        "sigma_track_m"] if c in table]
    if len(table):
        parts.append(_html_table(table[cols]))
    parts.append("<p class='small'>Hz, J, m; errors one block-averaged standard error "
                 "(and the scatter between seeds when there are several). All columns: "
                 "tables/results.csv; per seed with notes: tables/results_by_seed.csv.</p>")

    parts.append("<h2>Cost</h2>")
    if len(cost):
        tot = float(by_seed["wall_total_s"].sum())
        parts.append(f"<p>Sum of per-point wall times {tot:.1f} s"
                     + (f"; sweep wall time this session {outcome.wall_s:.1f} s "
                        f"({len(outcome.computed)} computed, {len(outcome.reused)} reused)"
                        if outcome else "") + ".</p>")
        parts.append(_html_table(cost))
    from replicate.study.render import find_study, study_section_html
    study = find_study(out)
    if study is not None:  # the accuracy-vs-cost study (replicate bench study), if it exists
        parts.append(study_section_html(study))
    parts.append("</body></html>")
    index = rep / "index.html"
    write_atomic(index, "\n".join(parts).encode())
    return index
