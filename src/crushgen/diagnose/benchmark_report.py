"""The markdown report of a benchmark (``benchmark.md``): its plan, cost and provenance, the figures of
merit, the confusion matrix, every case, the signatures, the scorecard and the power curve."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..store import read_json, read_parquet, write_csv, write_text
from .benchmark_power import power_curve, power_figure, power_table
from .benchmark_records import RESCORE, WALL_TIME, benchmark_cost, saved_plan
from .benchmark_scoring import confusion, metrics, score, scorecard
from .report import markdown_table
from .signatures import SIGNATURES, signature_markdown


def _na(value):
    """A figure that could not be computed (None or NaN) reads "n/a" in the report."""
    return "n/a" if value is None or (isinstance(value, float) and np.isnan(value)) else value


def _rescore_note(root: Path) -> list[str]:
    if not (root / RESCORE).exists():
        return []
    what = read_json(root / RESCORE)
    return [f"Rescored from `{what['source']}`, crushing nothing: the same cases, baselines and signatures, with "
            "laboratory files that " + ("also record the platen travel at the peak (`travel_at_peak_mm`, fitted as "
            "the mean ln travel)." if what["lab_travel"] else "record the strengths only."), ""]


def write_benchmark_report(root: str | Path) -> Path:
    """``root/benchmark.md``: figures of merit, confusion matrix, every case, cost and provenance."""
    root = Path(root)
    scored = score(root)
    plan = saved_plan(root)
    planned = plan["cases"] if plan["fixed"] is None else len(plan["fixed"])
    # a finished benchmark's record; an interim one (still running) counts its tables so far
    finished = len(scored) == planned and (root / "benchmark.json").exists()
    running = read_json(root / WALL_TIME) if (root / WALL_TIME).exists() else {}
    meta = read_json(root / "benchmark.json") if finished else {**benchmark_cost(root), **running}
    m = metrics(scored)
    conf = confusion(scored)
    figures = pd.DataFrame(list(m.items()), columns=["figure", "value"], dtype=object).map(_na)
    cases = scored[["case", "truth", "theta_true", "call", "theta_fit", "top2"]].set_axis(
        ["case", "truth", "θ true", "call", "θ fitted", "top-2 hit"], axis=1).map(_na)
    lines = [
        "# Diagnosis benchmark on withheld effects", "",
        f"Plan: classes {', '.join(plan['sizes'])}, {plan['grains']} grains per class in the baseline, every "
        f"signature and every case; {planned} cases"
        + ("; " if len(scored) == planned else f" (**interim: {len(scored)} diagnosed so far**); ")
        + f"profile {plan['profile']}, overrides {plan['overrides']}; probes {plan['probes']}; seed {plan['seed']}; "
        f"effects {', '.join(plan['effects'] or ['all'])}. "
        + ("Every case has a baseline campaign of its own (`cases/<id>/baseline`, fresh seeds); the signatures "
           "were measured once, on `baseline/`. " if plan.get("independent") else
           "Every case is compared with the one shared baseline `baseline/` (cases not independent). ")
        + f"Cost: {meta['crushes']} crushes"
        + (f", {meta['crush_hours']:.2f} crush-hours" if meta.get("crush_hours") is not None else "")
        + (f", {meta['wall_time_s'] / 60:.0f} min wall time (every run of it, stopped or not"
           + (")" if finished else ", so far)") if meta.get("wall_time_s")
           else "")
        + f". Engine: {', '.join(meta.get('engine', ['?']))}.", "",
        *_rescore_note(root),
        markdown_table(figures, ".2f"), "",
        "Confusion matrix (rows: truth, columns: the diagnosis' call):", "",
        markdown_table(conf.rename_axis(None, axis=1).reset_index().rename(columns={"truth": "truth \\ call"})), "",
        markdown_table(cases, ".2f"), "",
    ]
    lines += ["What each effect moves at the signature baseline (mean shift over the classes at each probe, "
              "with its z; bold: |z| > 2):", "",
              signature_markdown(read_parquet(root / "signatures" / SIGNATURES)), ""]
    power = power_table(root)
    write_csv(root / "power.csv", power)
    card = scorecard(scored, power)
    write_csv(root / "scorecard.csv", card)
    lines += ["Against the targets (`scorecard.csv`; λ: the noncentrality of the gap the true effect should cause):",
              "", markdown_table(card.assign(met=card["met"].map({True: "yes", False: "no", None: "n/a"})).map(_na),
                                 ".2f"), ""]
    curve = power_curve(scored, power)
    if len(curve) and curve["cases"].sum():
        power_figure(scored, power, root / "power.png")
        lines += [
            "Power curve (`power.csv`, `power.png`): effect cases binned by the noncentrality λ of the gap their "
            "true effect should cause against the gap map's errors; `expected_detection` is the gap test's "
            "power at that λ, `detected` how often the diagnosis called a gap at all.", "",
            markdown_table(curve.map(_na), ".2f"), "",
        ]
    path = root / "benchmark.md"
    write_text(path, "\n".join(lines))
    return path
