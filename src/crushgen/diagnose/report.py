"""diagnosis.md: what the stages in one directory found, each number with its source."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from ..store import read_json, write_text


def markdown_table(df: pd.DataFrame, floatfmt: str = ".3g") -> str:
    """``df`` as a Markdown table, floats in ``floatfmt``."""
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        cells = [format(v, floatfmt) if isinstance(v, float) else str(v) for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _effect_at(record: dict) -> str:
    """"flaws + porosity at θ = 8, 0.1" from a record's effects and theta."""
    return f"{' + '.join(record['effects'])} at θ = {', '.join(f'{t:.3g}' for t in record['theta'])}"


def _provenance(record: dict) -> str:
    p = record["provenance"]
    c = p["campaign"]
    return (f"Simulation `{p['simulation']}` (sizes {', '.join(c['sizes'])}, {c['grains']} grains per class, "
            f"sweep seed {c['seed']}, profile {c['profile']}, overrides {c['overrides'] or 'none'}; "
            f"engine {', '.join(p['engine'])}; crushgen {p['crushgen']}); data: {p['real']}.")


def confirmation_records(out: str | Path) -> list[tuple[str, dict]]:
    """(file stem, record) of every confirmation in a diagnosis directory: the chosen effect's
    (``confirmation.json``) first, then each other candidate's (``confirmation-<effect>.json``)."""
    out = Path(out)
    paths = [out / "confirmation.json"] + sorted(out.glob("confirmation-*.json"))
    return [(p.stem, read_json(p)) for p in paths if p.exists()]


def write_diagnosis(out: str | Path) -> Path:
    """Compose ``out/diagnosis.md`` from the stages found in ``out``."""
    out = Path(out)
    parts = ["# Sim-to-real gap diagnosis", ""]
    gap_json = out / "gap.json"
    if not gap_json.exists():
        raise FileNotFoundError(f"{out}: no gap.json; run `crushgen diagnose gap` (or explain) into it first")
    g = read_json(gap_json)
    table = pd.read_csv(out / "gap.csv", dtype={"size_class": str})
    parts += ["## Where the gap lies", "", _provenance(g), "",
              f"Verdict: **{g['verdict']}** ({g['correction']}; {g['n_boot']} bootstrap replicates, seed {g['seed']}).",
              "", "![gap map](gap.png)", "",
              markdown_table(table[["statistic", "size_class", "sim", "real", "gap", "se", "z", "p_holm", "significant"]]), ""]
    ex = out / "explanation.json"
    if ex.exists():
        e = read_json(ex)
        parts += ["## Which effect explains it", "",
                  f"Fitted on classes {', '.join(e['fit_sizes'])}: statistics {', '.join('/'.join(k) for k in e['statistics'])}; "
                  f"signatures from {e['signature_grains']} grains per class with common random numbers "
                  f"(`{e['provenance']['signatures']}`). Null model χ² = {e['null_chi2']:.2f} (p = {e['null_p']:.3g}"
                  + (f"; with the held-out classes p = {e['null_p_all']:.3g}, the null model's test"
                     if e.get("null_p_all") is not None else "") + ").",
                  "", f"Verdict: **{e['verdict']}**.", "", *(f"* {n}" for n in e["notes"]), ""]
        if e["chosen"]:
            c = e["chosen"]
            level = (f", with bond strengths re-calibrated × {math.exp(c['level']):.3g}"
                     if c.get("level") is not None else "")
            parts += [f"Chosen: {_effect_at(c)}{level}, "
                      f"removing {100 * c['explained']:.0f} % of the standardised squared gap.", ""]
        if e.get("free_level"):
            parts += ["Free level (`--free-level`): every model, the null one included, also fits a common shift of "
                      "ln σ0 (a re-calibrated strength scale; column `strength_factor`), so effects are judged on "
                      "the shape of the gap across classes.", ""]
        parts += ["![signatures](signatures.png)", ""]
        sig_path = out / "signatures" / "signatures.parquet"
        if sig_path.exists():
            from .signatures import signature_markdown

            parts += ["What each effect moves (mean shift over the classes at each probe, with its z; bold: "
                      "|z| > 2):", "", signature_markdown(pd.read_parquet(sig_path)), ""]
        parts += [markdown_table(pd.read_csv(out / "explanation.csv")), ""]
    for stem, c in confirmation_records(out):
        parts += [f"## How far the gap shrinks with {' + '.join(c['effects'])} (measured on a fresh campaign)", "",
                  f"{_effect_at(c)}; fresh campaign "
                  f"`{c['provenance']['confirm_campaign']}` (sweep seed {c['provenance']['confirm_spec']['seed']}). "
                  "Remaining share = Σ(gap after / se)² / Σ(gap before / se)², 95 % bootstrap interval."
                  + (" Both campaigns re-levelled on the fitted classes (strength factors "
                     f"{c['levels']['before']:.3g} before, {c['levels']['after']:.3g} after)." if c.get("levels") else ""),
                  "",
                  markdown_table(pd.DataFrame(c["summary"])), "",
                  markdown_table(pd.read_csv(out / f"{stem}.csv", dtype={"size_class": str})), ""]
    path = out / "diagnosis.md"
    write_text(path, "\n".join(parts))
    return path
