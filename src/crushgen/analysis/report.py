"""Report of a finished (or partly finished) sweep: tables and figures next to the reference study.

:func:`write_report` reads a sweep directory through :class:`crushgen.store.Sweep`
(``sweep.json``, ``results.parquet``, ``failures.parquet`` and the run directories, none
of them written; no LAMMPS is needed, so a sweep copied from a cluster can be reported
anywhere) and writes into one output directory only:

* ``index.html`` and ``report.md``: the same content, rendered twice;
* ``fig_*.png``: the figures (matplotlib, Agg canvas, no display);
* ``grains.csv``: the per-grain values the report derived itself (failure
  mode), next to the keys that find each grain in ``results.parquet``.

The numbers come from :mod:`.sweep_stats`, the figures from :mod:`.report_figures`; this
module writes the tables, the text and the two renderings.

Every file is written to a temporary name in the output directory and renamed
into place, so a reader never sees half a report.

Conventions: the crushing strength is the results column ``sigma``
(F/d², d the platen gap at first contact, the study's Eq. 14); the size of a
class in the σ0-d fit is its sieve mid-size; strengths are shown in MPa.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd
from markupsafe import Markup, escape

from .. import __version__
from ..store import PEAK_FORCE_MEANING, read_json, summary_version, write_csv, write_text
from .modes import MODES
from .report_figures import FIGURES, draw_figures
from .sweep_stats import (DASH, FAILURES, RESULTS, SPEC, Eq23Summary, SizeEffectSummary, SweepData, diff_text,
                          class_statistics, classify_modes, damage_statistics, fit_eq23, fit_size_effects, fmt, fmt_ci,
                          fmt_pct, inside, load_sweep, resolve_run_dir, study_values)
from .weibull import MIN_STRENGTHS, MPA


#: per-grain values the report derived itself (failure mode), with the keys that find each grain
GRAINS_CSV = "grains.csv"
#: Longest list of per-crush notes written into the report (the rest are in grains.csv).
MAX_LISTED = 20


# ------------------------------------------------------------------- formatting


def heading(text: str) -> dict:
    return {"kind": "h2", "text": text}


def para(text: str) -> dict:
    return {"kind": "p", "text": text}


def bullets(items: list[str]) -> dict:
    return {"kind": "list", "items": list(items)}


def table(caption: str, header: list[str], rows: list[list[str]]) -> dict:
    return {"kind": "table", "caption": caption, "header": header, "rows": [[str(c) for c in r] for r in rows]}


def figure(key: str, caption: str) -> dict:
    return {"kind": "figure", "src": FIGURES[key], "caption": caption}


# ------------------------------------------------------------------- provenance


def _engine_versions(results: pd.DataFrame) -> str:
    if "engine_version" not in results.columns or results.empty:
        return "not recorded"
    counts = results["engine_version"].fillna("unknown").value_counts()
    return "; ".join(f"LAMMPS {v} ({n} crush{'es' if n > 1 else ''})" for v, n in counts.items())


def _range(values: pd.Series) -> str:
    values = values.dropna()
    if values.empty:
        return DASH
    lo, hi = int(values.min()), int(values.max())
    return str(lo) if lo == hi else f"{lo} – {hi}"


def _provenance_row(data: SweepData, label: str) -> list[str]:
    res = data.results[data.results["size_class"] == label]
    fails = data.failures[data.failures["size_class"] == label]
    found = sum(resolve_run_dir(data.root, r) is not None for r in res["run_dir"])
    index = _range(res["grain_index"]) if "grain_index" in res.columns else DASH
    spheres = _range(res["spheres"]) if "spheres" in res.columns else DASH
    return [label, len(res), len(fails), _range(res["seed"]), index, f"{found} / {len(res)}",
            fmt(res["d_gap"].mean() * 1e3), fmt(res["d_nominal"].mean() * 1e3), spheres]


def provenance_blocks(data: SweepData, out_dir: Path, now: str) -> list[dict]:
    spec = data.spec or {}
    version = summary_version(data.results)
    items = [
        f"Sweep directory: `{data.root}`; report written {now} by crushgen {__version__} "
        f"into `{out_dir}`.",
        f"Definition ({SPEC}): classes {', '.join(spec.get('sizes', [])) or DASH}; {spec.get('grains', DASH)} grains "
        f"per class; sweep seed {spec.get('seed', DASH)}; overrides: "
        f"{', '.join(f'`{o}`' for o in spec.get('overrides', [])) or 'none'}; configuration file: "
        f"{spec.get('config_file') or 'none'}; calibrated profile: {spec.get('profile') or 'none'}.",
        f"Engine: {_engine_versions(data.results)}.",
        f"Crushes: {len(data.results)} finished ({RESULTS}), {len(data.failures)} failed ({FAILURES}).",
        f"Every per-grain value is a row of `{RESULTS}` (read it with pandas); the failure modes this report "
        f"derived are in `{GRAINS_CSV}` with each grain's digest and run directory.",
        f"Crushing strength σ = F/d², F {PEAK_FORCE_MEANING[version]} "
        f"(summary version {version}), d the platen gap at first contact "
        "(column `sigma`); σ with the nominal sieve size is column `sigma_nominal`.",
    ]
    header = ["class (mm)", "results rows", "failures", "grain seeds (min – max)", "grain index",
              "run dirs found", "mean d gap (mm)", "mean d nominal (mm)", "spheres (min – max)"]
    rows = [_provenance_row(data, c) for c in data.classes]
    return [heading("Provenance"), bullets(items + data.notes),
            table("Where each class's numbers come from", header, rows)]


# -------------------------------------------------------------------- sections


def _stats_row(label: str, r: pd.Series) -> list[str]:
    return [label, int(r["n"]), int(r["failed"]), fmt(r["mean_mpa"]), fmt(r["sd_mpa"]), fmt(r["mean_nominal_mpa"]),
            fmt(r["m_lin"]), fmt(r["sigma0_lin_mpa"]), fmt(r["r2_lin"], 3),
            fmt(r["m_mle"]), fmt_ci(r["m_mle_lo"], r["m_mle_hi"]),
            fmt(r["sigma0_mle_mpa"]), fmt_ci(r["sigma0_mle_lo_mpa"], r["sigma0_mle_hi_mpa"]), r["note"] or DASH]


def _compare_row(label: str, r: pd.Series, ref: pd.DataFrame, var: str) -> list[str]:
    """One class's comparison of ``var`` ("sigma0" or "m") with the study's two values."""
    ours_col, lo, hi = ("sigma0_mle_mpa", "sigma0_mle_lo_mpa", "sigma0_mle_hi_mpa") if var == "sigma0" \
        else ("m_mle", "m_mle_lo", "m_mle_hi")
    lin = r["sigma0_lin_mpa"] if var == "sigma0" else r["m_lin"]
    exp = ref[f"{var}_exp"].get(label, math.nan)
    sim = ref[f"{var}_sim"].get(label, math.nan)
    ours = r[ours_col]
    return [label, fmt(lin), fmt(ours), fmt_ci(r[lo], r[hi]), fmt(exp), fmt(sim),
            diff_text(ours, exp), diff_text(ours, sim), diff_text(sim, exp), inside(exp, r[lo], r[hi]), inside(sim, r[lo], r[hi])]


def class_blocks(stats: pd.DataFrame, ref: pd.DataFrame, study: str) -> list[dict]:
    header = ["class (mm)", "n", "failed", "mean σ (MPa)", "sd σ (MPa)", "mean σ nominal d (MPa)",
              "m LSQ", "σ0 LSQ (MPa)", "R² LSQ", "m MLE", "m 95 % CI", "σ0 MLE (MPa)", "σ0 95 % CI (MPa)", "note"]
    rows = [_stats_row(c, r) for c, r in stats.iterrows()]
    cmp_header = ["class (mm)", "ours LSQ", "ours MLE", "ours 95 % CI", f"{study} experiment", f"{study} simulation",
                  "ours − exp", "ours − sim", "study sim − exp", "exp in our CI", "sim in our CI"]
    s0_rows = [_compare_row(c, r, ref, "sigma0") for c, r in stats.iterrows()]
    m_rows = [_compare_row(c, r, ref, "m") for c, r in stats.iterrows()]
    return [
        heading("Weibull statistics per class"),
        para("LSQ: least squares on the Weibull plot (Eq. 17) with the study's Ps = i/N (the weakest grain, "
             "Ps = 1, is left out of the fit). MLE: maximum likelihood, with exact 95 % intervals from its pivots "
             "(Thoman, Bain and Antle; a percentile bootstrap misstates m's at these sample sizes). "
             f"Fits need at least {MIN_STRENGTHS} grains; σ in MPa, m dimensionless."),
        table("Our classes (column `sigma` of results.parquet)", header, rows),
        table(f"σ0 (MPa): ours against {study} Table 3", cmp_header, s0_rows),
        table(f"Weibull modulus m: ours against {study} Table 3", cmp_header, m_rows),
        figure("weibull", "Weibull plot per class: ln ln(1/Ps) against ln σ, with the least-squares line."),
        figure("survival", "Survival probability Ps = i/N against σ, with the fitted (MLE) Weibull curve."),
    ]


def _alpha_text(se, ci) -> str:
    # through two points the line is exact: an R² of 1 would read as a quality it does not have
    r2 = f", R² = {fmt(se.r2, 3)}" if se.n > 2 else ", a line through two points"
    return f"α = {se.alpha:.2f} (95 % CI {fmt_ci(*ci)}{r2})"


def _weakest_link_verdict(summary: SizeEffectSummary) -> str:
    se, ci = summary.ours, summary.alpha_interval()
    if se.alpha_weibull is None or not all(np.isfinite(ci)):
        return ""
    verdict = "lies inside" if ci[0] <= se.alpha_weibull <= ci[1] else "lies outside"
    return f" The weakest-link value {verdict} our interval of α."


def size_effect_blocks(summary: SizeEffectSummary, study: str) -> list[dict]:
    blocks = [heading("Size effect")]
    exp, sim = summary.exp, summary.sim
    ref = (f"For reference, {study}'s experimental σ0 give α = {exp.alpha:.2f} "
           f"against 3/m̄ = {exp.alpha_weibull:.2f}, "
           f"its simulated σ0 α = {sim.alpha:.2f} against 3/m̄ = {sim.alpha_weibull:.2f} (same mid-sizes).")
    if summary.ours is None:
        return blocks + [para(f"No size-effect fit: {summary.note}. {ref}"), figure("sigma0_d", _SIGMA0_CAPTION)]
    se = summary.ours
    kind = "parametric bootstrap of the per-class MLE intervals" if se.alpha_ci_boot else "regression t interval"
    t_note = f"; regression t interval {fmt_ci(*se.alpha_ci)}" if all(np.isfinite(se.alpha_ci)) else \
        " (the regression's t interval needs at least 3 classes)"
    text = (f"Fitting σ0 = A d^(-α) to the MLE σ0 of {se.n} classes ({', '.join(summary.classes)}; "
            "d = sieve mid-size "
            f"in mm) gives {_alpha_text(se, summary.alpha_interval())} — interval from the {kind}{t_note}; "
            f"A = {se.A:.1f} MPa·mm^α. Weakest-link theory (Eq. 15: Ps depends on (d/d0)³(σ/σ0)^m) predicts "
            f"α = 3/m̄ = {fmt(se.alpha_weibull)} with m̄ = {fmt(se.m_mean)} the mean MLE modulus "
            f"(95 % CI {fmt_ci(*(se.alpha_weibull_ci or (math.nan, math.nan)))}).")
    return blocks + [para(text + _weakest_link_verdict(summary) + " " + ref), figure("sigma0_d", _SIGMA0_CAPTION)]


_SIGMA0_CAPTION = ("Characteristic strength σ0 against class mid-size, log-log, with our 95 % intervals "
                   "and the study's values.")


def mode_blocks(data: SweepData, modes: pd.DataFrame) -> list[dict]:
    res = data.results.assign(mode=modes["mode"].fillna("unclassified"))
    counts = res.groupby(["size_class", "mode"]).size().unstack(fill_value=0)
    counts = counts.reindex(index=data.classes, columns=[*MODES, "unclassified"], fill_value=0)
    rows = [[c, *[int(v) for v in counts.loc[c]], int(counts.loc[c].sum())] for c in data.classes]
    skipped = [n for n in modes["mode_note"] if n]
    blocks = [
        heading("Failure modes"),
        para("Mode of each crush from its force-displacement curve and its fragments "
             "(crushgen.analysis.modes.classify_run, default thresholds): I brittle, II quasi-brittle, III ductile."),
        table("Crushes per mode", ["class (mm)", "I", "II", "III", "unclassified", "total"], rows),
    ]
    recorded = int((modes["mode_source"] == "record").sum())
    if recorded:
        blocks.append(para(f"{recorded} of these modes were read from the failure-mode records of a light copy "
                           "(classified from the original runs by `crushgen archive`, with the same thresholds; "
                           f"column mode_source of {GRAINS_CSV})."))
    if skipped:
        blocks.append(para(f"{len(skipped)} crush(es) were not classified and have no curve here"
                           f" (all listed in {GRAINS_CSV}, column mode_note):"))
        more = [f"… and {len(skipped) - MAX_LISTED} more"] if len(skipped) > MAX_LISTED else []
        blocks.append(bullets(skipped[:MAX_LISTED] + more))
    return blocks + [figure("modes", "Share of each failure mode per class."),
                     figure("force", "Example force-displacement curve of one crush per mode.")]


def _damage_row(label: str, r: pd.Series) -> list[str]:
    psi_note = f"{int(r['psi_n'])} finite, {int(r['psi_inf'])} infinite, {int(r['psi_undef'])} undefined" \
        if r["n"] else DASH
    return [label, int(r["n"]), fmt_pct(r["p"]), fmt_pct(r["p_w"]), fmt_pct(r["p_h"]), fmt(r["psi_mean"]),
            fmt(r["psi_of_means"]), psi_note, fmt_pct(r["porosity"]), fmt(r["coordination"]),
            fmt(r["porosity_table1_pct"], 3)]


#: the summary version from which ``porosity`` is the grain's after the radius shrink (before: the packing's)
POROSITY_AFTER_SHRINK = 3
POROSITY_NOTE = ("The porosity is the void fraction of the polyhedron around the spheres LAMMPS is given, after the "
                 "contact-free radius shrink (the packing's value before it is column packing_porosity), a property "
                 "of the model and not the rock's porosity of Table 1: the two are shown side by side, not compared.")
PACKING_POROSITY_NOTE = ("The packing porosity is the void fraction of the sphere aggregate, a property of the packing "
                         "and not the rock's porosity of Table 1: the two are shown side by side, not compared.")


def damage_blocks(damage: pd.DataFrame, eq23: Eq23Summary, study: str, version: int = 1) -> list[dict]:
    after = version >= POROSITY_AFTER_SHRINK
    header = ["class (mm)", "n", "p (%)", "p_w (%)", "p_h (%)", "mean Ψ (finite)", "p̄_w / p̄_h", "Ψ per grain",
              "porosity after the shrink (%)" if after else "packing porosity (%)", "coordination",
              f"{study} Table 1 porosity (%)"]
    rows = [_damage_row(c, r) for c, r in damage.iterrows()]
    if eq23.fit is None:
        eq_text = f"No Eq. 23 fit: {eq23.note}."
    else:
        f = eq23.fit
        eq_text = (f"Eq. 23, σ = k3 (1 + (k1 − 1)/(1 + Ψ)) = k3 (1 + (k1 − 1) x) with x = p_h/p, fitted to the {f.n} "
                   "grains that broke a bond before the peak (those with Ψ = ∞, no strong bond broken, are x = 0 "
                   f"and kept): k1 = {fmt(f.k1)} ± {fmt(f.k1_se)}, k3 = {fmt(f.k3)} ± {fmt(f.k3_se)} MPa, "
                   f"R² = {fmt(f.r2, 3)}")
        m = eq23.means
        eq_text += (f"; on the {m.n} class means: k1 = {fmt(m.k1)}, k3 = {fmt(m.k3)} MPa, R² = {fmt(m.r2, 3)}"
                    if m is not None else f"; no fit on the class means ({eq23.means_note})")
        eq_text += " (the study reports R² = 0.98 and no k1, k3)."
        if f.k1 <= 1:
            eq_text += (" The fitted k1 ≤ 1 contradicts the model's premise k1 = a_h/a_w > 1 "
                        "(strong bonds carry more).")
    return [
        heading("Damage at the peak force"),
        para("Damage ratios from the start of loading to the peak (means over the class): p broken/total bonds, "
             "p_w broken weak/total, p_h broken strong/total, Ψ = p_w/p_h (the study finds p ≈ 14 % for every size "
             "and Ψ rising with size). Ψ is infinite when no strong bond broke before the peak (p_h = 0 < p_w) and "
             "undefined when no bond broke; results.parquet stores both as NaN, and they are left out of the mean Ψ "
             "(the Eq. 23 fit keeps the infinite ones, as x = p_h/p = 0). " + (POROSITY_NOTE if after else PACKING_POROSITY_NOTE)),
        table("Damage ratios and packing per class", header, rows),
        para(eq_text),
        figure("psi_d", "Ψ at the peak against grain size (grains with a finite Ψ) and the class means."),
        figure("eq23", "Crushing strength against the strong bonds' share x = p_h/p of the breaks before the peak, "
                       "with the Eq. 23 fit."),
    ]


def failure_blocks(data: SweepData) -> list[dict]:
    if data.failures.empty:
        return []
    rows = [[r["size_class"], fmt(r["grain_index"]) if pd.notna(r["grain_index"]) else DASH,
             r["seed"] if pd.notna(r["seed"]) else DASH, str(r["error"]).strip().splitlines()[-1][:200] if
             isinstance(r["error"], str) and r["error"].strip() else DASH]
            for _, r in data.failures.iterrows()]
    return [heading("Failed crushes"), table(f"Rows of {FAILURES} (last line of each error)",
                                             ["class (mm)", "grain index", "seed", "error"], rows)]


# ---------------------------------------------------------------------- rendering

_HTML = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{{ title }}</title>
<style>
body { font-family: sans-serif; max-width: 75em; margin: 2em auto; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }
th:first-child, td:first-child, td:last-child { text-align: left; }
caption { text-align: left; font-weight: bold; padding-bottom: 0.3em; }
figure { margin: 1em 0; } figure img { max-width: 100%; }
code { background: #f3f3f3; }
</style></head><body>
<h1>{{ title }}</h1>
{% for b in blocks %}
{%- if b.kind == "h2" %}<h2>{{ b.text }}</h2>
{%- elif b.kind == "p" %}<p>{{ b.text | code }}</p>
{%- elif b.kind == "list" %}<ul>{% for item in b['items'] %}<li>{{ item | code }}</li>{% endfor %}</ul>
{%- elif b.kind == "table" %}<table><caption>{{ b.caption | code }}</caption>
<tr>{% for h in b.header %}<th>{{ h }}</th>{% endfor %}</tr>
{% for row in b.rows %}<tr>{% for c in row %}<td>{{ c | code }}</td>{% endfor %}</tr>
{% endfor %}</table>
{%- elif b.kind == "figure" %}<figure><img src="{{ b.src }}" alt="{{ b.caption }}">
<figcaption>{{ b.caption }}</figcaption></figure>
{%- endif %}
{% endfor %}
</body></html>
"""


def _code_filter(text) -> str:
    """Escape, then turn `backticks` into <code> (the blocks use Markdown's inline code)."""
    parts = str(escape(text)).split("`")
    html = "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))
    return Markup(html)


def render_html(title: str, blocks: list[dict]) -> str:
    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined)
    env.filters["code"] = _code_filter
    return env.from_string(_HTML).render(title=title, blocks=blocks)


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _md_table(b: dict) -> list[str]:
    lines = [f"**{b['caption']}**", "", "| " + " | ".join(map(_md_cell, b["header"])) + " |",
             "|" + "---|" * len(b["header"])]
    lines += ["| " + " | ".join(map(_md_cell, row)) + " |" for row in b["rows"]]
    return lines + [""]


def render_markdown(title: str, blocks: list[dict]) -> str:
    lines = [f"# {title}", ""]
    for b in blocks:
        if b["kind"] == "h2":
            lines += [f"## {b['text']}", ""]
        elif b["kind"] == "p":
            lines += [b["text"], ""]
        elif b["kind"] == "list":
            lines += [f"- {item}" for item in b["items"]] + [""]
        elif b["kind"] == "table":
            lines += _md_table(b)
        elif b["kind"] == "figure":
            lines += [f"![{b['caption']}]({b['src']})", "", f"*{b['caption']}*", ""]
    return "\n".join(lines)


def _write_grains(data: SweepData, modes: pd.DataFrame, path: Path) -> None:
    keep = [c for c in ("size_class", "grain_index", "seed", "digest", "run_dir") if c in data.results.columns]
    grains = data.results[keep].assign(sigma_mpa=data.results["sigma"] / MPA, psi_peak=data.results["psi_peak"],
                                       mode=modes["mode"], mode_note=modes["mode_note"],
                                       mode_source=modes["mode_source"])
    write_csv(path, grains)


# ------------------------------------------------------------------------- driver


def _robustness_notes(stats: pd.DataFrame) -> list[str]:
    return [f"Class {c}: {r['note']}." for c, r in stats.iterrows() if r["note"]]


def diagnosis_blocks(root: Path, out: Path) -> list[dict]:
    """The verdicts of a `crushgen diagnose` written into ``root/diagnosis`` (none if it was not run)."""
    diag = root / "diagnosis"
    if not (diag / "gap.json").exists():
        return []
    read = lambda name: read_json(diag / name) if (diag / name).exists() else None  # noqa: E731
    gap, ex = read("gap.json"), read("explanation.json")
    # the chosen effect's confirmation first, then any other candidate's (a member of a set verdict)
    confirmations = [read_json(p) for p in [diag / "confirmation.json", *sorted(diag.glob("confirmation-*.json"))]
                     if p.exists()]
    items = [f"Where: {gap['verdict']} (against {gap['provenance']['real']})."]
    if ex:
        chosen = ex["chosen"]
        which = (f"{' + '.join(chosen['effects'])} at θ = {', '.join(f'{t:.3g}' for t in chosen['theta'])}"
                 if chosen else "no effect chosen")
        items.append(f"Why: {ex['verdict']}; {which} (fitted on {', '.join(ex['fit_sizes'])}).")
    for co in confirmations:
        items += [f"How far with {' + '.join(co['effects'])} ({r['classes']}: {r['sizes']}): remaining share of the "
                  f"gap {fmt(r['remaining_share'])} ({fmt(r['ci_lo'])}-{fmt(r['ci_hi'])})" for r in co["summary"]]
    link = os.path.relpath(diag / "diagnosis.md", out)
    return [heading("Sim-to-real gap (crushgen diagnose)"), bullets(items), para(f"Details: {link}")]


def write_report(sweep_dir: str | Path, out_dir: str | Path | None = None, study: str = "qiu2023",
                 n_boot: int = 2000, seed: int = 0) -> Path:
    """Write the HTML and Markdown report of a sweep, with its figures.

    Parameters
    ----------
    sweep_dir : str or Path
        A sweep directory (``sweep.json``, ``results.parquet``, ``runs/``).
    out_dir : str or Path, optional
        Where to write; ``sweep_dir/report`` by default.  Nothing is written
        anywhere else.
    study : str
        Reference study whose tables the results are set against.
    n_boot : int
        Bootstrap resamples of each class's MLE intervals and of α.
    seed : int
        Seed of every bootstrap (the report is reproducible).

    Returns
    -------
    Path
        The written ``index.html``.

    Raises
    ------
    FileNotFoundError
        When ``sweep_dir`` does not exist or is not a sweep directory.
    ValueError
        When the results table lacks a column the report needs (the message
        names it and lists the columns present), or ``study`` is unknown.
    """
    data = load_sweep(sweep_dir)
    out = Path(out_dir) if out_dir is not None else data.root / "report"
    out.mkdir(parents=True, exist_ok=True)
    ref = study_values(study)
    stats = class_statistics(data, n_boot, seed)
    summary = fit_size_effects(stats, ref, n_boot, seed)
    modes, damage, eq23 = classify_modes(data), damage_statistics(data, study), fit_eq23(data.results)
    draw_figures(data, stats, summary, ref, modes, damage, eq23, study, out)
    _write_grains(data, modes, out / GRAINS_CSV)
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    notes = _robustness_notes(stats)
    blocks = [
        *provenance_blocks(data, out, now),
        *([heading("Notes"), bullets(notes)] if notes else []),
        *class_blocks(stats, ref, study),
        *size_effect_blocks(summary, study),
        *mode_blocks(data, modes),
        *damage_blocks(damage, eq23, study, summary_version(data.results)),
        *failure_blocks(data),
        *diagnosis_blocks(data.root, out),
    ]
    title = f"Crushing sweep {data.root.name}: Weibull size effect against {study}"
    write_text(out / "report.md", render_markdown(title, blocks))
    index = out / "index.html"
    write_text(index, render_html(title, blocks))
    return index
