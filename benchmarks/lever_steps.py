"""Steps each speed lever saved on a campaign, read from its crushes' own logs, checked against a reference.

    python benchmarks/lever_steps.py FAST_SWEEP_DIR --reference REF_SWEEP_DIR --name lever_steps_2500

A campaign run with the levers records in each crush's log where its platen changed speed
(``CRUSHGEN_INTACT_END``, ``CRUSHGEN_SPEEDUP``, ``CRUSHGEN_SLOWDOWN``).  On the crush's own path a
phase of s steps at k times the quasi-static speed would take k·s steps at that speed, and at the
reference's time step (factor f_ref against the campaign's f) every step becomes f / f_ref steps.  So
each lever's factor on the steps of that path is

* intact speed-up k_i: (S + (k_i − 1)·s_intact) / S, s_intact the steps before ``intact_broken`` of
  the bonds broke;
* post-peak speed-up k_p: (S + (k_p − 1)·s_fast) / S, s_fast the steps run fast after the peak;
* time step: f / f_ref,

and their product is the steps the reference would run on the same path.  The reference campaign
(the same grains without the levers; a light copy will do) measures what it really ran: after the
peak the paths part (the pieces fly apart at another speed, the stop rule fires elsewhere), so the
check is closest on the steps to the peak, which only the intact speed-up and the time step touch.
The campaign itself needs its logs (the original, not a light copy).  Writes ``<name>.md`` and
``.json`` to ``--results``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from crushgen.store import INTACT_END, SLOWDOWN, SPEEDUP, RunDir, Sweep
from provenance import write_record, write_page

KEYS = ["size_class", "grain_index"]
LEVERS = ("loading.timestep_factor", "loading.intact_speedup", "loading.post_peak_speedup")


def phase_steps(log_text: str, steps: int) -> dict:
    """Steps of a crush run in its fast intact phase and fast after its peak, from its log's markers (a
    crush whose intact phase never ended ran all its ``steps`` in it), and the platen travel (m) at which
    the intact phase ended (NaN if it never did)."""
    intact, intact_travel, fast, since = None, float("nan"), 0, None
    for line in log_text.splitlines():
        words = line.split()
        if len(words) < 3 or words[1] != "step":
            continue
        step = int(words[2])
        if words[0] == INTACT_END and intact is None:
            intact = step
            intact_travel = float(words[4]) if len(words) > 4 and words[3] == "travel_m" else float("nan")
        elif words[0] == SPEEDUP and since is None:
            since = step
        elif words[0] == SLOWDOWN and since is not None:
            fast, since = fast + step - since, None
    if since is not None:
        fast += steps - since
    return {"steps_intact": steps if intact is None else intact, "steps_fast": fast,
            "intact_end_travel": intact_travel}


def levers_of(run: RunDir) -> dict:
    """The lever values a crush was rendered with (its manifest's configuration)."""
    loading = run.manifest("config")["config"]["loading"]
    return {"timestep_factor": float(loading["timestep_factor"]),
            "intact_speedup": float(loading.get("intact_speedup", 1.0)),
            "post_peak_speedup": float(loading.get("post_peak_speedup", 1.0))}


def crush_rows(sweep: Sweep) -> pd.DataFrame:
    """One row per finished crush of the campaign: its steps, steps to the peak, phases and lever values."""
    rows = []
    for _, r in sweep.results().iterrows():
        run = sweep.run_dir(r["run_dir"])
        log = run.log_text() if run is not None else ""
        if not log:
            raise SystemExit(f"error: {r['run_dir']}: no log at hand; the lever accounting needs the original "
                             "campaign (a light copy keeps no logs)")
        rows.append({**{k: r[k] for k in KEYS}, "steps": int(r["steps"]), "step_at_peak": int(r["step_at_peak"]),
                     "travel_at_peak": float(r["travel_at_peak"]),
                     **phase_steps(log, int(r["steps"])), **levers_of(run)})
    return pd.DataFrame(rows)


def account(rows: pd.DataFrame, reference_factor: float) -> pd.DataFrame:
    """Each crush's steps without each lever, on its own path (see the module notes)."""
    s, peak = rows["steps"].astype(float), rows["step_at_peak"].astype(float)
    intact_to_peak = np.minimum(rows["steps_intact"], rows["step_at_peak"])
    dt = rows["timestep_factor"] / reference_factor
    return rows.assign(
        without_intact=s + (rows["intact_speedup"] - 1) * rows["steps_intact"],
        without_post_peak=s + (rows["post_peak_speedup"] - 1) * rows["steps_fast"],
        predicted_reference=(s + (rows["intact_speedup"] - 1) * rows["steps_intact"]
                             + (rows["post_peak_speedup"] - 1) * rows["steps_fast"]) * dt,
        peak_without_intact=peak + (rows["intact_speedup"] - 1) * intact_to_peak,
        predicted_reference_peak=(peak + (rows["intact_speedup"] - 1) * intact_to_peak) * dt,
        dt_factor=dt,
    )


def summarise(acc: pd.DataFrame, reference: pd.DataFrame | None) -> list[dict]:
    """Per class and over the whole campaign: each lever's factor on the mean steps, and the prediction
    of the reference's steps against what it ran on the same grains."""
    if reference is not None:
        acc = acc.merge(reference[[*KEYS, "steps", "step_at_peak"]].rename(
            columns={"steps": "reference_steps", "step_at_peak": "reference_step_at_peak"}), on=KEYS, how="left")
    out = []
    for label, g in [*acc.groupby("size_class", sort=False), ("all", acc)]:
        mean = g["steps"].mean()
        row = {"size_class": label, "crushes": len(g), "mean_steps": float(mean),
               "mean_step_at_peak": float(g["step_at_peak"].mean()),
               "share_intact": float(g["steps_intact"].sum() / g["steps"].sum()),
               "share_fast": float(g["steps_fast"].sum() / g["steps"].sum()),
               # where the first damage ends the fast intact phase, as a share of the travel to the peak
               "intact_end_of_peak_travel": float((g["intact_end_travel"] / g["travel_at_peak"]).median()),
               "intact_factor": float(g["without_intact"].mean() / mean),
               "post_peak_factor": float(g["without_post_peak"].mean() / mean),
               "dt_factor": float(g["dt_factor"].mean()),
               "predicted_reference_steps": float(g["predicted_reference"].mean()),
               "predicted_reference_step_at_peak": float(g["predicted_reference_peak"].mean())}
        if "reference_steps" in g and g["reference_steps"].notna().any():
            both = g.dropna(subset=["reference_steps"])
            row.update(reference_crushes=len(both), reference_steps=float(both["reference_steps"].mean()),
                       reference_step_at_peak=float(both["reference_step_at_peak"].mean()),
                       predicted_over_measured=float(both["predicted_reference"].mean() / both["reference_steps"].mean()),
                       predicted_over_measured_peak=float(both["predicted_reference_peak"].mean()
                                                          / both["reference_step_at_peak"].mean()),
                       measured_saving=float(both["steps"].mean() / both["reference_steps"].mean()))
        out.append(row)
    return out


def reference_factor_of(reference: Sweep | None, given: float | None) -> float:
    """The reference's time step factor: ``given``, else that of its first crush whose run directory is at
    hand (a reference with speed-ups is refused)."""
    if given is not None:
        return given
    if reference is None:
        raise SystemExit("error: give --reference (a sweep without the levers) or --reference-factor")
    runs = (reference.run_dir(d) for d in reference.results()["run_dir"])
    run = next((r for r in runs if r is not None), None)
    if run is None:
        raise SystemExit(f"error: {reference.root}: no finished crush with its manifest at hand")
    levers = levers_of(run)
    if levers["intact_speedup"] != 1.0 or levers["post_peak_speedup"] != 1.0:
        raise SystemExit(f"error: {reference.root}: the reference runs with speed-ups ({levers}); it must run without")
    return levers["timestep_factor"]


def markdown(report: dict) -> str:
    L = [f"# Steps each speed lever saved: `{report['campaign']}`", "",
         (f"Each crush's steps without each lever, on its own path, from the platen's speed changes in its log "
          f"(`benchmarks/lever_steps.py`); the reference's time step factor {report['reference_factor']:g}. "
          f"Levers of the campaign: {', '.join(f'`{k}` = {v:g}' for k, v in report['levers'].items())}. "
          + (f"Reference campaign: `{report['reference']}` (the same grains without the levers)."
             if report["reference"] else "No reference campaign given.")), "",
         ("| class | crushes | mean steps | steps fast while intact | steps fast after the peak | × intact speed-up "
          "| × post-peak speed-up | × time step | predicted reference steps | measured | predicted / measured "
          "| to the peak: predicted / measured | steps / reference's | intact phase ends at (travel / travel at peak, median) |"),
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in report["classes"]:
        measured = ([f"{r['reference_steps']:.0f} ({r['reference_crushes']})", f"{r['predicted_over_measured']:.3f}",
                     f"{r['predicted_over_measured_peak']:.3f}", f"{r['measured_saving']:.3f}"]
                    if "reference_steps" in r else ["—"] * 4)
        L.append(f"| {r['size_class']} | {r['crushes']} | {r['mean_steps']:.0f} | {r['share_intact']:.1%} "
                 f"| {r['share_fast']:.1%} | {r['intact_factor']:.3f} | {r['post_peak_factor']:.3f} "
                 f"| {r['dt_factor']:.3f} | {r['predicted_reference_steps']:.0f} | " + " | ".join(measured)
                 + f" | {r['intact_end_of_peak_travel']:.2f} |")
    L += ["", ("× lever: the factor by which the campaign's mean steps would grow without that lever alone "
               "(the inverse of the steps it saved); their product, applied crush by crush, is the predicted "
               "reference. Steps / reference's: what the levers together saved, measured on the same grains. "
               "The intact phase ends at the first damage (`loading.intact_broken` of the bonds broken), which "
               "at the platen contacts comes early in the climb: the last column says how early.")]
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("campaign", type=Path, help="a sweep directory run with the levers, with its logs")
    ap.add_argument("--reference", type=Path, help="the same grains' sweep without the levers (a light copy will do)")
    ap.add_argument("--reference-factor", type=float, help="the reference's loading.timestep_factor "
                    "(default: read from the reference's runs)")
    ap.add_argument("--name", default="lever_steps")
    ap.add_argument("--results", default=str(Path(__file__).parent / "results"))
    a = ap.parse_args(argv)
    rows = crush_rows(Sweep(a.campaign).require())
    if rows.empty:
        raise SystemExit(f"error: {a.campaign}: no finished crush")
    reference = Sweep(a.reference).require() if a.reference else None
    factor = reference_factor_of(reference, a.reference_factor)
    levers = {k: float(rows[k.split(".")[1]].iloc[0]) for k in LEVERS}
    report = {"campaign": str(a.campaign), "reference": str(a.reference) if a.reference else None,
              "reference_factor": factor, "levers": levers, "classes": summarise(account(rows, factor), reference.results() if reference else None)}
    out = Path(a.results)
    out.mkdir(parents=True, exist_ok=True)
    write_record(out / f"{a.name}.json", report)
    text = markdown(report)
    write_page(out / f"{a.name}.md", text)
    print(text)
    return report


if __name__ == "__main__":
    main()
