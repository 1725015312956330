"""Stop rules replayed on recorded crushes: where each rule would have ended a crush, and what that does
to σ0, m and the failure modes (issue 8's step economy).

A library module of the benchmark scripts (no command line of its own): ``performance.py`` replays
its crushes and whole campaigns with it, ``approach.py`` finds recorded crushes with it.

    python benchmarks/performance.py --replay DIR [--replay-name N] [--replay-modes]

The trajectory up to a stop does not depend on the rule, so replaying a platen table at the deck's
chunk ends reproduces where LAMMPS would have stopped, up to the end of the recording.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from crushgen.config import LoadingConfig
from crushgen.store import LOAD_CELL, PLATEN_TABLE, RunDir, as_run, tree_runs
from crushgen.postproc.fragments import FragmentHistory
from provenance import write_record, write_page


#: (stop_drop, stop_travel, stop_broken): crushgen's default, the strength-only setting, then other drops and guards
_LOADING = LoadingConfig()
DEFAULT = (_LOADING.stop_drop, _LOADING.stop_travel, _LOADING.stop_broken)
STOP_RULES = [DEFAULT, (0.6, 0.01, 0.15), (0.5, 0.01, 0.15), (0.6, 0.01, 0.02), (0.7, 0.01, 0.15)]


def largest(history: FragmentHistory, step: int) -> float:
    """Mass share of the largest fragment at ``step``."""
    return float(history.at(step)["mass_fraction"].max())


def replay_stop_rules(run_dirs: list, rules=STOP_RULES) -> dict:
    """Where other stop rules would have ended each recorded crush (the trajectory up to a stop does not
    depend on the rule, so replaying the platen table at the deck's chunk ends is exact up to the end of
    the recorded table; a rule that would have run longer than the crush did is reported as such).

    A rule is (drop, travel past the peak, broken bonds) or, with a fourth element ``split``, a split-aware
    rule: it stops early only once the grain has also split (its largest fragment holds less than
    ``split`` of the mass), and otherwise at crushgen's default rule (``DEFAULT``).
    """
    from crushgen.postproc.crush import force_displacement

    rows = []
    for d in map(as_run, run_dirs):
        try:
            table = force_displacement(d)
            manifest = d.manifest()
        except (OSError, ValueError):
            continue
        deck, n_bonds = manifest["deck"], manifest["grain"]["bonds"]
        step, travel = table["step"].to_numpy(), table["travel"].to_numpy()
        F = table["F_top"].to_numpy()  # what the deck's rule watches (the moving platen)
        crushing = table[LOAD_CELL].to_numpy()  # what the result reports (the support)
        broken = table["broken"].to_numpy()
        gap, chunk, max_travel = deck["gap0"], deck["chunk"], deck["max_travel"]
        i_peak = int(crushing.argmax())
        history = None  # the bond graph, read only when a split-aware rule needs it
        for rule in rules:
            drop, past, need = rule[:3]
            split = rule[3] if len(rule) > 3 else None
            if split is not None and history is None:
                history = FragmentHistory(d.path)
            peak = peak_travel = 0.0
            stop, beyond = len(step) - 1, True

            def holds(i, drop, past, need):
                return (travel[i] - peak_travel > past * gap and F[i] < drop * peak
                        and broken[i] >= math.ceil(need * n_bonds))

            for i in np.flatnonzero(step % chunk == 0):
                if step[i] == 0:
                    continue
                if F[i] > peak:
                    peak, peak_travel = F[i], travel[i]
                if split is None:
                    done = holds(i, drop, past, need)
                else:  # early once split, else crushgen's default rule
                    done = (holds(i, drop, past, need) and largest(history, int(step[i])) < split) or holds(i, *DEFAULT)
                if travel[i] > max_travel or done:
                    stop, beyond = i, False
                    break
            rows.append({"run_dir": str(d.path), "rule": list(rule), "steps": int(step[stop]), "beyond_table": beyond,
                         "size_class": manifest.get("size_class"), "gap0": gap, "spheres": manifest["grain"]["spheres"],
                         "peak_force": float(crushing[: stop + 1].max()),
                         "ratio": float(step[stop] / max(1, step[i_peak])),
                         "peak_kept": bool(crushing[: stop + 1].max() >= crushing[i_peak]),
                         "peak_ratio": float(crushing[: stop + 1].max() / crushing[i_peak])})
    summary = []
    for rule in rules:
        rs = [r for r in rows if tuple(r["rule"]) == rule]
        if rs:
            summary.append({"stop_drop": rule[0], "stop_travel": rule[1], "stop_broken": rule[2],
                            "split": rule[3] if len(rule) > 3 else None, "runs": len(rs),
                            "mean_ratio": float(np.mean([r["ratio"] for r in rs])),
                            "median_ratio": float(np.median([r["ratio"] for r in rs])),
                            "max_ratio": float(np.max([r["ratio"] for r in rs])),
                            "beyond_table": sum(r["beyond_table"] for r in rs),
                            "peak_kept": sum(r["peak_kept"] for r in rs),
                            "peak_lost_1pct": sum(r["peak_ratio"] < 0.99 for r in rs),
                            "worst_peak_ratio": float(np.min([r["peak_ratio"] for r in rs]))})
    return {"rules": summary, "per_run": rows}


#: a class needs this many crushes for a Weibull fit in the replay
MIN_GRAINS = 8
#: rules replayed on a whole campaign: the default, the economical ones of the quick run, and stricter guards
CAMPAIGN_RULES = [DEFAULT, (0.5, 0.03, 0.02), (0.5, 0.01, 0.02), (0.5, 0.01, 0.05), (0.5, 0.01, 0.1),
                  (0.5, 0.01, 0.15), (0.6, 0.01, 0.02), (0.6, 0.01, 0.1), (0.6, 0.01, 0.15), (0.6, 0.01, 0.2),
                  (0.7, 0.01, 0.02), (0.7, 0.01, 0.15),
                  # split-aware: early once the largest fragment is below Mode III's grinding share (75 %) or half
                  (0.6, 0.01, 0.02, 0.75), (0.6, 0.01, 0.15, 0.75), (0.5, 0.01, 0.02, 0.75), (0.6, 0.01, 0.02, 0.5)]


def recorded_crushes(root: Path) -> list[RunDir]:
    """Every run under ``root`` (a sweep, a calibration, a study) that keeps its platen table: a run
    directory with one, or a packed run of a light copy made with ``--curves``."""
    return [run for run in tree_runs(root) if (run / PLATEN_TABLE).is_file() or run.kept_curve() is not None]


def replay_campaign(root: Path, results: Path, name: str = "stop_rules", modes: bool = False) -> dict:
    """Replay stop rules on every crush under ``root`` (any sweep or benchmark directory) and write
    ``stop_rules.json`` and ``.md``: how many steps each rule saves and how many peaks it would lose."""
    dirs = recorded_crushes(root)
    # the rule the crushes ran with comes first: the reference every other rule is judged against
    ran = {tuple(d.manifest()["config"]["loading"][k] for k in ("stop_drop", "stop_travel", "stop_broken"))
           for d in dirs}
    own = sorted(ran)[0]
    replay = replay_stop_rules(dirs, [own, *[r for r in CAMPAIGN_RULES if r != own]])
    report = {"root": str(root), "crushes": len(dirs), "engine": engine_of(dirs), **replay,
              "weibull": weibull_by_rule(replay["per_run"])}
    report["weibull_summary"] = weibull_summary(report["weibull"])
    if modes:
        report["modes"] = modes_by_rule(replay["per_run"])
    results.mkdir(parents=True, exist_ok=True)
    # the per-crush rows stay out of the file (thousands of crushes × rules); the run directories hold them
    write_record(results / f"{name}.json", {k: v for k, v in report.items() if k != "per_run"})
    L = [f"# Stop rules replayed on {len(dirs)} recorded crushes", "",
         (f"Crushes: every run directory under `{root}` (engine {report['engine']}). They ran with the rule of the first "
         f"row{'' if len(ran) == 1 else f' (and {len(ran) - 1} other rule(s))'}, so 'peak kept' is judged against the largest "
         "support force up to that rule's stop; a rule that stops later than the recording cannot be judged and is "
         "counted as running past it."), "",
         *replay_table(replay["rules"])]
    if report["weibull"]:
        spheres = sorted({r["spheres"] for r in replay["per_run"]})
        L += ["", (f"What each rule does to the statistics the study compares ({spheres[0]}-{spheres[-1]} spheres; "
              "σ = F/d², F the support's largest force up to the stop, d the gap at first contact; σ0 and m from the "
              "Weibull plot, Eq. 17, rank estimator, per campaign and class of at least "
              f"{MIN_GRAINS} crushes), against the first rule's:"), "",
              ("| rule (x, y, z) | classes | σ0 / first rule's: mean | min | max | classes off by > 3 % "
              "| m / first rule's: mean | min |"), "|---|---|---|---|---|---|---|---|"]
        for w in report["weibull_summary"]:
            L.append(f"| {rule_label(w['rule'])} | {w['groups']} | {w['sigma0_ratio_mean']:.3f} "
                     f"| {w['sigma0_ratio_min']:.3f} | {w['sigma0_ratio_max']:.3f} | {w['sigma0_off_3pct']} "
                     f"| {w['m_ratio_mean']:.3f} | {w['m_ratio_min']:.3f} |")
        if len({w["campaign"] for w in report["weibull"]}) == 1:
            L += ["", "| rule (x, y, z) | class | grains | σ0 (MPa) | σ0 / first rule's | m | m / first rule's |",
                  "|---|---|---|---|---|---|---|"]
            for w in report["weibull"]:
                L.append(f"| {rule_label(w['rule'])} | {w['size_class']} | {w['grains']} "
                         f"| {w['sigma0'] / 1e6:.2f} | {w['sigma0_ratio']:.3f} | {w['m']:.2f} | {w['m_ratio']:.3f} |")
    if report.get("modes"):
        L += ["", "Failure modes as each rule would see them (default `ModeCriteria`: the curve up to the stop, the "
              "fragments at the stop; crushes a rule would run past the recording left out):", "",
              "| rule (x, y, z) | crushes | Mode I | II | III | fragment vote I |", "|---|---|---|---|---|---|"]
        for m in report["modes"]:
            n = m["I"] + m["II"] + m["III"]
            L.append(f"| {rule_label(m['rule'])} | {n} | {m['I']} ({m['I'] / n:.0%}) "
                     f"| {m['II']} | {m['III']} | {m['fragments_I']} |")
    write_page(results / f"{name}.md", "\n".join(L) + "\n")
    print("\n".join(L))
    return report


def modes_by_rule(per_run: list[dict]) -> list[dict]:
    """Failure modes (crushgen.analysis.modes, default criteria) as each replayed rule would see them: the curve up
    to its stop and the fragments at its stop step.  The study's Fig. 10 compares these frequencies."""
    from crushgen.postproc.crush import force_displacement
    from crushgen.postproc.fragments import fragment_summary
    from crushgen.analysis.modes import ModeCriteria, classify, curve_features, votes

    c = ModeCriteria()
    counts: dict[tuple, dict] = {}
    runs: dict[str, tuple] = {}  # each run's platen table and bond graph, read once for all its rules
    for r in per_run:
        if r["beyond_table"]:
            continue
        d = r["run_dir"]
        if d not in runs:
            runs[d] = (force_displacement(d), FragmentHistory(d))
        t, history = runs[d]
        last = int(t["step"].iloc[-1])
        upto = t[t["step"] <= r["steps"]]
        features = curve_features(upto["travel"], upto[LOAD_CELL], c)
        features.update(fragment_summary(history.at(None if r["steps"] >= last else r["steps"]),
                                         c.min_spheres, c.min_mass))
        mode = classify(features, c)
        row = counts.setdefault(tuple(r["rule"]), {"rule": list(r["rule"]), "I": 0, "II": 0, "III": 0, "fragments_I": 0})
        row[mode] += 1
        row["fragments_I"] += votes(features, c)["fragments"] == "I"
    return list(counts.values())


def weibull_by_rule(per_run: list[dict]) -> list[dict]:
    """σ0 and m per size class under each replayed rule, with their ratios to the first rule's."""
    from crushgen.analysis.weibull import linear_fit

    groups: dict[tuple, list[float]] = {}
    for r in per_run:
        if r.get("size_class"):
            key = (tuple(r["rule"]), str(Path(r["run_dir"]).parent), r["size_class"])
            groups.setdefault(key, []).append(r["peak_force"] / r["gap0"] ** 2)
    rules = list(dict.fromkeys(k[0] for k in groups))
    out = []
    for (rule, campaign, size), sigma in groups.items():
        if len(sigma) < MIN_GRAINS:
            continue
        fit, first = linear_fit(sigma), linear_fit(groups[(rules[0], campaign, size)])
        out.append({"rule": list(rule), "campaign": campaign, "size_class": size, "grains": len(sigma),
                    "sigma0": fit.sigma0, "m": fit.m, "sigma0_ratio": fit.sigma0 / first.sigma0, "m_ratio": fit.m / first.m})
    return sorted(out, key=lambda w: (rules.index(tuple(w["rule"])), w["campaign"], float(w["size_class"].split("-")[0])))


def weibull_summary(weibull: list[dict]) -> list[dict]:
    """Per rule, over every (campaign, class): how far σ0 and m move against the first rule's."""
    out = []
    for rule in dict.fromkeys(tuple(w["rule"]) for w in weibull):
        ws = [w for w in weibull if tuple(w["rule"]) == rule]
        s0, m = np.array([w["sigma0_ratio"] for w in ws]), np.array([w["m_ratio"] for w in ws])
        out.append({"rule": list(rule), "groups": len(ws), "sigma0_ratio_mean": float(s0.mean()),
                    "sigma0_ratio_min": float(s0.min()), "sigma0_ratio_max": float(s0.max()),
                    "sigma0_off_3pct": int((abs(s0 - 1) > 0.03).sum()), "m_ratio_mean": float(m.mean()),
                    "m_ratio_min": float(m.min())})
    return out


def engine_of(dirs: list[str]) -> str:
    for d in dirs:
        result = as_run(d).stored_result()
        if result is not None:
            return result.get("engine", {}).get("version", "unknown")
    return "unknown"


def replay_table(rules: list[dict]) -> list[str]:
    L = [("| stop when F < x·peak | and travel past peak > y·gap | and broken bonds ≥ z | crushes "
         "| mean steps/steps-to-peak | median | worst | peak kept | lost by > 1 % | worst peak ratio |"),
         "|---|---|---|---|---|---|---|---|---|---|"]
    for x in rules:
        L.append(f"| {x['stop_drop']} | {x['stop_travel']} | {x['stop_broken']:.0%}{_split_text(x.get('split'))} | {x['runs']} | {x['mean_ratio']:.2f} "
                 f"| {x.get('median_ratio', float('nan')):.2f} | {x['max_ratio']:.2f} | {x['peak_kept']}/{x['runs']} "
                 f"| {x.get('peak_lost_1pct', 'n/a')} | {x['worst_peak_ratio']:.3f} |"
                 + (f" ({x['beyond_table']} would run past the recorded end)" if x["beyond_table"] else ""))
    return L


def _split_text(split) -> str:
    return "" if split is None else f"; split: largest < {split:.0%} (else the default rule)"


def rule_label(rule) -> str:
    """A rule as the tables print it: drop, travel, bonds[, split]."""
    return f"{rule[0]}, {rule[1]}, {rule[2]:.0%}{_split_text(rule[3] if len(rule) > 3 else None)}"
