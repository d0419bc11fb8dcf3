"""From the parts' rows to tables (DataFrames) and the study's answer.

Conventions: a timing is the best of its repeats (the project's bench
convention: on the shared VM interference only ever adds time, and its timings
are bimodal, so a median flips between modes) with its robust spread over
repeats beside it (``_sd`` columns: 1.4826 × the median absolute deviation); an observable is the mean over seeds with
the standard error of that mean (``_se``; seeds are independent runs). A
case "reaches the observables" when, at every N, both f_cc and E_kin lie
within :func:`z_pass` combined standard errors of the reference case: the
two-sided 5 % level with a Bonferroni correction for the 2 × (number of N)
comparisons of one case (2.64 for three N), so that a case as accurate as
the reference passes with 95 % probability rather than 0.95⁶ = 74 %.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from replicate.study.config import PAPER_DT, StudyConfig

__all__ = ["summarise", "Z_PASS", "PAPER_CASE"]

#: |z| below which an effect is taken to change nothing (part 2).
Z_PASS = 2.0


def z_pass(cfg: StudyConfig) -> float:
    """|z| threshold of one case: two-sided 5 %, Bonferroni over its 2 × len(obs_ns) tests."""
    from scipy.stats import norm

    return float(norm.ppf(1.0 - 0.05 / (2 * 2 * len(cfg.obs_ns))))
#: Relative cost difference below which two passing cases tie (then the more accurate wins):
#: the VM's timing noise (README: ±20 %).
TIE = 0.20


def explicit_overshoots(dt: float) -> bool:
    """Whether the explicit viscous shear overshoots at dt: γ_s k dt > 2 at the bottom (MODEL.md §3).

    k = 1/m + r_p²/I = 3.5/m for a sphere on a boundary; the default scene's γ_s, m.
    """
    from sim import Scene

    sc = Scene()
    k = 1.0 / sc.mass + sc.geometry.sphere_radius**2 / sc.inertia
    return sc.contact.gamma_s * k * dt > 2.0
#: The paper's integrator and dt, with our default friction treatment.
PAPER_CASE = ("gear6", "impulse", PAPER_DT)


def _ok(df: pd.DataFrame) -> pd.DataFrame:
    return df[df.get("status", pd.Series("ok", index=df.index)) == "ok"] if len(df) else df


def _sem(x) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(x.std(ddof=1) / math.sqrt(len(x))) if len(x) > 1 else math.nan


def _sd(x) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(x.std(ddof=1)) if len(x) > 1 else math.nan


def _rsd(x) -> float:
    """Robust spread of repeated timings: 1.4826 × the median absolute deviation.

    One burst of the shared VM's load in one repeat does not inflate it, as it
    does a standard deviation; for normal noise it estimates the same σ.
    """
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(1.4826 * np.median(np.abs(x - np.median(x)))) if len(x) > 1 else math.nan


def restitution_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per integrator and dt: e and its error at 0.1 and 1 m/s; spread across treatments."""
    d = _ok(df)
    if not len(d):
        return pd.DataFrame()
    rows = []
    for (integ, dt), g in d.groupby(["integrator", "dt"]):
        row = dict(integrator=integ, dt=dt)
        for speed, h in g.groupby("speed"):
            tag = f"{speed:g}".replace(".", "p")
            row[f"e_{tag}"] = h.e.mean()
            row[f"err_{tag}"] = h.e_err.mean()
            row[f"treatment_spread_{tag}"] = h.e.max() - h.e.min()
            row[f"steps_per_contact_{tag}"] = h.contact_steps.mean()
            row[f"e_ref_{tag}"] = h.e_ref.iloc[0]
        rows.append(row)
    return pd.DataFrame(rows)


def convergence_order(rest: pd.DataFrame, speed_tag: str = "1") -> dict:
    """Slope of log|e error| against log dt per integrator (the observed order)."""
    out = {}
    for integ, g in rest.groupby("integrator"):
        err = g[f"err_{speed_tag}"].abs().to_numpy(float)
        dt = g.dt.to_numpy(float)
        ok = err > 0
        out[integ] = float(np.polyfit(np.log(dt[ok]), np.log(err[ok]), 1)[0]) if ok.sum() > 1 else math.nan
    return out


def energy_table(df: pd.DataFrame) -> pd.DataFrame:
    d = df.copy()
    if not len(d):
        return pd.DataFrame()
    g = d.groupby(["integrator", "dt"])
    return pd.DataFrame({
        "drift_max": g.drift_max.mean(), "drift_max_sd": g.drift_max.agg(_sd),
        "drift_end": g.drift_end.mean(), "drift_end_sd": g.drift_end.agg(_sd),
        "seeds": g.seed.count(), "unstable": g.status.agg(lambda s: int((s != "ok").sum())),
    }).reset_index()


def cost_table(df: pd.DataFrame) -> pd.DataFrame:
    d = _ok(df)
    if not len(d):
        return pd.DataFrame()
    g = d.groupby(["integrator", "treatment", "dt", "n"])
    return pd.DataFrame({
        "us_per_step": g.us_per_step.min(), "us_per_step_sd": g.us_per_step.agg(_rsd),
        "us_per_sim_s": g.us_per_sim_s.min(), "us_per_sim_s_sd": g.us_per_sim_s.agg(_rsd),
        "repeats": g.us_per_step.count()}).reset_index()


def obs_table(df: pd.DataFrame, cfg: StudyConfig) -> pd.DataFrame:
    """Per case and N: mean ± SE over seeds, z against the reference, paper-length error."""
    d = df.copy()
    if not len(d):
        return pd.DataFrame()
    ref_case = f"{cfg.reference[0]}:{cfg.reference[1]}:{float(cfg.reference[2]):.4g}"
    rows = []
    for (case, n), g in d.groupby(["case", "n"], sort=False):
        ok = _ok(g)
        row = dict(case=case, integrator=g.integrator.iloc[0], treatment=g.treatment.iloc[0],
                   dt=g.dt.iloc[0], n=n, seeds=len(ok), failed=len(g) - len(ok),
                   status="ok" if len(ok) == len(g) else g.status[g.status != "ok"].iloc[0])
        for q in ("fcc", "ekin"):
            vals = ok[q] if len(ok) else pd.Series(dtype=float)
            row[q] = vals.mean() if len(vals) else math.nan
            row[f"{q}_se"] = _sem(vals)
            # the between-seed scatter of one run, scaled to the paper's 100 s record
            row[f"{q}_paper_err"] = _sd(vals) * math.sqrt(cfg.obs_record / 100.0)
        rows.append(row)
    t = pd.DataFrame(rows)
    ref = t[t.case == ref_case].set_index("n")
    for q in ("fcc", "ekin"):
        t[f"{q}_z"] = [
            (r[q] - ref.loc[r.n, q]) / math.hypot(r[f"{q}_se"], ref.loc[r.n, f"{q}_se"])
            if r.n in ref.index and r.case != ref_case else (0.0 if r.case == ref_case else math.nan)
            for _, r in t.iterrows()]
    for q in ("fcc", "ekin"):
        # what the comparison can resolve (2 combined SE) in units of a paper-length run's error
        t[f"{q}_resolution"] = [
            z_pass(cfg) * math.hypot(r[f"{q}_se"], ref.loc[r.n, f"{q}_se"]) / ref.loc[r.n, f"{q}_paper_err"]
            if r.n in ref.index else math.nan for _, r in t.iterrows()]
    t["reference"] = t.case == ref_case
    return t


def case_table(obs: pd.DataFrame, cost: pd.DataFrame, cfg: StudyConfig) -> pd.DataFrame:
    """One row per observable case: worst |z|, whether it passes, cost at the largest N."""
    if not len(obs):
        return pd.DataFrame()
    n_cost = max(cfg.obs_ns)
    rows = []
    for case, g in obs.groupby("case", sort=False):
        integ, treat, dt = g.integrator.iloc[0], g.treatment.iloc[0], g.dt.iloc[0]
        zs = np.abs(g[["fcc_z", "ekin_z"]].to_numpy(float))
        c = cost[(cost.integrator == integ) & (cost.treatment == treat)
                 & np.isclose(cost.dt, dt) & (cost.n == n_cost)] if len(cost) else cost
        # resolution of the comparison: the threshold in units of a paper-length run's error
        res = g[["fcc_resolution", "ekin_resolution"]].to_numpy(float)
        rows.append(dict(case=case, integrator=integ, treatment=treat, dt=dt,
                         reference=bool(g.reference.iloc[0]),
                         max_abs_z=float(np.nanmax(zs)) if np.isfinite(zs).any() else math.nan,
                         all_ran=bool((g.failed == 0).all()),
                         passes=bool((g.failed == 0).all() and np.isfinite(zs).all()
                                     and (zs < z_pass(cfg)).all()),
                         resolution=float(np.nanmedian(res)) if np.isfinite(res).any() else math.nan,
                         us_per_sim_s=float(c.us_per_sim_s.iloc[0]) if len(c) else math.nan,
                         us_per_sim_s_sd=float(c.us_per_sim_s_sd.iloc[0]) if len(c) else math.nan,
                         status=g.status[g.status != "ok"].iloc[0] if (g.status != "ok").any()
                         else "ok"))
    t = pd.DataFrame(rows)
    paper = t[(t.integrator == PAPER_CASE[0]) & (t.treatment == PAPER_CASE[1])
              & np.isclose(t.dt, PAPER_CASE[2])]
    base = float(paper.us_per_sim_s.iloc[0]) if len(paper) else math.nan
    t["cost_vs_paper"] = t.us_per_sim_s / base
    return t


def effect_cost_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per N and effect: µs per step, and the saving against all effects (paired per round)."""
    if not len(df):
        return pd.DataFrame()
    rows = []
    for n, g in df.groupby("n"):
        full = g[g.effect == "all effects"].set_index("repeat").us_per_step
        for effect, h in g.groupby("effect", sort=False):
            h = h.set_index("repeat").us_per_step
            saving = (full - h).dropna()
            rows.append(dict(n=n, effect="all effects" if effect == "all effects" else f"no {effect}"
                             if effect not in ("flat bottom", "literal normal force") else effect,
                             us_per_step=h.min(), us_per_step_sd=_rsd(h),
                             saving_us=full.min() - h.min(), saving_sd=_rsd(saving),
                             saving_pct=100 * (full.min() - h.min()) / full.min(), repeats=len(h)))
    return pd.DataFrame(rows)


def effect_obs_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per effect and N: the change of each observable when it is off, ± combined SE, and z."""
    d = _ok(df)
    if not len(d):
        return pd.DataFrame()
    rows = []
    qs = ("fcc", "ekin", "loop_mm", "r_mean_mm")
    for (effect, n), g in d.groupby(["effect", "n"], sort=False):
        if effect == "all effects":
            continue
        base = d[(d.effect == "all effects") & (d.n == n)]
        row = dict(effect=effect, n=n, seeds=len(g))
        for q in qs:
            delta = g[q].mean() - base[q].mean()
            se = math.hypot(_sem(g[q]), _sem(base[q]))
            row[f"{q}_base"] = base[q].mean()
            row[f"d_{q}"] = delta
            row[f"d_{q}_se"] = se
            row[f"{q}_z"] = delta / se if se > 0 else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def scale_table(df: pd.DataFrame) -> pd.DataFrame:
    if not len(df):
        return pd.DataFrame()
    g = df.groupby("n")
    return pd.DataFrame({
        "us_per_step": g.us_per_step.min(), "us_per_step_sd": g.us_per_step.agg(_rsd),
        "ns_per_sphere": g.ns_per_sphere.min(), "ns_per_sphere_sd": g.ns_per_sphere.agg(_rsd),
        "bytes_per_sphere": g.bytes_per_sphere.first(), "contacts": g.contacts.median(),
        "dish_radius_mm": g.dish_radius.first() * 1e3, "initial": g.initial.first(),
        "repeats": g.us_per_step.count()}).reset_index()


def camera_table(df: pd.DataFrame) -> pd.DataFrame:
    if not len(df):
        return pd.DataFrame()
    d = df[df.kind == "detect"]
    g = d.groupby(["detector", "effect"], sort=False)
    t = pd.DataFrame({"rms_px": g.rms_px.mean(), "rms_px_sd": g.rms_px.agg(_sd),
                      "max_px": g.max_px.max(), "detect_rate": g.detect_rate.mean(),
                      "us_per_frame": g.us_per_frame.min(),
                      "us_per_frame_sd": g.us_per_frame.agg(_rsd),
                      "repeats": g.rms_px.count()}).reset_index()
    r = df[df.kind == "render"].groupby("effect", sort=False).us_per_frame
    render = pd.DataFrame({"render_us_per_frame": r.min(), "render_sd": r.agg(_rsd)}).reset_index()
    return t.merge(render, on="effect", how="left")


def e2e_table(df: pd.DataFrame) -> pd.DataFrame:
    if not len(df):
        return pd.DataFrame()
    g = df.groupby(["detector", "effect", "n"], sort=False)
    return pd.DataFrame({
        "rms_mm": g.rms_mm.mean(), "found": g.found.mean(),
        "fcc_err": g.fcc_err.mean(), "fcc_err_se": g.fcc_err.agg(_sem),
        "fcc_true": g.fcc_true.mean(),
        "ekin_rel_err": g.ekin_rel_err.mean(), "ekin_rel_err_se": g.ekin_rel_err.agg(_sem),
        "track_us_per_frame": g.track_us_per_frame.min(),
        "track_us_sd": g.track_us_per_frame.agg(_rsd), "seeds": g.seed.count()}).reset_index()


def answer(cases: pd.DataFrame, cfg: StudyConfig) -> dict:
    """The cheapest passing case and how it compares with the paper's settings."""
    if not len(cases):
        return dict(sentence="Part 1 has no observable cases yet.", best=None)
    # the explicit law where it overshoots is not offered, even where the observables pass
    stable = ~((cases.treatment == "explicit") & cases["dt"].map(explicit_overshoots))
    cand = cases[cases.passes & ~cases.reference & np.isfinite(cases.us_per_sim_s) & stable]
    paper = cases[(cases.integrator == PAPER_CASE[0]) & (cases.treatment == PAPER_CASE[1])
                  & np.isclose(cases.dt, PAPER_CASE[2])]
    ns = ", ".join(map(str, cfg.obs_ns))
    if not len(cand):
        return dict(sentence=f"No case reached f_cc and E_kin of the reference within "
                             f"{z_pass(cfg):.2f} standard errors at every N = {ns}.", best=None)
    # costs within TIE of the cheapest are a tie (the shared VM's timing noise is larger):
    # the tie goes to the smallest worst |z|
    cheapest = cand.sort_values("us_per_sim_s").iloc[0]
    ties = cand[cand.us_per_sim_s <= (1 + TIE) * cheapest.us_per_sim_s]
    best = ties.sort_values("max_abs_z").iloc[0]
    if len(paper):
        p = paper.iloc[0]
        ratio = p.us_per_sim_s / best.us_per_sim_s
        ratio_sd = ratio * math.hypot(p.us_per_sim_s_sd / p.us_per_sim_s,
                                      best.us_per_sim_s_sd / best.us_per_sim_s)
        paper_note = (f"{ratio:.2f} ± {ratio_sd:.2f} times cheaper than the paper's own settings "
                      f"(Gear6 at dt = 5e-5 s, "
                      f"{p.us_per_sim_s / 1e6:.3g} s per simulated second; "
                      f"{'which also agree' if p.passes else 'which do not agree'}, "
                      f"worst |z| = {p.max_abs_z:.1f})")
    else:
        ratio, paper_note = math.nan, "(the paper's settings were not run)"
    sentence = (f"{best.integrator.capitalize()} with the {best.treatment} friction treatment at "
                f"dt = {best['dt']:.3g} s reaches the reference's f_cc and E_kin within "
                f"{z_pass(cfg):.2f} combined standard errors at every N = {ns} (worst |z| = {best.max_abs_z:.1f}) at the least "
                f"cost, {best.us_per_sim_s / 1e6:.3g} ± {best.us_per_sim_s_sd / 1e6:.2g} s of wall "
                f"time per simulated second at N = {max(cfg.obs_ns)} (cases within {100 * TIE:.0f} % "
                f"of the cheapest tie, the VM's timing noise, and the tie goes to the more accurate; "
                f"the explicit shear above dt = 37 µs, where it overshoots, is not offered): "
                f"{paper_note}.")
    res = float(np.nanmedian(cases.resolution))
    sentence += (f" The comparison resolves differences of {z_pass(cfg):.2f} combined standard errors, about "
                 f"{res:.1f}× the statistical error of one paper-length (100 s) run: a setting that "
                 f"passes is consistent with the reference at that resolution, not proven equal.")
    return dict(sentence=sentence, best=best.to_dict(), ratio=ratio)


def summarise(frames: dict, cfg: StudyConfig, scale_fit_n_min: int = 30) -> dict:
    """{name: DataFrame or value} for the figures and the text."""
    from replicate.study.protocol import predict
    from replicate.study.scale import fit_exponent

    s = {}
    s["restitution"] = restitution_table(frames.get("p1_restitution", pd.DataFrame()))
    s["order"] = convergence_order(s["restitution"]) if len(s["restitution"]) else {}
    s["order_0p1"] = convergence_order(s["restitution"], "0p1") if len(s["restitution"]) else {}
    s["energy"] = energy_table(frames.get("p1_energy", pd.DataFrame()))
    s["cost"] = cost_table(frames.get("p1_cost", pd.DataFrame()))
    s["obs"] = obs_table(frames.get("p1_obs", pd.DataFrame()), cfg)
    s["cases"] = case_table(s["obs"], s["cost"], cfg)
    s["answer"] = answer(s["cases"], cfg)
    s["effect_cost"] = effect_cost_table(frames.get("p2_cost", pd.DataFrame()))
    s["effect_obs"] = effect_obs_table(frames.get("p2_obs", pd.DataFrame()))
    raw_scale = frames.get("p3_scale", pd.DataFrame())
    s["scale"] = scale_table(raw_scale)
    s["scale_fit"] = fit_exponent(raw_scale, scale_fit_n_min) if len(raw_scale) else (math.nan,) * 3
    s["camera"] = camera_table(frames.get("p4_camera", pd.DataFrame()))
    s["e2e"] = e2e_table(frames.get("p4_e2e", pd.DataFrame()))
    sweeps = frames.get("p5_sweeps", pd.DataFrame())
    if len(raw_scale) and len(sweeps) and (sweeps.get("kind") == "point").any():
        s["protocol_check"], s["protocol_full"], s["protocol_meta"] = predict(raw_scale, sweeps, cfg)
    else:
        s["protocol_check"], s["protocol_full"], s["protocol_meta"] = pd.DataFrame(), pd.DataFrame(), {}
    return s
