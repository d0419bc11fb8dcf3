"""The study's text: ``STUDY.md`` and the report's HTML section, from one list of blocks.

Blocks are ("h", text), ("p", text), ("table", DataFrame, formats) and
("img", name, caption); :func:`to_markdown` and :func:`to_html` render them.
The section reads alone: its first paragraph says which settings to pick.
"""
from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from replicate.study.config import CONFIGS, StudyConfig
from replicate.study.summary import z_pass

__all__ = ["blocks", "to_markdown", "to_html", "write_outputs", "study_section_html", "find_study"]


def _f(v, fmt="{:.3g}") -> str:
    if isinstance(v, (float, np.floating)):
        return "–" if not np.isfinite(v) else fmt.format(v)
    return str(v)


def _pm(v, e, fmt="{:.3g}") -> str:
    if not np.isfinite(v):
        return "–"
    return fmt.format(v) + ("" if not np.isfinite(e) else " ± " + "{:.2g}".format(e))


def _us(v) -> str:
    return "–" if not np.isfinite(v) else f"{v:.3g}"


def _table_obs(s) -> pd.DataFrame:
    o = s["obs"]
    if not len(o):
        return o
    return pd.DataFrame({
        "case": o.case, "N": o.n, "seeds": o.seeds,
        "f_cc (Hz)": [_pm(a, b, "{:.4f}") for a, b in zip(o.fcc, o.fcc_se)],
        "z f_cc": [_f(v, "{:+.1f}") for v in o.fcc_z],
        "E_kin (µJ)": [_pm(a * 1e6, b * 1e6, "{:.3f}") for a, b in zip(o.ekin, o.ekin_se)],
        "z E_kin": [_f(v, "{:+.1f}") for v in o.ekin_z],
        "100-s error f_cc, E_kin": [f"{_f(a, '{:.2g}')} Hz, {_f(b * 1e6, '{:.2g}')} µJ"
                                    for a, b in zip(o.fcc_paper_err, o.ekin_paper_err)],
        "status": [str(v)[:60] for v in o.status]})


def _table_cases(s, cfg) -> pd.DataFrame:
    c = s["cases"]
    if not len(c):
        return c
    c = c.sort_values("us_per_sim_s")
    return pd.DataFrame({
        "case": c.case, "worst abs z": [_f(v, "{:.1f}") for v in c.max_abs_z],
        "agrees": ["reference" if r else ("yes" if p else "no") for r, p in zip(c.reference, c.passes)],
        f"s per simulated s, N = {max(cfg.obs_ns)}": [_pm(a / 1e6, b / 1e6, "{:.3g}")
                                                     for a, b in zip(c.us_per_sim_s, c.us_per_sim_s_sd)],
        "cost / paper's": [_f(v, "{:.2f}") for v in c.cost_vs_paper]})


def _table_rest(s) -> pd.DataFrame:
    t = s["restitution"]
    e = s["energy"]
    if not len(t):
        return t
    m = t.merge(e, on=["integrator", "dt"], how="left") if len(e) else t.assign(drift_max=np.nan,
                                                                                   drift_max_sd=np.nan)
    return pd.DataFrame({
        "integrator": m.integrator, "dt (µs)": [f"{v * 1e6:.3g}" for v in m["dt"]],
        "steps per contact (0.1 m/s)": [_f(v, "{:.0f}") for v in m.steps_per_contact_0p1],
        "e − e_ref at 0.1 m/s": [_f(v, "{:+.2e}") for v in m.err_0p1],
        "e − e_ref at 1 m/s": [_f(v, "{:+.2e}") for v in m.err_1],
        "energy drift (max, rel.)": [_pm(a, b, "{:.2e}") for a, b in zip(m.drift_max, m.drift_max_sd)]})


def _table_effect_cost(s) -> pd.DataFrame:
    t = s["effect_cost"]
    if not len(t):
        return t
    return pd.DataFrame({
        "N": t.n, "variant": t.effect,
        "µs per step": [_pm(a, b) for a, b in zip(t.us_per_step, t.us_per_step_sd)],
        "saving (µs)": [_pm(a, b, "{:+.3f}") for a, b in zip(t.saving_us, t.saving_sd)],
        "saving (%)": [_f(v, "{:+.0f}") for v in t.saving_pct]})


def _table_effect_obs(s) -> pd.DataFrame:
    t = s["effect_obs"]
    if not len(t):
        return t
    return pd.DataFrame({
        "switched off / changed": t.effect, "N": t.n, "seeds": t.seeds,
        "f_cc full (Hz)": [_f(v, "{:.3f}") for v in t.fcc_base],
        "Δf_cc (Hz)": [_pm(a, b, "{:+.3f}") for a, b in zip(t.d_fcc, t.d_fcc_se)],
        "E_kin full (µJ)": [_f(v * 1e6, "{:.2f}") for v in t.ekin_base],
        "ΔE_kin (µJ)": [_pm(a * 1e6, b * 1e6, "{:+.2f}") for a, b in zip(t.d_ekin, t.d_ekin_se)],
        "Δ loop (mm)": [_pm(a, b, "{:+.2f}") for a, b in zip(t.d_loop_mm, t.d_loop_mm_se)],
        "Δ r_mean (mm)": [_pm(a, b, "{:+.1f}") for a, b in zip(t.d_r_mean_mm, t.d_r_mean_mm_se)],
        "max abs z": [_f(np.nanmax(np.abs([a, b, c])), "{:.1f}")
                    for a, b, c in zip(t.fcc_z, t.ekin_z, t.loop_mm_z)]})


def _table_scale(s) -> pd.DataFrame:
    t = s["scale"]
    if not len(t):
        return t
    return pd.DataFrame({
        "N": t.n, "dish R (mm)": [f"{v:.0f}" for v in t.dish_radius_mm], "start": t.initial,
        "µs per step": [_pm(a, b) for a, b in zip(t.us_per_step, t.us_per_step_sd)],
        "ns per sphere": [_pm(a, b) for a, b in zip(t.ns_per_sphere, t.ns_per_sphere_sd)],
        "bytes per sphere": [f"{v:.0f}" for v in t.bytes_per_sphere]})


def _table_camera(s) -> pd.DataFrame:
    t = s["camera"]
    if not len(t):
        return t
    return pd.DataFrame({
        "detector": t.detector, "effect": t.effect,
        "RMS (px)": [_pm(a, b) for a, b in zip(t.rms_px, t.rms_px_sd)],
        "max (px)": [_f(v) for v in t.max_px], "found": [_f(v, "{:.3f}") for v in t.detect_rate],
        "µs per frame": [_pm(a, b) for a, b in zip(t.us_per_frame, t.us_per_frame_sd)],
        "render µs per frame": [_pm(a, b) for a, b in zip(t.render_us_per_frame, t.render_sd)]})


def _table_e2e(s) -> pd.DataFrame:
    t = s["e2e"]
    if not len(t):
        return t
    return pd.DataFrame({
        "detector": t.detector, "effect": t.effect, "N": t.n,
        "RMS (mm)": [_f(v) for v in t.rms_mm],
        "f_cc(track) − f_cc(path) (Hz)": [_pm(a, b, "{:+.4f}") for a, b in zip(t.fcc_err, t.fcc_err_se)],
        "E_kin(track) / E_kin(path) − 1 (%)": [_pm(100 * a, 100 * b, "{:+.2f}")
                                             for a, b in zip(t.ekin_rel_err, t.ekin_rel_err_se)],
        "track µs per frame": [_pm(a, b) for a, b in zip(t.track_us_per_frame, t.track_us_sd)]})


def _gear6_sentence(s) -> str:
    """What Gear6's order buys, from the measured restitution errors (not assumed)."""
    o, o1 = s.get("order", {}), s.get("order_0p1", {})
    t = s["restitution"]
    if not len(t) or "gear6" not in o or "verlet" not in o:
        return ""
    g = t[t.integrator == "gear6"].set_index("dt")
    v = t[t.integrator == "verlet"].set_index("dt")
    common = g.index.intersection(v.index)
    better = int((g.loc[common, "err_1"].abs() < v.loc[common, "err_1"].abs()).sum())
    paper = [dt for dt in common if dt >= 5e-5 * (1 - 1e-9)]
    better_paper = int((g.loc[paper, "err_1"].abs() < v.loc[paper, "err_1"].abs()).sum())
    buys = "buys nothing" if better_paper <= len(paper) / 2 else "pays"
    e = s["energy"]
    drift = ""
    if len(e):
        ge = e[e.integrator == "gear6"].set_index("dt").drift_max
        ve = e[e.integrator == "verlet"].set_index("dt").drift_max
        both = ge.index.intersection(ve.index)
        wins = int((ge[both] < ve[both]).sum())
        drift = (f" On energy conservation it does {'better' if wins > len(both) / 2 else 'no better'}: "
                 f"the drift of the dissipation-free run is smaller with Gear6 at {wins} of "
                 f"{len(both)} time steps ({ge.get(5e-5, math.nan):.2g} against "
                 f"{ve.get(5e-5, math.nan):.2g} at the paper's dt); what either does to the "
                 f"swirled-dish observables is in the table of cases above.")
    at = g.loc[paper[0]] if paper else None
    return (f"Gear6's sixth order {buys} on this non-smooth contact force at the paper's dt and "
            f"above: Gear6 has the smaller restitution error at 1 m/s at {better_paper} of "
            f"{len(paper)} time steps ≥ 5e-5 s (at 5e-5 s: {at.err_1:+.1e} against "
            f"{v.loc[paper[0]].err_1:+.1e} for Verlet) and at {better} of {len(common)} overall. "
            f"Its error grows with dt with a fitted slope of {o.get('gear6', math.nan):.1f} at 1 m/s "
            f"({o1.get('gear6', math.nan):.1f} at 0.1 m/s), not 6; Verlet's is not a power law at "
            f"all (slope {o.get('verlet', math.nan):.1f}, the sign changes) and stays below "
            f"{v.err_1.abs().max():.1e} at every dt (figure 'order'). A contact starts and ends "
            f"between steps, where ξ^(3/2) and √ξ are not smooth, which caps the order any "
            f"predictor–corrector reaches." + drift) if at is not None else ""


def _camera_sentence(s) -> str:
    e = s["e2e"]
    if not len(e):
        return ""
    n = e.n.max()
    d = e[e.n == n]
    parts = []
    for det, g in sorted(d.groupby("detector"), key=lambda kv: kv[1].track_us_per_frame.median()):
        base = g[g.effect == "blur"] if (g.effect == "blur").any() else g.iloc[:1]
        worst = g.loc[g.ekin_rel_err.abs().idxmax()]
        parts.append(f"{det} {100 * base.ekin_rel_err.iloc[0]:+.2g} % "
                     f"({worst.effect}: {100 * worst.ekin_rel_err:+.2g} %) at "
                     f"{g.track_us_per_frame.median():.3g} µs per frame")
    worst = d.groupby("detector").ekin_rel_err.agg(lambda x: np.nanmax(np.abs(x)))
    cost = d.groupby("detector").track_us_per_frame.median()
    good = [k for k in cost.sort_values().index if worst[k] < 0.01]
    pick = (f"Camera: the cheapest detector whose E_kin stays within 1 % of the true path's under "
            f"every image effect is `{good[0]}`. " if good else
            "Camera: no detector keeps E_kin within 1 % under every image effect. ")
    return pick + (f"The tracker's error reaches the experiment's E_kin as "
            f"(N = {n}, E_kin from the track against the true path, with the paper's motion blur; "
            f"in brackets the worst image effect): " + "; ".join(parts) + ".")


def _scaling_note(s) -> str:
    """What the k-worker check shows, read from the measured sweeps."""
    chk, raw = s["protocol_check"], s.get("protocol_points")
    if len(chk) < 2:
        return ""
    a, b = chk.iloc[0], chk.iloc[-1]
    ratio = a.measured_s / b.measured_s
    if ratio >= 0.8 * b.workers / a.workers:
        return (f"With {int(b.workers)} workers the reduced sweep ran {ratio:.2f}× faster than with "
                f"{int(a.workers)} (the model: {a.predicted_s / b.predicted_s:.2f}×).")
    return (f"With {int(b.workers)} workers the reduced sweep ran {ratio:.2f}× as fast as with "
            f"{int(a.workers)}, where the model, which assumes each worker a core of its own, "
            f"predicts {a.predicted_s / b.predicted_s:.2f}×: on this VM, shared with other work at a "
            f"load average of {b.load_before:.0f} on {int(b.workers)} cores, the second worker found no "
            f"free core (each point took longer, the table p5_sweeps.csv). The check confirms the "
            f"model for one worker; the k-worker prediction holds only where k cores are free.")


def _render_note(s) -> str:
    c = s["camera"]
    if not len(c):
        return ""
    r = c.drop_duplicates("effect").set_index("effect").render_us_per_frame
    pm = s.get("protocol_meta") or {}
    share = (f"The camera side and the analysis are {pm['full_core_min'] - pm['full_sim_core_min']:.0f} "
             f"of the {pm['full_core_min']:.0f} core-minutes: " if pm else "")
    return (share + f"the synthetic camera renders a "
            f"clean frame in {r.get('clean', math.nan):.0f} µs, with motion blur in "
            f"{r.get('blur', math.nan):.0f} µs and with sensor noise in {r.get('noise', math.nan):.0f} µs "
            f"(part 4), and the pipeline's camera has both.")


def _effects_sentence(s) -> str:
    t, c = s["effect_obs"], s["effect_cost"]
    if not len(t):
        return ""
    z = t.assign(z=np.nanmax(np.abs(t[["fcc_z", "ekin_z", "loop_mm_z"]].to_numpy(float)), axis=1))
    drop = [f"{r.effect} at N = {r.n}" for _, r in z.iterrows() if r.z < 2]
    keep = [f"{r.effect} at N = {r.n}" for _, r in z.iterrows() if not r.z < 2]
    return ("Effects: those (part 2) that change no observable beyond 2 standard errors, so a question "
            "there can drop them: " + (", ".join(drop) or "none") + "; effects that matter: "
            + (", ".join(keep) or "none") + ".")


def blocks(s: dict, cfg: StudyConfig, meta: dict, peers_note: str = "") -> list:
    """The study as blocks; the first paragraph answers 'which settings do I pick?'."""
    ans = s["answer"]
    best = ans.get("best")
    pick = "Simulation: " + ans["sentence"]
    if best is not None:
        from replicate.presets import PRESETS

        fast = PRESETS.get("fast", {})
        same = (fast.get("run.integrator") == best["integrator"]
                and fast.get("contact.shear_treatment") == best["treatment"]
                and math.isclose(fast.get("run.dt", 0.0), best["dt"], rel_tol=1e-6))
        pick += (" `--preset fast` of `replicate run` and `replicate simulate` "
                 f"(replicate/presets.py: {', '.join(f'{k} = {v:.4g}' if isinstance(v, float) else f'{k} = {v}' for k, v in fast.items())}) "
                 + ("is this setting" if same else "is NOT this setting (the preset predates this run)")
                 + "; the default stays the paper's Gear6 at 5e-5 s.")
    pick = " ".join(filter(None, [pick, _camera_sentence(s), _effects_sentence(s)]))
    stamp_line = f"Machine: {meta.get('machine')}; commit {meta.get('commit')}; {meta.get('date')}; " \
                 f"configuration `{cfg.name}`."
    out = [("h1", "What accuracy costs in time"), ("p", "**Which settings to pick.** " + pick),
           ("p", stamp_line + " Timings: best of the repeats (interference on the shared VM only adds time; its timings are bimodal, ~2.5 and ~5 µs per step at N = 70) ± robust spread over repeats (1.4826 × median absolute deviation) "
                 "(one core, the VM shared with other work: expect ±20 %). Observables: mean over "
                 "independent seeds ± standard error of that mean. Regenerate with "
                 f"`replicate bench study{'' if cfg.name == 'default' else ' --' + cfg.name} --docs docs` "
                 "(resumable: a killed study picks up where it stopped).")]
    ref = f"{cfg.reference[0]} with the {cfg.reference[1]} friction at dt = {float(cfg.reference[2]):g} s"
    out += [("h2", "1. Integrator × time step"),
            ("p", f"Gear6 and Verlet, each friction treatment (impulse, implicit, explicit), dt from "
                  f"{min(c for c in cfg.dts if c != 'max'):g} s to the largest the scene accepts "
                  f"(the contact at 1 m/s in 20 steps, {meta.get('largest_dt', math.nan):.3g} s). "
                  f"Restitution: a head-on impact with the production kernel against a DOP853 "
                  f"integration of the contact ODE (rtol 1e-11); the impact is deterministic (a "
                  f"repeat gives the same e to the last digit), so these numbers carry no spread. "
                  f"Energy: {cfg.energy_n} spheres "
                  f"bouncing off each other and the wall for {cfg.energy_time:g} s with γ_n = 0 "
                  f"and no shear (a dissipation-free run; the friction treatment plays no part in "
                  f"either test). Observables: f_cc and E_kin at N = "
                  f"{', '.join(map(str, cfg.obs_ns))}, {cfg.obs_seeds} seeds each, relax "
                  f"{cfg.obs_relax:g} s, record {cfg.obs_record:g} s, against the reference ({ref}, "
                  f"which resolves the viscous shear branch); z = (case − reference) / combined "
                  f"standard error; a case agrees when every |z| < {z_pass(cfg):.2f} (two-sided 5 % with a Bonferroni "
                  f"correction for its {2 * len(cfg.obs_ns)} comparisons). With {cfg.obs_seeds} seeds a standard error is "
                  f"itself uncertain by about {100 / math.sqrt(2 * max(cfg.obs_seeds - 1, 1)):.0f} %, so a |z| just "
                  f"above the threshold is weak evidence. The '100-s error' is the between-seed scatter scaled to the "
                  f"paper's 100 s record (√(T/100 s)), i.e. the statistical error of one paper-length "
                  f"run. Cost: wall µs per simulated second in the swirled dish, all cases timed "
                  f"one after another from one relaxed state in each of {cfg.cost_repeats} rounds."),
            ("img", "pareto", "Pareto fronts: each error against the cost at the largest N."),
            ("table", _table_cases(s, cfg)), ("p", _gear6_sentence(s)),
            ("img", "order", "Restitution error against dt, both integrators."),
            ("table", _table_rest(s)), ("table", _table_obs(s))]
    out += [("h2", "2. Effects"),
            ("p", "What switching one effect off saves per step (round-robin from one relaxed state; "
                  "switching off the wall or gravity also loosens the packing, so part of that "
                  "difference is fewer contacts), and what it does to the observables at the N where "
                  "the paper says it matters (roughness and rolling friction at small N; μ_s lowered "
                  f"to {cfg.low_mu_s:g}, where the paper says the loops vanish). 'loop' is the radius "
                  "of the drive-frequency circle of the paths, |⟨(x + iy) e^{−iωt}⟩| averaged over "
                  f"the spheres; r_mean the mean distance from the centre. {cfg.effect_seeds} seeds, "
                  f"relax {cfg.effect_relax:g} s, record {cfg.effect_record:g} s; Δ = off − full, ± "
                  "combined standard error. An effect whose |z| stays below 2 can be dropped for "
                  "that question at that N."),
            ("img", "effects", "Saving per step per effect."),
            ("table", _table_effect_cost(s)), ("table", _table_effect_obs(s))]
    b, b_se, _ = s["scale_fit"]
    out += [("h2", "3. Scale"),
            ("p", f"Cost per step and memory per sphere against N up to {max(cfg.scale_ns)}, dishes "
                  "scaled above N = 78 to the area fraction of 78 spheres in the paper's dish (large "
                  "dishes start from a triangular lattice, the packing optimiser being too slow "
                  f"there). Fitted exponent for N ≥ 30: cost ∝ N^{b:.3f} ± {b_se:.3f}. Memory: "
                  f"what tracemalloc sees when the Simulation is built. {peers_note}"),
            ("img", "scale", "Cost per step and memory per sphere against N."),
            ("table", _table_scale(s))]
    out += [("h2", "4. The camera side"),
            ("p", f"Per frame: `vision.bench.bench_track` ({cfg.camera_frames} random scenes per "
                  f"effect, {cfg.camera_repeats} independent repeats). End to end: swirled-dish runs "
                  f"(N = {', '.join(map(str, cfg.e2e_ns))}, {cfg.e2e_seeds} seeds, record "
                  f"{cfg.e2e_record:g} s) filmed with each image effect and tracked by each "
                  "detector; f_cc and E_kin from the track against the same estimators on the true "
                  "tracer path (mean over seeds ± standard error). trackpy is left out of the end-"
                  "to-end part (milliseconds per frame)."),
            ("img", "camera", "Detector error against cost, per frame and end to end."),
            ("table", _table_camera(s)), ("table", _table_e2e(s))]
    pm = s.get("protocol_meta") or {}
    out += [("h2", "5. The whole protocol")]
    if pm:
        full = s["protocol_full"]
        local = full[~full["where"].str.startswith("Dask")].iloc[0]
        chk = s["protocol_check"]
        checks = "; ".join(f"k = {int(r.workers)}: predicted {r.predicted_s:.1f} s, measured "
                           f"{r.measured_s:.1f} s (cluster start {r.cluster_start_s:.1f} s more, load "
                           f"average {r.load_before:.1f} before)" for _, r in chk.iterrows())
        out += [("p", f"Model: per N, part 3's µs per step × steps + a per-frame cost of the camera "
                      f"side and analysis ({1e3 * pm['frame_s']:.2f} ms per frame, measured on the "
                      f"k = 1 reduced sweep), scheduled dearest first on k workers. `replicate run "
                      f"--full` (N = 1…78, 20 s + 100 s, dt 5e-5 s, Gear6) is "
                      f"{pm['full_core_min']:.0f} core-minutes ({pm['full_sim_core_min']:.0f} of them "
                      f"simulation), predicted {local.predicted_min:.0f} min on this machine's "
                      f"{int(local.workers)} cores; the longest point (N = 78) alone takes "
                      f"{pm['longest_point_s'] / 60:.1f} min, the floor for any cluster. Check on a "
                      f"reduced protocol (N = {', '.join(map(str, cfg.protocol_ns))}, relax "
                      f"{cfg.protocol_relax:g} s, record {cfg.protocol_record:g} s) with a Dask "
                      f"LocalCluster: {checks}. The simulation part of the measured points took "
                      f"{pm['sim_model_ratio']:.2f}× the model's time (numba cache loading in each "
                      f"fresh worker and the shared VM). {_render_note(s)}"),
                ("p", _scaling_note(s)),
                ("img", "protocol", "Predicted against measured wall time."),
                ("table", full.assign(predicted_min=[f"{v:.1f}" for v in full.predicted_min]))]
    return out


def _md_table(df: pd.DataFrame) -> str:
    if not len(df):
        return ""
    cols = list(df.columns)
    lines = ["| " + " | ".join(map(str, cols)) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(_f(r[c]).replace("|", "\\|") for c in cols) + " |")
    return "\n".join(lines)


def to_markdown(bl: list, image_prefix: str = "study/") -> str:
    parts = []
    for b in bl:
        kind = b[0]
        if kind == "h1":
            parts.append(f"# {b[1]}")
        elif kind == "h2":
            parts.append(f"## {b[1]}")
        elif kind == "p" and b[1]:
            parts.append(b[1])
        elif kind == "table" and len(b[1]):
            parts.append(_md_table(b[1]))
        elif kind == "img":
            parts.append(f"![{b[2]}]({image_prefix}{b[1]}.png)")
    return "\n\n".join(parts) + "\n"


def _md_inline(text: str) -> str:
    import re

    t = html.escape(text)
    t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", t)


def to_html(bl: list, folder: Path) -> str:
    """The section as HTML, figures embedded (base64) so the report stays self-contained."""
    parts = []
    for b in bl:
        kind = b[0]
        if kind == "h1":
            parts.append(f"<h2 id='study'>{html.escape(b[1])}</h2>")
        elif kind == "h2":
            parts.append(f"<h3>{html.escape(b[1])}</h3>")
        elif kind == "p" and b[1]:
            parts.append(f"<p>{_md_inline(b[1])}</p>")
        elif kind == "table" and len(b[1]):
            df = b[1]
            head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
            rows = "".join("<tr>" + "".join(f"<td>{html.escape(_f(r[c]))}</td>" for c in df.columns)
                           + "</tr>" for _, r in df.iterrows())
            parts.append(f"<table><tr>{head}</tr>{rows}</table>")
        elif kind == "img":
            png = Path(folder) / f"{b[1]}.png"
            if png.is_file():
                data = base64.b64encode(png.read_bytes()).decode()
                parts.append(f"<img alt='{b[1]}' src='data:image/png;base64,{data}'>"
                             f"<p class='small'>{html.escape(b[2])}</p>")
    return "\n".join(parts)


def _load(folder: Path):
    from replicate.study.runner import part_frames
    from replicate.study.summary import summarise

    meta = json.loads((folder / "meta.json").read_text())
    name = meta.get("config", {}).get("name", "default")
    cfg = CONFIGS.get(name, CONFIGS["default"])
    frames = part_frames(cfg, folder)
    if all(not len(v) for v in frames.values()):
        # the code changed since the study ran (keys differ): show what is on disk
        from replicate.study.runner import PARTS
        from replicate.study.store import PartStore

        frames = {p: PartStore(folder, p).rows() for p in PARTS}
    return cfg, meta, summarise(frames, cfg), frames


def peers_points(frames: dict | None = None):
    """LAMMPS cost points (part ``p3_peers``) and a sentence on where they come from.

    The points exist when ``replicate.peers`` (``replicate bench peers``) is on
    this branch and LAMMPS is installed; otherwise the note says which is missing.
    Returns (DataFrame or None, note).
    """
    import importlib.util
    import shutil

    df = (frames or {}).get("p3_peers")
    if df is not None and len(df):
        g = df.groupby(["n", "label"]).us_per_step
        pts = pd.DataFrame({"us_per_step": g.median(), "us_per_step_sd": g.std()}).reset_index()
        return pts, (f"LAMMPS points (`replicate.peers.run_lammps`, the closest scene LAMMPS can "
                     f"express, same N, dt and start state, one core): "
                     + ", ".join(f"N = {r.n}: {r.us_per_step:.3g} µs" for _, r in pts.iterrows()) + ".")
    lmp = shutil.which("lmp") or shutil.which("lmp_serial")
    if importlib.util.find_spec("replicate.peers") is None:
        return None, (f"LAMMPS is installed ({lmp}) but `replicate.peers` (`replicate bench peers`, "
                      "branch physics) is not on this branch: no LAMMPS points yet; part `p3_peers` "
                      "runs them once it is (the hook: `replicate.peers.find_lammps`, `run_lammps`)."
                      if lmp else "LAMMPS is not installed: no peer points.")
    return None, "No LAMMPS points in this study's output."


def write_outputs(cfg: StudyConfig, out, frames: dict | None = None, docs=None) -> dict:
    """Summaries (CSV), figures (PNG), ``STUDY.md`` in ``out``; copies to ``docs`` if given.

    ``docs``: ``docs/STUDY.md`` and ``docs/study/`` (the figures, the small CSVs, meta.json).
    """
    import shutil

    from replicate.study.config import largest_dt
    from replicate.study.figures import make_figures
    from replicate.study.runner import part_frames
    from replicate.study.store import write_text_atomic
    from replicate.study.summary import summarise

    out = Path(out)
    frames = frames if frames is not None else part_frames(cfg, out)
    s = summarise(frames, cfg)
    meta = json.loads((out / "meta.json").read_text())
    meta["largest_dt"] = largest_dt()
    meta["answer"] = s["answer"]["sentence"]
    write_text_atomic(out / "meta.json", json.dumps(meta, indent=2, default=str))
    for name in ("restitution", "energy", "cost", "obs", "cases", "effect_cost", "effect_obs",
                 "scale", "camera", "e2e", "protocol_check", "protocol_full"):
        if len(s[name]):
            write_text_atomic(out / f"summary_{name}.csv", s[name].to_csv(index=False))
    peers, note = peers_points(frames)
    make_figures(s, cfg, meta, out, peers)
    bl = blocks(s, cfg, meta, note)
    write_text_atomic(out / "STUDY.md", to_markdown(bl, image_prefix=""))
    if docs is not None:
        docs = Path(docs)
        (docs / "study").mkdir(parents=True, exist_ok=True)
        for f in list(out.glob("*.csv")) + list(out.glob("*.png")) + [out / "meta.json"]:
            shutil.copyfile(f, docs / "study" / f.name)
        write_text_atomic(docs / "STUDY.md", to_markdown(bl, image_prefix="study/"))
    return s


def find_study(run_out=None) -> Path | None:
    """The study folder a report should show: ``<run>/study``, ``runs/study`` or ``docs/study``."""
    root = Path(__file__).resolve().parents[2]
    candidates = ([Path(run_out) / "study"] if run_out is not None else []) + \
        [Path("runs/study"), root / "docs" / "study"]
    for c in candidates:
        if (c / "meta.json").is_file():
            return c
    return None


def study_section_html(folder) -> str:
    """The report's section, rendered from a study's output folder."""
    folder = Path(folder)
    try:
        cfg, meta, s, frames = _load(folder)
        return to_html(blocks(s, cfg, meta, peers_points(frames)[1]), folder)
    except Exception as exc:  # a damaged study folder must not sink the report it sits in
        return (f"<h2 id='study'>What accuracy costs in time</h2><p>The study in "
                f"{html.escape(str(folder))} could not be rendered: {html.escape(repr(exc))}. "
                f"Rerun <code>replicate bench study</code>.</p>")
