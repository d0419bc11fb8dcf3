"""The claims table: each of the paper's claims C1–C10 checked against our numbers.

Every check reads its reference value and tolerance from
``data/paper_values.toml`` (fixed before any run, with where in the paper
each comes from) and the per-N table (one row per N, the pipeline's record
averaged over seeds, :func:`aggregate`). A check returns a :class:`Claim`:
the number we measured, its uncertainty, the verdict — ``agrees``,
``does not agree`` or ``not tested`` (the sweep lacks the N it needs, or the
claim is about the real experiment) — and what we found, in words. A claim
we do not reproduce is reported as such; nothing here adjusts a tolerance to
the data.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["Claim", "PAPER_VALUES_PATH", "load_paper_values", "aggregate", "check_claims",
           "claims_table", "AGREES", "DISAGREES", "NOT_TESTED"]

AGREES, DISAGREES, NOT_TESTED = "agrees", "does not agree", "not tested"
PAPER_VALUES_PATH = Path(__file__).resolve().parents[1] / "data" / "paper_values.toml"


@dataclass(frozen=True)
class Claim:
    """One row of the claims table."""

    id: str
    claim: str
    source: str
    paper: str          # the paper's value / statement, with our tolerance
    measured: float     # the headline number we measured (NaN if none)
    uncertainty: float  # its one-sigma error (NaN if none)
    unit: str
    verdict: str
    found: str          # what we found, in words


def load_paper_values(path=None) -> dict:
    path = Path(path) if path else PAPER_VALUES_PATH
    if not path.is_file():
        raise FileNotFoundError(f"paper values {str(path)!r} do not exist")
    return tomllib.loads(path.read_text())


# numeric columns averaged over seeds, with their errors combined
_VALUE_ERR = [("fcc", "fcc_err"), ("fcm", "fcm_err"), ("fcom", "fcom_err"),
              ("ekin", "ekin_err"), ("ekin_rot", "ekin_rot_err"),
              ("fcc_tracer", "fcc_tracer_err"), ("ekin_tracer", "ekin_tracer_err"),
              ("fcc_tracer_true", "fcc_tracer_true_err"),
              ("ekin_tracer_true", "ekin_tracer_true_err")]


def aggregate(records: pd.DataFrame) -> pd.DataFrame:
    """One row per N from one row per (N, seed).

    Values are the mean over seeds; the error is the larger of the combined
    block errors (√Σσ²/K) and the scatter between seeds (sd/√K, K ≥ 2); the
    seed scatter is kept as ``<col>_seed_sd``. Other numeric columns are
    averaged; cost columns summed where they are totals.
    """
    if records is None or len(records) == 0:
        return pd.DataFrame()
    rows = []
    for n, g in records.groupby("N", sort=True):
        row = {"N": float(n), "n_seeds": float(len(g))}
        k = len(g)
        for v, e in _VALUE_ERR:
            if v not in g:
                continue
            vals = g[v].to_numpy(float)
            errs = g[e].to_numpy(float) if e in g else np.full(k, np.nan)
            row[v] = float(np.nanmean(vals)) if np.isfinite(vals).any() else math.nan
            comb = math.sqrt(np.nansum(errs ** 2)) / k if np.isfinite(errs).any() else math.nan
            sd = float(np.nanstd(vals, ddof=1)) if np.isfinite(vals).sum() >= 2 else math.nan
            row[f"{v}_seed_sd"] = sd
            scatter = sd / math.sqrt(k) if np.isfinite(sd) else math.nan
            row[e] = float(np.nanmax([comb, scatter])) if np.isfinite([comb, scatter]).any() else math.nan
        for c in g.columns:
            if c in row or c in ("notes", "protocol", "integrator", "scene_digest", "key", "error"):
                continue
            if c.endswith("_err") and c[:-4] in row:
                continue
            col = pd.to_numeric(g[c], errors="coerce")
            if col.notna().any():
                row[c] = float(col.sum() if c in ("wall_sim_s", "wall_track_s", "wall_analysis_s",
                                                   "wall_total_s", "n_steps", "frames_tracked")
                               else col.mean())
        rows.append(row)
    return pd.DataFrame(rows)


def _sel(df, col, cond):
    s = df.loc[cond, ["N", col] + ([col + "_err"] if col + "_err" in df else [])]
    return s[np.isfinite(s[col].to_numpy(float))]


def _fmt(x, unit="", digits=3):
    return "nan" if not np.isfinite(x) else f"{x:.{digits}g}{(' ' + unit) if unit else ''}"


def _c1(df, pv):
    from analysis import fcc_sign_change

    p = pv["C1"]
    paper = f"sign change at N = {p['sign_change_n']:g} (± {p['tolerance_n']:g})"
    pos = (df["fcc"] > 0).any() if "fcc" in df else False
    neg = (df["fcc"] < 0).any() if "fcc" in df else False
    if len(df) < 5 or not (pos and neg):
        found = ("f_cc never changes sign over the N run" if len(df) >= 5 else
                 f"only {len(df)} N: too few for a sign-change fit")
        return Claim("C1", p["claim"], p["source"], paper, math.nan, math.nan, "N",
                     NOT_TESTED if len(df) < 5 else DISAGREES, found)
    try:
        est = fcc_sign_change(df)
    except ValueError as exc:
        return Claim("C1", p["claim"], p["source"], paper, math.nan, math.nan, "N", NOT_TESTED,
                     f"the sign-change fit failed: {exc}")
    x, e = est.value, est.stderr
    ok = np.isfinite(x) and abs(x - p["sign_change_n"]) <= p["tolerance_n"] + 2 * np.nan_to_num(e)
    small = df[df["N"] <= 3]
    found = (f"f_cc changes sign at N = {_fmt(x)} ± {_fmt(e)}; f_cc(N ≤ 3) = "
             + ", ".join(f"{v:+.3f}" for v in small["fcc"]) + " Hz")
    return Claim("C1", p["claim"], p["source"], paper, x, e, "N", AGREES if ok else DISAGREES, found)


def _c2(df, pv):
    p = pv["C2"]
    paper = f"|f_cc^tracer − f_cc| ≤ {p['n_sigma']:g}σ for N > {p['above_n']}"
    need = {"fcc", "fcc_tracer"}
    if not need <= set(df.columns):
        return Claim("C2", p["claim"], p["source"], paper, math.nan, math.nan, "", NOT_TESTED,
                     "no camera-side f_cc")
    hi = df[(df["N"] > p["above_n"]) & np.isfinite(df["fcc_tracer"]) & np.isfinite(df["fcc"])]
    lo = df[(df["N"] <= p["above_n"]) & np.isfinite(df["fcc_tracer"]) & np.isfinite(df["fcc"])]
    if len(hi) == 0:
        return Claim("C2", p["claim"], p["source"], paper, math.nan, math.nan, "", NOT_TESTED,
                     f"no N > {p['above_n']} in the sweep. " + p["not_tested"])
    d = (hi["fcc_tracer"] - hi["fcc"]).to_numpy(float)
    s = np.hypot(hi["fcc_tracer_err"].to_numpy(float), hi["fcc_err"].to_numpy(float))
    frac = float(np.mean(np.abs(d) <= p["n_sigma"] * np.nan_to_num(s, nan=0.0)))
    rms_hi = float(np.sqrt(np.mean(d ** 2)))
    rms_lo = (float(np.sqrt(np.mean((lo["fcc_tracer"] - lo["fcc"]).to_numpy(float) ** 2)))
              if len(lo) else math.nan)
    ok = frac >= p["min_fraction"]
    found = (f"{100 * frac:.0f} % of the {len(hi)} N > {p['above_n']} agree within "
             f"{p['n_sigma']:g}σ; rms(tracer − ensemble) = {rms_hi:.3f} Hz above, "
             f"{_fmt(rms_lo)} Hz below (more scatter below: {'yes' if rms_lo > rms_hi else 'no'}). "
             + p["not_tested"])
    return Claim("C2", p["claim"], p["source"], paper, frac, math.nan, "fraction",
                 AGREES if ok else DISAGREES, found)


def _c3(df, pv):
    p = pv["C3"]
    paper = (f"|f_cm| < {p['rotation_ratio_max']:g} f_cc in rotation; |f_cc − f_cm| ≤ "
             f"{p['coincide_tolerance_hz']:g} Hz for N > {p['coincide_above_n']}")
    d = df[np.isfinite(df["fcm"]) & np.isfinite(df["fcc"])] if "fcm" in df else df.iloc[0:0]
    rot = d[d["fcc"] > 2 * d["fcc_err"]]
    high = d[d["N"] > p["coincide_above_n"]]
    if len(rot) == 0 or len(high) == 0:
        return Claim("C3", p["claim"], p["source"], paper, math.nan, math.nan, "Hz", NOT_TESTED,
                     f"needs N in the rotation mode ({len(rot)}) and N > "
                     f"{p['coincide_above_n']} ({len(high)})")
    ratio = (rot["fcm"].abs() / rot["fcc"]).to_numpy(float)
    diff = (high["fcc"] - high["fcm"]).abs().to_numpy(float)
    sig = np.hypot(high["fcc_err"], high["fcm_err"]).to_numpy(float)
    ok_rot = bool(np.all(ratio < p["rotation_ratio_max"]))
    ok_high = bool(np.all(diff <= p["coincide_tolerance_hz"] + 2 * np.nan_to_num(sig)))
    k = int(np.argmax(diff))
    found = (f"rotation mode (N = {', '.join(str(int(n)) for n in rot['N'])}): |f_cm|/f_cc ≤ "
             f"{ratio.max():.2f}; N > {p['coincide_above_n']}: max |f_cc − f_cm| = "
             f"{diff[k]:.4f} ± {sig[k]:.4f} Hz")
    return Claim("C3", p["claim"], p["source"], paper, float(diff[k]), float(sig[k]), "Hz",
                 AGREES if (ok_rot and ok_high) else DISAGREES, found)


def _c4(df, pv):
    p = pv["C4"]
    fd = p["f_d_hz"]
    paper = f"f_com = {fd:g} Hz (± {100 * p['relative_tolerance']:g} %) for every N"
    d = df[np.isfinite(df["fcom"])] if "fcom" in df else df.iloc[0:0]
    if len(d) == 0:
        return Claim("C4", p["claim"], p["source"], paper, math.nan, math.nan, "Hz", NOT_TESTED,
                     "no centre-of-mass frequency")
    dev = (d["fcom"] - fd).abs().to_numpy(float)
    err = np.nan_to_num(d["fcom_err"].to_numpy(float))
    ok = bool(np.all(dev <= p["relative_tolerance"] * fd + 2 * err))
    k = int(np.argmax(dev - 2 * err))
    bad = d[dev > p["relative_tolerance"] * fd + 2 * err]
    found = (f"f_com from {d['fcom'].min():.3f} to {d['fcom'].max():.3f} Hz; worst N = "
             f"{int(d['N'].iloc[k])}: {d['fcom'].iloc[k]:.3f} ± {err[k]:.3f} Hz"
             + (f"; off for N = {', '.join(str(int(n)) for n in bad['N'])}" if len(bad) else ""))
    return Claim("C4", p["claim"], p["source"], paper, float(d["fcom"].iloc[k]), float(err[k]),
                 "Hz", AGREES if ok else DISAGREES, found)


def _c5(df, pv):
    p = pv["C5"]
    paper = f"f_cc, f_cm in [f_hyp^rlp, f_hyp^cub] ± {p['tolerance_hz']:g} Hz for N > {p['above_n']}"
    d = df[df["N"] > p["above_n"]]
    if len(d) == 0:
        return Claim("C5", p["claim"], p["source"], paper, math.nan, math.nan, "Hz", NOT_TESTED,
                     f"no N > {p['above_n']} in the sweep")
    worst, worst_err, parts, ok = 0.0, math.nan, [], True
    for _, r in d.iterrows():
        lo, hi = min(r["fhyp_rlp"], r["fhyp_cub"]), max(r["fhyp_rlp"], r["fhyp_cub"])
        for col in ("fcc", "fcm"):
            v, e = r[col], np.nan_to_num(r[col + "_err"])
            out = max(lo - v, v - hi, 0.0)
            if out > p["tolerance_hz"] + 2 * e:
                ok = False
            if out >= worst:
                worst, worst_err = out, e
        parts.append(f"N = {int(r['N'])}: f_cc = {r['fcc']:+.3f}, f_cm = {r['fcm']:+.3f}, "
                     f"f_hyp = [{lo:+.3f}, {hi:+.3f}] Hz")
    found = "; ".join(parts)
    return Claim("C5", p["claim"], p["source"], paper, worst, worst_err, "Hz outside band",
                 AGREES if ok else DISAGREES, found)


def _c6(df, pv):
    p = pv["C6"]
    paper = (f"P(r=0)/P_max < {p['centre_ratio_max']:g} at N = 1; r95(1) > r95(3); r95 ∝ N "
             f"for 3 ≤ N ≤ {p['linear_n_max']}")
    by_n = df.set_index("N")
    if 1 not in by_n.index or 3 not in by_n.index:
        return Claim("C6", p["claim"], p["source"], paper, math.nan, math.nan, "", NOT_TESTED,
                     "needs N = 1 and N = 3 in the sweep")
    ratio = float(by_n.loc[1, "centre_density_ratio"])
    r1, r3 = float(by_n.loc[1, "r95_m"]), float(by_n.loc[3, "r95_m"])
    lin = df[(df["N"] >= 3) & (df["N"] <= p["linear_n_max"])]
    corr = (float(np.corrcoef(lin["N"], lin["r95_m"])[0, 1]) if len(lin) >= 3 else math.nan)
    ok = ratio < p["centre_ratio_max"] and r1 > r3 and (np.isfinite(corr) and corr >= p["linear_r_min"])
    found = (f"N = 1: centre/peak density {ratio:.2f}; r95 = {1e3 * r1:.1f} mm (N = 1), "
             f"{1e3 * r3:.1f} mm (N = 3); Pearson r of r95 vs N over 3…{p['linear_n_max']}: "
             f"{_fmt(corr)} ({len(lin)} N)")
    return Claim("C6", p["claim"], p["source"], paper, ratio, math.nan, "P(0)/P_max",
                 AGREES if ok else DISAGREES, found)


def _c7(df, pv):
    p = pv["C7"]
    paper = (f"≥ {p['min_rings']} rings, trough/peak < {p['max_contrast']:g} for N > "
             f"{p['rings_above_n']}; E_kin({p['frozen_n']}) < {p['frozen_ekin_fraction']:g} max")
    hi = df[df["N"] > p["rings_above_n"]]
    if len(hi) == 0 or p["frozen_n"] not in set(df["N"].astype(int)):
        return Claim("C7", p["claim"], p["source"], paper, math.nan, math.nan, "", NOT_TESTED,
                     f"needs N > {p['rings_above_n']} and N = {p['frozen_n']} in the sweep")
    rings_ok = bool(np.all((hi["n_rings"] >= p["min_rings"])
                           & (np.nan_to_num(hi["ring_contrast"], nan=1.0) < p["max_contrast"])))
    e78 = float(df.loc[df["N"] == p["frozen_n"], "ekin"].iloc[0])
    frac = e78 / float(df["ekin"].max())
    low = df[df["N"] <= 40]
    found = ("N > %d: rings %s, trough/peak %s; N ≤ 40: rings %s; E_kin(%d)/max = %.2f. "
             "Hypocycloid paths: see Fig. 5 (not a number)" % (
                 p["rings_above_n"], ", ".join(str(int(x)) for x in hi["n_rings"]),
                 ", ".join(_fmt(x, digits=2) for x in hi["ring_contrast"]),
                 ", ".join(str(int(x)) for x in low["n_rings"]), p["frozen_n"], frac))
    ok = rings_ok and frac < p["frozen_ekin_fraction"]
    return Claim("C7", p["claim"], p["source"], paper, float(hi["ring_contrast"].max()), math.nan,
                 "trough/peak", AGREES if ok else DISAGREES, found)


def _c8(df, pv):
    from analysis import phase_boundaries

    p = pv["C8"]
    paper = "dE/dN: 0 → > 0 → ≤ 0"
    if len(df) < 9:
        return Claim("C8", p["claim"], p["source"], paper, math.nan, math.nan, "", NOT_TESTED,
                     f"{len(df)} N: a 3-segment fit needs at least 9")
    try:
        pb = phase_boundaries(df, "ekin", "ekin_err")
    except ValueError as exc:
        return Claim("C8", p["claim"], p["source"], paper, math.nan, math.nan, "", NOT_TESTED,
                     f"fit failed: {exc}")
    s, se = pb.slopes * 1e6, pb.slopes_err * 1e6
    found = (f"breakpoints N = {pb.boundaries[0]:.1f} ± {pb.boundaries_err[0]:.1f} and "
             f"{pb.boundaries[1]:.1f} ± {pb.boundaries_err[1]:.1f}; slopes "
             + ", ".join(f"{a:+.4f} ± {b:.4f}" for a, b in zip(s, se)) + " µJ per sphere"
             + (f" ({pb.note})" if pb.note else ""))
    return Claim("C8", p["claim"], p["source"], paper, float(pb.boundaries[0]),
                 float(pb.boundaries_err[0]), "N (1st break)",
                 AGREES if pb.matches_paper else DISAGREES, found)


def _c9(df, pv):
    p = pv["C9"]
    paper = f"E_kin^tracer > E_kin for ≥ {100 * p['min_fraction']:.0f} % of N"
    d = df[np.isfinite(df.get("ekin_tracer", pd.Series(dtype=float)))] if "ekin_tracer" in df else df.iloc[0:0]
    if len(d) == 0:
        return Claim("C9", p["claim"], p["source"], paper, math.nan, math.nan, "", NOT_TESTED,
                     "no camera-side E_kin")
    above = (d["ekin_tracer"] > d["ekin"]).to_numpy()
    frac = float(above.mean())
    ratio = (d["ekin_tracer"] / d["ekin"]).to_numpy(float)
    rel_hi = d[d["N"] > 57]
    rel_lo = d[d["N"] <= 35]
    sc = lambda g: float(np.nanmedian(np.abs(g["ekin_tracer"] - g["ekin"]) / g["ekin"])) if len(g) else math.nan
    noise = float(np.nanmedian(d["ekin_bias_noise"] / d["ekin"])) if "ekin_bias_noise" in d else math.nan
    found = (f"tracer above the ensemble for {above.sum()} of {len(d)} N; ratio tracer/ensemble "
             f"{np.nanmin(ratio):.2f}…{np.nanmax(ratio):.2f} (median {np.nanmedian(ratio):.2f}); "
             f"median |rel. difference| N > 57: {_fmt(sc(rel_hi), digits=2)}, N ≤ 35: "
             f"{_fmt(sc(rel_lo), digits=2)}; tracker noise alone adds a median "
             f"{_fmt(100 * noise, digits=2)} % of E_kin")
    return Claim("C9", p["claim"], p["source"], paper, frac, math.nan, "fraction",
                 AGREES if frac >= p["min_fraction"] else DISAGREES, found)


def _c10(scene, pv, e_value=None, restitution=None):
    p = pv["C10"]
    paper = f"e = {p['e']:g} ± {p['tolerance']:g} at {p['speed_m_s']:g} m/s"
    if restitution is not None:  # computed by the sweep (replicate.sweep.load_restitution)
        e_value = restitution["e"]
    if e_value is None:
        from sim.restitution import restitution

        e_value = restitution(p["speed_m_s"], scene=scene)
    other = "literal" if scene.contact.normal_force == "clipped" else "clipped"
    try:
        from sim.restitution import restitution as _e

        e_other = restitution["e_other"] if restitution is not None else _e(
            p["speed_m_s"], scene=scene.replace(**{"contact.normal_force": other}))
    except Exception:  # noqa: BLE001 - the other reading is a side note only
        e_other = math.nan
    ok = abs(e_value - p["e"]) <= p["tolerance"]
    found = (f"e = {e_value:.4f} with normal_force = '{scene.contact.normal_force}' (the run's); "
             f"{e_other:.4f} with '{other}'")
    return Claim("C10", p["claim"], p["source"], paper, float(e_value), math.nan, "",
                 AGREES if ok else DISAGREES, found)


def check_claims(table: pd.DataFrame, scene, paper_values: dict | None = None,
                 restitution: dict | None = None) -> list[Claim]:
    """All ten claims from the per-N table (see :func:`aggregate`) and the run's scene.

    ``restitution``: C10's impacts as the sweep computed them
    (:func:`replicate.sweep.load_restitution`); None computes them here.
    """
    pv = paper_values or load_paper_values()
    df = table.sort_values("N").reset_index(drop=True) if len(table) else table
    out = []
    for f in (_c1, _c2, _c3, _c4, _c5, _c6, _c7, _c8, _c9):
        cid = f.__name__[1:].upper()
        try:
            out.append(f(df, pv) if len(df) else Claim(
                cid, pv[cid]["claim"], pv[cid]["source"], "", math.nan, math.nan, "", NOT_TESTED,
                "no results"))
        except (KeyError, ValueError, IndexError) as exc:
            out.append(Claim(cid, pv[cid]["claim"], pv[cid]["source"], "", math.nan, math.nan, "",
                             NOT_TESTED, f"check could not run: {type(exc).__name__}: {exc}"))
    out.append(_c10(scene, pv, restitution=restitution))
    return out


def claims_table(claims: list[Claim]) -> pd.DataFrame:
    return pd.DataFrame([asdict(c) for c in claims])
