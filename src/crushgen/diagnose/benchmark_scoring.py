"""Scoring a benchmark: each case's diagnosis joined with its hidden label, the figures of merit over
the cases, and the scorecard that judges them against their targets."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from scipy import stats as sps

from ..store import read_json
from .benchmark_plan import OUTSIDE, outside_kind

#: an effect named alone with at least this Akaike weight is a confident call
CONFIDENT = 0.9
#: the noncentrality from which an effect counts as strong (issue 14's done-when lines)
STRONG = 12.0


def score(root: str | Path) -> pd.DataFrame:
    """Join the diagnoses with the hidden labels: one row per case."""
    root = Path(root)
    labels = read_json(root / "truth" / "labels.json")
    calls = read_json(root / "diagnoses.json")
    rows = []
    for case in labels:
        if case["case"] not in calls:  # not finished yet (an interim score)
            continue
        d = calls[case["case"]]
        truth = case["truth"]
        # the truth's own single-effect fit where recorded (diagnoses before it: the chosen one's θ only)
        est = d.get("theta_single", d["theta"]).get(truth) if case["effect"] else None
        ci = d.get("theta_ci95", {}).get(truth) if case["effect"] else None
        named = d.get("named", [d["call"]])  # diagnoses written before set verdicts name one call
        alone = named[0] if len(named) == 1 else None
        rows.append({
            "case": case["case"], "truth": truth, "kind": outside_kind(case), "theta_true": case["theta"],
            "call": d["call"],
            "top1": d["call"] == truth, "top2": truth in d["top2"] or truth in d["call"].split("+"),
            "in_named_set": truth in named or any(truth in n.split("+") for n in named),
            "named_alone": named == [truth],
            "theta_fit": est, "theta_error": None if est is None else est - case["theta"],
            "theta_covered": None if ci is None else bool(ci[0] <= case["theta"] <= ci[1]),
            # one effect named with Akaike weight ≥ CONFIDENT that is not the truth
            "confident_wrong": bool(alone not in (None, "null", OUTSIDE, truth) and "+" not in alone
                                    and d.get("weights", {}).get(alone, 0.0) >= CONFIDENT),
        })
    return pd.DataFrame(rows)


def metrics(scored: pd.DataFrame) -> dict:
    """Accuracy, false alarms, out-of-library calls and θ recovery of scored cases."""
    by = lambda kind: scored[scored["truth"] == kind]  # noqa: E731
    effect_cases = scored[~scored["truth"].isin(["null", OUTSIDE])]
    hit = effect_cases[effect_cases["top1"]]
    rel = (hit["theta_error"].abs() / hit["theta_true"].abs()) if len(hit) else pd.Series(dtype=float)
    return {
        "cases": len(scored),
        "top1": float(scored["top1"].mean()),
        "top2": float(scored["top2"].mean()),
        "top1_effect_cases": float(effect_cases["top1"].mean()) if len(effect_cases) else None,
        "truth_in_named_set": float(effect_cases["in_named_set"].mean()) if len(effect_cases) else None,
        "named_alone": float(effect_cases["named_alone"].mean()) if len(effect_cases) else None,
        "false_alarm_rate": float((by("null")["call"] != "null").mean()) if len(by("null")) else None,
        "null_cases": len(by("null")),
        "outside_called_unexplained": float((by(OUTSIDE)["call"] == OUTSIDE).mean()) if len(by(OUTSIDE)) else None,
        "outside_cases": len(by(OUTSIDE)),
        **{f"outside_{kind}_called_unexplained": float((sub["call"] == OUTSIDE).mean())
           for kind, sub in by(OUTSIDE).groupby("kind")},
        "theta_rel_error_median": float(rel.median()) if len(rel) else None,
        "theta_covered_named": _share(effect_cases.loc[effect_cases["in_named_set"], "theta_covered"]),
        "confident_wrong": float(effect_cases["confident_wrong"].mean()) if len(effect_cases) else None,
    }


def _share(flags: pd.Series) -> float | None:
    """The share of True among the recorded (not None) flags; None when none is recorded."""
    flags = flags.dropna()
    return float(flags.astype(bool).mean()) if len(flags) else None


def scorecard(scored: pd.DataFrame, power: pd.DataFrame) -> pd.DataFrame:
    """The benchmark against its targets: one row per figure, with its value, its target, the cases it
    is measured on and whether it is met (None: no case to measure it on)."""
    m = metrics(scored)  # the figures it already computes, judged here against their targets
    figures = ["noncentrality", "observed_chi2", "statistics"]
    cases = scored.drop(columns=[c for c in figures if c in scored]).merge(power[["case", *figures]], on="case",
                                                                             how="left")
    effect = cases[~cases["truth"].isin(["null", OUTSIDE])]
    strong = effect[effect["noncentrality"].astype(float) >= STRONG]
    null = cases[cases["truth"] == "null"]
    outside = cases[cases["truth"] == OUTSIDE]
    named = effect[effect["in_named_set"]]
    rows = []

    def row(figure, value, target, n, met):
        rows.append({"figure": figure, "value": value, "target": target, "cases": n,
                     "met": None if value is None or n == 0 else bool(met)})

    fa = m["false_alarm_rate"]
    row("null cases: false alarms", fa, "≤ 0.10", len(null), fa is not None and fa <= 0.10)
    if len(null):
        # the sum of independent χ²_k is χ² with Σk degrees of freedom: the mean's 95 % range
        dof, n = float(null["statistics"].sum()), len(null)
        lo, hi = sps.chi2.ppf(0.025, dof) / n, sps.chi2.ppf(0.975, dof) / n
        mean = float(null["observed_chi2"].mean())
        row("null cases: mean χ² of the gap", mean, f"{lo:.1f}-{hi:.1f} (95 % range, mean k = {dof / n:.1f})", n,
            lo <= mean <= hi)
    else:
        row("null cases: mean χ² of the gap", None, "inside its 95 % range", 0, False)
    in_set = float(strong["in_named_set"].mean()) if len(strong) else None
    row(f"effect cases with λ ≥ {STRONG:g}: truth in the named set", in_set, "≥ 0.90", len(strong),
        in_set is not None and in_set >= 0.90)
    alone = float(strong["named_alone"].mean()) if len(strong) else None
    row(f"effect cases with λ ≥ {STRONG:g}: truth named alone", alone, "≥ 0.70", len(strong),
        alone is not None and alone >= 0.70)
    wrong = m["confident_wrong"]
    row(f"effect cases: a confident wrong call (one effect, weight ≥ {CONFIDENT:g}, not the truth)", wrong, "≤ 0.10",
        len(effect), wrong is not None and wrong <= 0.10)
    caught = m["outside_called_unexplained"]
    row("out-of-library cases: called unexplained (in sample or by the held-out classes)", caught, "≥ 0.60",
        len(outside), caught is not None and caught >= 0.60)
    covered = m["theta_covered_named"]
    row("named cases: θ's 95 % interval covers the truth", covered, "≥ 0.85",
        int(named["theta_covered"].notna().sum()), covered is not None and covered >= 0.85)
    return pd.DataFrame(rows)


def confusion(scored: pd.DataFrame) -> pd.DataFrame:
    return pd.crosstab(scored["truth"], scored["call"], dropna=False)
