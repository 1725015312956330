"""How detectable each case's true effect was, and the power curve and figure that read the diagnosis
against it.

A case's detectability is the noncentrality λ of the gap its effect should cause against the errors of
its own gap map (:func:`power_table`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sps

from ..store import read_json, read_parquet
from .benchmark_records import case_baseline, saved_plan
from ..analysis.strength_data import from_csv, from_sweep
from .explain import signed_fit_vector
from .gap import ALPHA, gap_map
from .signature_model import Signature
from .signatures import SIGNATURES

#: noncentrality bins of the power curve: below detection, marginal, detectable, strong
POWER_BINS = (0.0, 4.0, 12.0, 30.0, np.inf)


def power_table(root: str | Path) -> pd.DataFrame:
    """Per case, how detectable its true effect was: the noncentrality of the gap it should cause.

    λ = Σ Δ(θ_true)² / (se_gap² + se_Δ²) over the fit statistics, with Δ the effect's measured
    signature at the true θ and se_gap the errors of the case's own gap map; the gap test then
    detects it with probability P(χ²_k(λ) > its 5 % critical value).  Observed χ² is the null
    model's, what the test saw.  A case without an effect (null, outside) has no λ.
    """
    root = Path(root)
    labels = read_json(root / "truth" / "labels.json")
    diagnosed = read_json(root / "diagnoses.json")
    signatures = read_parquet(root / "signatures" / SIGNATURES)
    independent = saved_plan(root).get("independent", False)  # older directories: one shared baseline
    rows = []
    for case in (c for c in labels if c["case"] in diagnosed):
        baseline = from_sweep(case_baseline(root, case["case"], independent))
        gap = gap_map(baseline, from_csv(root / "cases" / case["case"] / "lab.csv"))
        g, se, keys, _ = signed_fit_vector(gap, gap.sizes, signatures, [case["effect"]] if case["effect"] else [])
        k, crit = len(g), float(sps.chi2.isf(ALPHA, len(g)))
        row = {"case": case["case"], "truth": case["truth"], "theta": case["theta"], "statistics": k,
               "observed_chi2": float(np.sum(g**2 / se**2)), "noncentrality": None, "detection_power": None}
        if case["effect"]:
            sig = Signature.of_effect(signatures, case["effect"], keys)
            lam = float(np.sum(sig.delta(case["theta"]) ** 2 / (se**2 + sig.se(case["theta"]) ** 2)))
            row.update(noncentrality=lam, detection_power=float(sps.ncx2.sf(crit, k, lam)))
        rows.append(row)
    return pd.DataFrame(rows)


def power_curve(scored: pd.DataFrame, power: pd.DataFrame) -> pd.DataFrame:
    """Effect cases binned by noncentrality: expected and observed detection, top-1 and top-2 hits."""
    cases = scored.merge(power[["case", "noncentrality", "detection_power"]], on="case")
    cases = cases[cases["noncentrality"].notna()].copy()
    cases["bin"] = pd.cut(cases["noncentrality"].astype(float), list(POWER_BINS), right=False)
    rows = []
    for interval, grp in cases.groupby("bin", observed=False):
        rows.append({"noncentrality": f"{interval.left:g}-{interval.right:g}", "cases": len(grp),
                     "expected_detection": grp["detection_power"].mean() if len(grp) else None,
                     "detected": (grp["call"] != "null").mean() if len(grp) else None,
                     "top1": grp["top1"].mean() if len(grp) else None,
                     "top2": grp["top2"].mean() if len(grp) else None})
    return pd.DataFrame(rows)


def power_figure(scored: pd.DataFrame, power: pd.DataFrame, path: Path) -> None:
    """Draw every effect case's detection and top-1 hit against the noncentrality λ of its true effect,
    beside the detection the gap test is expected to have at that λ.

    Parameters
    ----------
    scored : pandas.DataFrame
        The scored cases (:func:`~crushgen.diagnose.benchmark_scoring.score`).
    power : pandas.DataFrame
        Their detectability (:func:`power_table`).
    path : Path
        The PNG file to write.
    """
    from ..canvas import new_figure, save_png

    cases = scored.merge(power, on=["case", "truth"])
    cases = cases[cases["noncentrality"].notna()].sort_values("noncentrality")
    fig, (ax,) = new_figure(width=7.5, height=4.2, ncols=1)
    lam = np.maximum(cases["noncentrality"].astype(float), 0.05)
    ax.plot(lam, cases["detection_power"], "-", color="0.5", label="expected detection P(χ² > crit)")
    for hit, marker, y, label in ((cases["call"] != "null", "o", 1.08, "gap detected"),
                                  (cases["top1"].astype(bool), "*", 1.16, "effect named (top-1)")):
        ax.plot(lam[hit], np.full(int(hit.sum()), y), marker, color="#1f4e79", linestyle="none", label=label)
        ax.plot(lam[~hit], np.full(int((~hit).sum()), y - 1.2), marker, color="#d62728", linestyle="none",
                markerfacecolor="none")
    ax.set(xscale="log", xlabel="noncentrality λ of the true effect", ylabel="probability / hit (filled) or miss (open)",
           title="Benchmark cases against the strength of their effect", ylim=(-0.2, 1.25))
    ax.legend(fontsize="x-small", loc="center left")
    save_png(fig, path)
