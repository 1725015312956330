"""The records a benchmark directory keeps beside its campaigns, and reading them back.

Its plan (``plan.json``), its wall time so far (``WALL_TIME``), the source of a rescored benchmark
(``RESCORE``), the baseline each case is diagnosed against, which cases are finished, the further
probes its diagnoses asked for and the crushes it has spent.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..store import Sweep, read_json
from .benchmark_plan import BenchmarkPlan
from .signatures import SIGNATURE_RECORD

#: a benchmark's wall time over all its runs, kept while it runs
WALL_TIME = "wall_time.json"
#: what a rescored benchmark directory records about its source
RESCORE = "rescore.json"


def saved_plan(root: str | Path) -> dict:
    """The plan a benchmark directory was run with (older directories: in benchmark.json, shared baseline)."""
    root = Path(root)
    if (root / "plan.json").exists():
        return read_json(root / "plan.json")
    return read_json(root / "benchmark.json").get("plan", {})


def case_baseline(root: str | Path, case: str, independent: bool) -> Path:
    """The baseline campaign case ``case`` is diagnosed against."""
    return Path(root) / "cases" / case / "baseline" if independent else Path(root) / "baseline"


def finished_cases(root: str | Path) -> list[dict]:
    """The cases of a benchmark whose laboratory and (independent plans) own baseline are complete:
    what an interim score may diagnose while the benchmark still runs."""
    root = Path(root)
    plan = BenchmarkPlan(**saved_plan(root))
    expected = len(plan.sizes) * plan.grains
    done = []
    for case in read_json(root / "truth" / "labels.json"):
        if not (root / "cases" / case["case"] / "lab.csv").exists():
            continue
        own = Sweep(case_baseline(root, case["case"], plan.independent))
        if plan.independent and len(own.results()) + len(own.failures()) < expected:
            continue
        done.append(case)
    return done


def further_probes_measured(root: str | Path) -> dict[str, list[float]]:
    """The further probes a benchmark's diagnoses have asked for so far (they are part of its signatures)."""
    path = Path(root) / "signatures" / SIGNATURE_RECORD
    return {k: list(v) for k, v in read_json(path).get("further_probes", {}).items()} if path.exists() else {}


def benchmark_cost(root: Path) -> dict:
    """Crushes recorded under a benchmark (the tables' rows, not the run directories: a benchmark
    resumed from committed tables holds only the runs crushed since), the hours they took (each
    crush's wall time, summed over the workers) and their engines."""
    tables = [Sweep(spec_file.parent).results() for spec_file in sorted(root.glob("**/sweep.json"))]
    tables = [t for t in tables if len(t)]
    rows = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    hours = float(rows["wall_time"].astype(float).sum()) / 3600 if "wall_time" in rows else None
    engines = sorted(set(rows["engine_version"].astype(str))) if "engine_version" in rows else []
    return {"crushes": len(rows), "crush_hours": hours, "engine": engines}
