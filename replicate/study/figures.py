"""The study's figures: small PNGs, each stamped with machine, commit and date."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from replicate.study.store import stamp_text

__all__ = ["FIGURES", "make_figures"]

DPI = 80
_MARK = {"gear6": "o", "verlet": "s"}
_COLOUR = {"impulse": "tab:blue", "implicit": "tab:orange", "explicit": "tab:green"}


def _stamp(fig, stamp: dict) -> None:
    fig.text(0.005, 0.005, stamp_text(stamp), fontsize=5.5, color="0.4", ha="left", va="bottom")


def _lo(v, e):
    """Error bar that stays positive on a log axis: (lower, upper)."""
    e = np.nan_to_num(np.asarray(e, float))
    return np.vstack([np.minimum(e, 0.9 * np.asarray(v, float)), e])


def _front(ax, x, y) -> None:
    """Draw the Pareto front (no point both cheaper and more accurate) of the points."""
    pts = sorted((a, b) for a, b in zip(x, y) if np.isfinite(a) and np.isfinite(b) and b > 0)
    front, best = [], math.inf
    for a, b in pts:
        if b < best:
            front.append((a, b))
            best = b
    if len(front) > 1:
        ax.step(*zip(*front), where="post", color="0.5", lw=0.8, zorder=0, label="Pareto front")


def pareto(s: dict, cfg, stamp: dict):
    from matplotlib.figure import Figure

    cost = s["cost"]
    n_cost = max(cfg.obs_ns)
    c = cost[cost.n == n_cost] if len(cost) else cost
    fig = Figure(figsize=(8.5, 6.2))
    axes = fig.subplots(2, 2).ravel()
    panels = [("restitution error at 0.1 m/s", "err_0p1"), ("restitution error at 1 m/s", "err_1"),
              ("energy drift (dissipation-free)", "drift"), ("worst |z| of f_cc, E_kin vs reference (dashed: pass)", "z")]
    for ax, (title, what) in zip(axes, panels):
        xs, ys = [], []
        for _, r in c.iterrows():
            if what.startswith("err"):
                t = s["restitution"]
                m = t[(t.integrator == r.integrator) & np.isclose(t.dt, r["dt"])]
                y = abs(float(m[what].iloc[0])) if len(m) else math.nan
            elif what == "drift":
                t = s["energy"]
                m = t[(t.integrator == r.integrator) & np.isclose(t.dt, r["dt"])]
                y = float(m.drift_max.iloc[0]) if len(m) else math.nan
                if r.treatment != "impulse":
                    continue   # no shear in this run: one point per integrator and dt
            else:
                t = s["cases"]
                m = t[(t.integrator == r.integrator) & (t.treatment == r.treatment)
                      & np.isclose(t.dt, r["dt"])] if len(t) else t
                y = float(m.max_abs_z.iloc[0]) if len(m) else math.nan
            if not np.isfinite(y):
                continue
            ax.errorbar(r.us_per_sim_s, max(y, 1e-16), xerr=_lo([r.us_per_sim_s], [r.us_per_sim_s_sd]), fmt=_MARK[r.integrator],
                        color=_COLOUR.get(r.treatment, "k"), ms=5, mfc="none" if r.integrator ==
                        "verlet" else None, lw=0.6)
            if r.treatment == "impulse" or what == "z":
                ax.annotate(f"{r['dt'] * 1e6:g}", (r.us_per_sim_s, max(y, 1e-16)), fontsize=5.5,
                            xytext=(2, 2), textcoords="offset points")
            xs.append(r.us_per_sim_s)
            ys.append(max(y, 1e-16))
        _front(ax, xs, ys)
        ax.set_xscale("log")
        from matplotlib.ticker import NullFormatter

        ax.xaxis.set_minor_formatter(NullFormatter())
        if what != "z":
            ax.set_yscale("log")
        else:
            from replicate.study.summary import z_pass

            ax.axhline(z_pass(cfg), color="r", lw=0.7, ls="--")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(f"wall µs per simulated second, N = {n_cost}", fontsize=8)
        ax.tick_params(labelsize=7)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], marker=m, ls="", color="k", mfc="none" if k == "verlet" else "k",
                      label=k) for k, m in _MARK.items()]
    handles += [Line2D([], [], marker="o", ls="", color=v, label=k) for k, v in _COLOUR.items()]
    handles += [Line2D([], [], color="0.5", label="Pareto front")]
    axes[0].legend(handles=handles, fontsize=6.5)
    fig.suptitle("Integrator × dt (labels: dt in µs): accuracy against cost", fontsize=10)
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    _stamp(fig, stamp)
    return fig


def order(s: dict, cfg, stamp: dict):
    from matplotlib.figure import Figure

    t = s["restitution"]
    fig = Figure(figsize=(5.2, 3.4))
    ax = fig.subplots()
    for integ, g in t.groupby("integrator"):
        for tag, ls in (("0p1", "-"), ("1", "--")):
            ax.loglog(g.dt * 1e6, g[f"err_{tag}"].abs(), marker=_MARK[integ], ls=ls, ms=4,
                      label=f"{integ}, {tag.replace('p', '.')} m/s (slope "
                            f"{s['order' if tag == '1' else 'order_0p1'].get(integ, math.nan):.1f})")
    ax.set_xlabel("dt (µs)", fontsize=8)
    ax.set_ylabel("|e − e_DOP853|", fontsize=8)
    ax.set_title("Restitution error vs dt: the order a non-smooth contact allows", fontsize=9)
    ax.legend(fontsize=6.5)
    ax.tick_params(labelsize=7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _stamp(fig, stamp)
    return fig


def effects(s: dict, cfg, stamp: dict):
    from matplotlib.figure import Figure

    t = s["effect_cost"]
    ns = sorted(t.n.unique())
    fig = Figure(figsize=(6.5, 3.4))
    ax = fig.subplots()
    labels = [e for e in dict.fromkeys(t.effect) if e != "all effects"]
    width = 0.8 / max(len(ns), 1)
    for k, n in enumerate(ns):
        g = t[t.n == n].set_index("effect").reindex(labels)
        ax.barh(np.arange(len(labels)) + k * width, g.saving_pct, height=width,
                xerr=100 * g.saving_sd / t[(t.n == n) & (t.effect == "all effects")].us_per_step.iloc[0],
                label=f"N = {n}", error_kw=dict(lw=0.6))
    ax.set_yticks(np.arange(len(labels)) + width * (len(ns) - 1) / 2, labels, fontsize=7)
    ax.invert_yaxis()
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlabel("saving per step with the effect off (% of the full step)", fontsize=8)
    ax.set_title("What each effect costs", fontsize=9)
    ax.legend(fontsize=7)
    ax.tick_params(labelsize=7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _stamp(fig, stamp)
    return fig


def scale(s: dict, cfg, stamp: dict, peers: pd.DataFrame | None = None):
    from matplotlib.figure import Figure

    t = s["scale"]
    b, b_se, a = s["scale_fit"]
    fig = Figure(figsize=(8, 3.3))
    ax, bx = fig.subplots(1, 2)
    ax.errorbar(t.n, t.us_per_step, yerr=_lo(t.us_per_step, t.us_per_step_sd), fmt="o", ms=4, label="this kernel")
    if np.isfinite(b):
        n = np.geomspace(max(cfg.scale_ns[0], 1), t.n.max(), 50)
        ax.plot(n, a * n**b, "k--", lw=0.8, label=f"fit N ≥ 30: ∝ N^{b:.3f} ± {b_se:.3f}")
    if peers is not None and len(peers):
        for label, g in peers.groupby("label"):
            ax.errorbar(g.n, g.us_per_step, yerr=g.us_per_step_sd, fmt="^", ms=5, label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("N (dish scaled to one area fraction above 78)", fontsize=8)
    ax.set_ylabel("µs per step (one core)", fontsize=8)
    ax.legend(fontsize=6.5)
    bx.semilogx(t.n, t.bytes_per_sphere, "o-", ms=4)
    bx.set_xlabel("N", fontsize=8)
    bx.set_ylabel("bytes per sphere (Simulation)", fontsize=8)
    for x in (ax, bx):
        x.tick_params(labelsize=7)
    fig.suptitle("Scale: cost per step and memory per sphere", fontsize=9)
    fig.tight_layout(rect=(0, 0.03, 1, 0.96))
    _stamp(fig, stamp)
    return fig


def camera(s: dict, cfg, stamp: dict):
    from matplotlib.figure import Figure

    t, e = s["camera"], s["e2e"]
    fig = Figure(figsize=(9, 3.6))
    ax, bx = fig.subplots(1, 2)
    marks = dict(zip(sorted(t.detector.unique()), "osD^vP"))
    effects = list(dict.fromkeys(t.effect))
    colour = {k: f"C{i % 10}" for i, k in enumerate(effects)}
    for _, r in t.iterrows():
        ax.errorbar(r.us_per_frame, r.rms_px, xerr=_lo([r.us_per_frame], [r.us_per_frame_sd]),
                    yerr=_lo([r.rms_px], [r.rms_px_sd]),
                    fmt=marks[r.detector], color=colour[r.effect], ms=4, lw=0.5)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("µs per frame (detector, one core)", fontsize=8)
    ax.set_ylabel("RMS position error (px)", fontsize=8)
    ax.set_title("Per frame", fontsize=9)
    from matplotlib.lines import Line2D

    h = [Line2D([], [], marker=m, ls="", color="k", label=d) for d, m in marks.items()]
    h += [Line2D([], [], marker="o", ls="", color=c, label=k) for k, c in colour.items()]
    ax.legend(handles=h, fontsize=5.5, ncol=2)
    if len(e):
        for _, r in e.iterrows():
            bx.errorbar(r.track_us_per_frame, abs(r.ekin_rel_err) * 100,
                        yerr=_lo([abs(r.ekin_rel_err) * 100], [r.ekin_rel_err_se * 100]),
                        fmt=marks.get(r.detector, "x"), color=colour.get(r.effect, "k"), ms=4, lw=0.5,
                        mfc="none" if r.n != max(e.n) else None)
        bx.set_xscale("log")
        bx.set_yscale("log")
    bx.set_xlabel("µs per frame (render excluded: track + calibration)", fontsize=8)
    bx.set_ylabel("|E_kin(track) / E_kin(true path) − 1| (%)", fontsize=8)
    bx.set_title(f"End to end, N = {', '.join(map(str, cfg.e2e_ns))} (open: smaller N)", fontsize=9)
    for x in (ax, bx):
        x.tick_params(labelsize=7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _stamp(fig, stamp)
    return fig


def protocol(s: dict, cfg, stamp: dict):
    from matplotlib.figure import Figure

    chk, full = s["protocol_check"], s["protocol_full"]
    fig = Figure(figsize=(7.5, 3.2))
    ax, bx = fig.subplots(1, 2)
    if len(chk):
        x = np.arange(len(chk))
        ax.bar(x - 0.2, chk.predicted_s, 0.4, label="predicted")
        ax.bar(x + 0.2, chk.measured_s, 0.4, label="measured (LocalCluster)")
        ax.set_xticks(x, [f"k = {k}" for k in chk.workers])
        ax.set_ylabel("wall time (s)", fontsize=8)
        ax.set_title("Reduced protocol", fontsize=9)
        ax.legend(fontsize=7)
    if len(full):
        d = full[full["where"].str.startswith("Dask")]
        bx.loglog(d.workers, d.predicted_min, "o-", ms=4, label="Dask, k workers")
        loc = full[~full["where"].str.startswith("Dask")]
        bx.plot(loc.workers, loc.predicted_min, "s", ms=6, label=loc["where"].iloc[0])
        bx.set_xlabel("workers", fontsize=8)
        bx.set_ylabel("predicted wall time (min)", fontsize=8)
        bx.set_title("replicate run --full, predicted", fontsize=9)
        bx.legend(fontsize=7)
    for x in (ax, bx):
        x.tick_params(labelsize=7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _stamp(fig, stamp)
    return fig


FIGURES = {"pareto": pareto, "order": order, "effects": effects, "scale": scale,
           "camera": camera, "protocol": protocol}


def make_figures(s: dict, cfg, stamp: dict, folder, peers=None) -> dict:
    """Write each figure whose data exists as ``folder/<name>.png``; {name: path}."""
    from pathlib import Path

    from replicate.study.store import write_text_atomic

    needs = {"pareto": "cost", "order": "restitution", "effects": "effect_cost", "scale": "scale",
             "camera": "camera", "protocol": "protocol_check"}
    paths = {}
    for name, fn in FIGURES.items():
        data = s.get(needs[name])
        if data is None or not len(data):
            continue
        fig = fn(s, cfg, stamp, peers) if name == "scale" else fn(s, cfg, stamp)
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=DPI)
        path = Path(folder) / f"{name}.png"
        write_text_atomic(path, buf.getvalue())
        paths[name] = path
    return paths
