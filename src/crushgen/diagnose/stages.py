"""The diagnosis as files: each stage writes its tables, figure and a provenance record into one directory.

``OUT/gap.csv, gap.png, gap.json``            where the simulation and the data disagree
``OUT/signatures/`` and ``signatures.png``     the effects' measured signatures (resumable sweeps)
``OUT/explanation.csv, explanation.json``     the attribution and its verdict
``OUT/confirm/``, ``confirmation.csv/json``   the fresh campaign with the chosen effect, gap measured again
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import pandas as pd

from .. import __version__
from ..store import Sweep, finite_or_none, read_json, write_csv, write_json
from .confirm import confirm
from ..analysis.strength_data import StrengthData, from_sweep, load_data
from .effects import get_effects
from .explain import explain
from .figures import gap_figure, signature_figure
from .gap import gap_map
from .signatures import load_spec, measure_signatures


def provenance(sim_dir: str | Path, real: StrengthData, **extra) -> dict:
    """Where the numbers come from: both data sets, the campaign's seeds and parameters, the engine."""
    table = Sweep(sim_dir).require().results()
    engines = sorted(set(table.get("engine_version", pd.Series(["?"])).astype(str)))
    return {"crushgen": __version__, "simulation": str(sim_dir), "campaign": asdict(load_spec(sim_dir)),
            "engine": engines, "real": real.source, **extra}


def run_gap(sim_dir: str | Path, real_spec: str, out: str | Path, sizes: list[str] | None = None,
            n_boot: int = 1000, seed: int = 0, modes: bool = False):
    return _gap_stage(sim_dir, load_data(real_spec), real_spec, Path(out), sizes, n_boot, seed, modes)[0]


def _gap_stage(sim_dir, real: StrengthData, real_spec: str, out: Path, sizes=None, n_boot: int = 1000,
               seed: int = 0, modes: bool = False) -> tuple:
    """The gap map written into ``out``; returns it with its provenance (reused by the later stages)."""
    out.mkdir(parents=True, exist_ok=True)
    # reading every run's curve and fragments pays only when the laboratory has something to compare
    classify = modes and real.has_failure_records
    gap = gap_map(from_sweep(sim_dir, modes=classify), real, sizes, n_boot, seed, modes)
    write_csv(out / "gap.csv", gap.table)
    gap_figure(gap.table, out / "gap.png", f"{Path(sim_dir).name} vs {real.name}")
    origin = provenance(sim_dir, real, real_spec=real_spec)
    write_json(out / "gap.json", {"verdict": gap.verdict, "sizes": gap.sizes, "n_boot": n_boot, "seed": seed,
                                   "estimator": gap.estimator,
                                   "correction": "Holm, family-wise alpha 0.05; p of ln σ0, 1/m and m on "
                                                 "their exact null law, of the others on Student-t",
                                   "provenance": origin})
    return gap, origin


def run_explain(sim_dir: str | Path, real_spec: str, out: str | Path, effects: list[str] | None = None,
                grains: int = 20, fit_sizes: list[str] | None = None, workers: int = 2, n_boot: int = 1000,
                probes: str = "all", free_level: bool = False, further_rounds: int = 1, modes: bool = False,
                **sweep_kw):
    """The attribution stage.  When a named effect's θ ends on the edge of the range its probes
    measured, a further probe is measured there (resumable, like every probe) and the fit repeated,
    up to ``further_rounds`` times, rather than trusting the straight line past the last probe.
    ``modes`` also fits the post-peak drop and the fractions of modes I and III where the laboratory
    records them."""
    out = Path(out)
    real = load_data(real_spec)
    gap, origin = _gap_stage(sim_dir, real, real_spec, out, n_boot=n_boot, modes=modes)
    modes = modes and real.has_failure_records
    chosen = get_effects(effects)
    # the classes left out of the fit check it: a candidate must leave their gap within noise too
    holdout = [c for c in gap.sizes if c not in fit_sizes] if fit_sizes else []
    further: dict[str, list[float]] = {}
    for round_ in range(further_rounds + 1):
        signatures = measure_signatures(sim_dir, chosen, out / "signatures", grains=grains, workers=workers,
                                        probes=probes, further=further, modes=modes, **sweep_kw)
        result = explain(gap, signatures, [e.name for e in chosen], sizes=fit_sizes, free_level=free_level,
                         holdout=holdout)
        more = result.further_probes()
        if not more or round_ == further_rounds:
            break
        for effect, thetas in more.items():
            further.setdefault(effect, []).extend(thetas)
    if further:
        result.notes.append("further probes measured where a fit ended on the edge of its range: " + ", ".join(
            f"{e} at θ = {', '.join(f'{t:g}' for t in ts)}" for e, ts in further.items()))
    signature_figure(signatures, out / "signatures.png")
    write_csv(out / "explanation.csv", result.table())
    record = {
        "verdict": result.verdict, "notes": result.notes, "fit_sizes": result.sizes,
        "chosen": None if result.chosen is None else {"effects": result.chosen.effects, "theta": result.chosen.theta,
                                                      "ci95": result.chosen.ci, "explained": result.chosen.explained,
                                                      "level": result.chosen.level},
        "named": result.named, "holdout": holdout,
        # every candidate tried, so that any of them (a member of a set verdict, the leading one of an
        # "unexplained") can be confirmed on fresh grains
        "candidates": [{"name": c.name, "effects": list(c.effects), "theta": list(c.theta),
                        "ci95": [list(ci) for ci in c.ci], "level": c.level, "weight": c.weight,
                        "p_residual": c.p_residual, "p_holdout": c.p_holdout} for c in result.candidates],
        "akaike_weights": {"(none)": result.null.weight, **{c.name: c.weight for c in result.candidates}},
        "separations": [{"effects": list(sp.effects), "expected_chi2": sp.expected_chi2, "key": list(sp.key),
                         "share": sp.share, "grains_factor": sp.grains_factor} for sp in result.separations],
        "unmeasurable": result.unmeasurable,
        "free_level": free_level, "null_level": result.null.level,
        "null_chi2": result.null.chi2, "null_p": result.null.p_residual, "null_p_all": finite_or_none(result.null.p_all),
        "statistics": [list(k) for k in result.keys],
        "signature_grains": grains, "probes": probes, "further_probes": further,
        "provenance": {**origin, "signatures": str(out / "signatures")},
    }
    write_json(out / "explanation.json", record)
    return result


def _candidate_to_confirm(record: dict, path: Path, effect: str | None) -> dict:
    """The verdict's chosen effect, or the candidate named ``effect`` (a ValueError listing the valid ones)."""
    candidates = {c["name"]: c for c in record.get("candidates", [])}
    if effect is None:
        if record["chosen"] is None:
            hint = f"; confirm a candidate by name ({', '.join(candidates)})" if candidates else ""
            raise ValueError(f"{path}: verdict {record['verdict']!r}; there is no chosen effect to confirm{hint}")
        return record["chosen"]
    if effect not in candidates:
        raise ValueError(f"effect {effect!r} is not a candidate of {path}; valid: "
                         f"{', '.join(candidates) or '(none recorded: run diagnose explain again)'}")
    return candidates[effect]


def confirmation_stem(record: dict, effect: str | None) -> str:
    """File stem (and, with ``confirm`` for ``confirmation``, campaign name) of a confirmation.

    The verdict's chosen effect is ``confirmation``; any other candidate ``X`` (a member of a set
    verdict, say) is ``confirmation-X``, so that every member of a set can be confirmed into the same
    diagnosis directory, each on a campaign of its own, without overwriting the others.
    """
    chosen = record.get("chosen")
    candidates = {c["name"]: c["effects"] for c in record.get("candidates", [])}
    if effect is None or (chosen and candidates.get(effect) == chosen["effects"]):
        return "confirmation"
    return f"confirmation-{effect}"


def run_confirm(sim_dir: str | Path, real_spec: str, out: str | Path, grains: int | None = None, workers: int = 2,
                effect: str | None = None, **sweep_kw):
    """Re-simulate with the verdict's effect (or the candidate ``effect``) at its fitted θ on new seeds.

    Writes ``out/confirmation.json`` and ``.csv`` for the chosen effect, ``out/confirmation-<effect>.*``
    for another candidate (see :func:`confirmation_stem`), each with its campaign beside them.
    """
    out = Path(out)
    path = out / "explanation.json"
    if not path.exists():
        raise FileNotFoundError(f"{out}: no explanation.json; run `crushgen diagnose explain` into it first")
    record = read_json(path)
    chosen = _candidate_to_confirm(record, path, effect)
    stem = confirmation_stem(record, effect)
    real = load_data(real_spec)
    result = confirm(sim_dir, real, tuple(chosen["effects"]), tuple(chosen["theta"]), out,
                     record["fit_sizes"], grains=grains, workers=workers,
                     free_level=bool(record.get("free_level", False)),
                     campaign=stem.replace("confirmation", "confirm", 1), **sweep_kw)
    write_csv(out / f"{stem}.csv", result.table)
    write_json(out / f"{stem}.json", {
        "effects": result.effects, "theta": result.theta, "fit_sizes": result.fit_sizes, "levels": result.levels,
        "summary": result.summary.to_dict("records"),
        "provenance": provenance(sim_dir, real, real_spec=real_spec, confirm_campaign=result.sweep_dir,
                                 confirm_spec=asdict(load_spec(result.sweep_dir))),
    })
    return result
