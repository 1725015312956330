"""The Markdown report of ``benchmarks/performance.py``, written from its record.

A library module of the benchmark scripts (no command line of its own): ``markdown`` turns the
record the benchmark writes (or rewrites with ``--report-only``) into its report, one function per
section.  The speed levers and the goals also read what the other benchmarks recorded in
``RESULTS``; a record that is missing there leaves its row out.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from crushgen.store import read_manifest
from stop_replay import replay_table

#: the benchmarks' committed records, which the levers and the goals read whatever folder the
#: performance record itself is in
RESULTS = Path(__file__).resolve().parent / "results"
#: the tuning's control: the default deck run a second time on each grain
REPEAT = "default (repeat)"
#: the campaign comparison at the default resolution (benchmarks/campaign_equivalence.py --name)
CAMPAIGN_2500 = "campaign_equivalence_2500.json"
#: the steps each lever saved on the 2,500-sphere campaign (benchmarks/lever_steps.py --name)
LEVER_STEPS_2500 = "lever_steps_2500.json"


def _f(x, fmt=".3g"):
    """``x`` formatted, or "n/a" for a value the record lacks."""
    return "n/a" if x is None else format(x, fmt)


def _load(results: Path, name: str) -> dict | None:
    """A benchmark's record in ``results`` (None where that benchmark was not run)."""
    f = results / name
    return json.loads(f.read_text()) if f.exists() else None


def markdown(r: dict) -> str:
    """The performance report.

    Parameters
    ----------
    r : dict
        The benchmark's record (``performance.json``), with its ``estimates``.

    Returns
    -------
    str
        The Markdown, one section per measured part of the record, then the speed levers and the
        goals.
    """
    L = [*header_lines(r), *scaling_section(r["scaling"])]
    if "overhead" in r:
        L += overhead_section(r["overhead"], r["packing_largest"])
    L += step_economy_section(r["step_economy"], r["scaling"]["runs"][0]["run_dir"])
    if "parallel" in r:
        L += parallel_section(r["parallel"])
    if "tuning" in r:
        L += tuning_section(r["tuning"])
    if "yade" in r:
        L += peer_section(r["yade"])
    L += levers_section(r, RESULTS)
    L += goals_section(r["estimates"], RESULTS)
    return "\n".join(L) + "\n"


def header_lines(r: dict) -> list[str]:
    """Title, engine, machine, code and how loaded the machine was."""
    c = r["contention"]
    return [f"# Performance ({r['mode']} mode)", "",
            (f"Engine: LAMMPS {r['engine']['version']} ({r['engine']['origin']}), {r['machine']['cpus']} CPUs, "
             f"profile `{r['profile']}` (strength scale {_f(r.get('strength_scale'))}, I = 0.01), {r['size_class']} mm grains. "
             f"Run time {r['elapsed'] / 60:.1f} min. Code: crushgen from `{r.get('code', {}).get('crushgen')}` (repository HEAD "
             f"{r.get('code', {}).get('git_head', '')[:7]})."), "",
            (f"**Contention**: load average {c.get('load_average_start')} at the start and {c.get('load_average_end')} at "
             f"the end; other LAMMPS processes on the machine: {c.get('other_lammps_start')} at the start, "
             f"{c.get('other_lammps_end')} at the end. Wall times are then inflated; read ratios within this run and the "
             "CPU seconds (for a serial LAMMPS, its CPU time is its wall time on an idle core)."), ""]


def scaling_section(s: dict) -> list[str]:
    """Section 1: cost per crush against the sphere count, and the fitted growth exponents."""
    L = ["## 1. Cost per crush vs resolution (seed 1, same grain shape)", "",
         ("| spheres | bonds | steps to peak | steps run | LAMMPS wall (s) | LAMMPS CPU (s) | atom-steps/s (wall) | "
          "atom-steps/CPU-s | s/1000 steps (CPU) | pack (s) | bond+geometry (s) | render (s) | end to end (s) | peak RSS LAMMPS (MB) | peak F (N) |"),
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for x in s["runs"]:
        L.append(f"| {x['spheres']} | {x['bonds']} | {x['step_at_peak']} | {x['steps']} | {x['t_lammps']:.1f} | {x['cpu_lammps']:.1f} "
                 f"| {x['atom_steps_per_s']:.3g} | {x['atom_steps_per_cpu_s']:.3g} | {1000 * x['cpu_lammps'] / x['steps']:.3f} "
                 f"| {x['t_pack']:.1f} | {x['t_bond']:.2f} | {x['t_render']:.2f} | {x['t_total']:.1f} | {x['lammps_maxrss_mb']:.0f} | {x['peak_force']:.0f} |")
    L += ["", (f"Fitted growth exponents (time ∝ spheres^k): LAMMPS wall k = {_f(s['exponent_wall'])}, CPU k = "
               f"{_f(s['exponent_cpu'])}, end to end k = {_f(s['exponent_total'])}; steps k = {_f(s['exponent_steps'])} "
               f"(dt ∝ r ∝ N^-1/3 gives 1/3), CPU per step k = {_f(s['exponent_cost_per_step'])}; packing k = {_f(s['exponent_pack'])}."), ""]
    return L


def overhead_section(o: dict, p: dict) -> list[str]:
    """Section 2: crushgen end to end against the bare LAMMPS binary, and the packing's share.

    Parameters
    ----------
    o : dict
        The record's ``overhead``.
    p : dict
        The record's ``packing_largest``.
    """
    ph = o["crushgen"]
    L = [f"## 2. Overhead: crushgen end to end vs bare `lmp -in in.crush` ({o['spheres']} spheres, same deck)", "",
         "| phase | s |", "|---|---|"]
    for k in ("t_pack", "t_bond", "t_render", "t_launch", "t_lammps", "t_parse"):
        L.append(f"| {k[2:]} | {ph[k]:.2f} |")
    b, pc = o["bare"], o["paired_crushgen"]
    L += [f"| **crushgen total** | {o['crushgen_total']:.1f} |", "",
          (f"Side by side on copies of that deck (two processes at once, same load): crushgen's `run_lammps` "
           f"{pc['t_lammps'] + pc['t_launch'] + pc['t_parse']:.1f} s wall / {pc['cpu_lammps']:.1f} s CPU, bare "
           f"`lmp -in in.crush` {b['t_bare']:.1f} s wall / {b['cpu_bare']:.1f} s CPU (same {b['steps']} steps and peak "
           f"{b['peak_force']:.1f} N as crushgen's run: {o['bare_identical']})."), "",
          (f"**Ratio crushgen end to end / bare: {o['ratio_cpu']:.3f}** (CPU: Python phases {o['python_cpu']:.1f} s + "
           f"crushgen's LAMMPS, against the bare LAMMPS); launcher alone {o['ratio_lammps_paired_wall']:.3f} (wall, side by "
           f"side), {o['ratio_lammps_paired_cpu']:.3f} (CPU). Sequential wall times give {o['ratio_wall_sequential']:.3f}, "
           f"which mostly measures how the other jobs' load changed between the runs. The Python phases are "
           f"{100 * o['python_share']:.1f} % of the end-to-end wall time. Goal ≤ 1.05 at 2,500 spheres.")]
    if "at_2500_estimated" in o:
        e = o["at_2500_estimated"]
        g = e["generate_render"]
        L += ["", (f"At 2,500 spheres (quick mode: grain generated and rendered, LAMMPS time from the power-law fit of the "
                   f"CPU times): pack {g['t_pack']:.1f} s, bonds+geometry {g['t_bond']:.2f} s, render {g['t_render']:.2f} s, "
                   f"LAMMPS ≈ {e['lammps_cpu_estimated']:.0f} s → estimated ratio **{e['ratio_estimated']:.3f}**.")]
    L += ["", (f"Packing + bonding at {p['spheres']} spheres: {p['t_pack']:.1f} s + {p['t_bond']:.1f} s against "
               f"{p['t_lammps']:.0f} s of LAMMPS ({100 * p['share']:.1f} % of the crush)."), ""]
    return L


def _stop_rule_text(run_dir: str) -> str:
    """The deck's stop rule as read from a crush's manifest, or a placeholder once the run is gone."""
    if not Path(run_dir).exists():
        return "the deck's rule"
    ld = read_manifest(run_dir)["config"]["loading"]
    return (f"force < {ld['stop_drop']:.0%} of the peak, {ld['stop_travel']:.0%} of the gap past it, "
            f"{ld['stop_broken']:.0%} of the bonds broken")


def step_economy_section(e: dict, first_run_dir: str) -> list[str]:
    """Section 3: steps run against steps to the peak, the stop rules replayed, the quasi-static check.

    Parameters
    ----------
    e : dict
        The record's ``step_economy``.
    first_run_dir : str
        The first scaling crush, whose manifest names the stop rule the crushes ran with.
    """
    L = [f"## 3. Step economy (automatic stop: {_stop_rule_text(first_run_dir)})", "",
         ("| spheres | steps to peak | steps run | ratio | floor of the rule, 1 + stop travel / travel at peak | travel at peak (mm) "
          "| final travel (mm) | bonds broken before 10 % of the peak |"),
         "|---|---|---|---|---|---|---|---|"]
    for x in e["per_run"]:
        L.append(f"| {x['spheres']} | {x['step_at_peak']} | {x['steps']} | {x['ratio']:.2f} | {x.get('floor', float('nan')):.2f} "
                 f"| {x['travel_at_peak_mm']:.3f} | {x['final_travel_mm']:.3f} | {_f(x.get('early_breaks'), '.2%')} |")
    L += ["", "Goal: ratio ≤ 1.3."]
    if e.get("replay", {}).get("rules"):
        L += ["", ("Stop rules replayed on every crush of this run (the platen table at the deck's chunk ends; a "
                   "crush's trajectory before its stop does not depend on the rule, so this is exact):"), "",
              *replay_table(e["replay"]["rules"])]
        L += ["", ("First row: crushgen's default (its replayed step counts reproduce the runs'); second: the "
                   "strength-only setting; then other drops and guards. Over a whole campaign: `stop_rules.md` (175 crushes of "
                   "400 spheres) and `stop_rules-150-spheres.md` (1,360 crushes).")]
    if "quasi_static_benchmark" in e:
        L += ["", _quasi_static_sentence(e["quasi_static_benchmark"])]
    L.append("")
    return L


def _quasi_static_sentence(q: dict) -> str:
    """What ``benchmarks/quasi_static.py`` found, as the step-economy section quotes it."""
    top = q.get("mean_ratio_top")
    ci = q.get("mean_ratio_ci95") or [float("nan")] * 2
    return (f"Not rerun here: `benchmarks/results/quasi_static.md` ({q['grains']} grains, profile {q.get('profile')}"
            f"{', ' + ', '.join(q['overrides']) if q.get('overrides') else ''}) found the support's peak force (the "
            f"crushing force) at I = {q.get('quasi_static_number', 0.01):g} a mean {q['mean_ratio']:.3f}× "
            f"(95 % CI {ci[0]:.2f}-{ci[1]:.2f}) that at a 4× slower platen"
            + (f" (the moving platen's {top:.2f}×)" if top is not None else "")
            + f"; the slower platen costs a mean {np.mean([g['steps_slow'] for g in q['per_grain']]):.0f} "
            f"instead of {np.mean([g['steps'] for g in q['per_grain']]):.0f} steps.")


def parallel_section(p: dict) -> list[str]:
    """Section 4: one crush on 2 MPI ranks against 2 serial crushes at once."""
    L = [f"## 4. Parallel use: 2 MPI ranks per crush vs 2 concurrent serial crushes ({p['spheres']} spheres, seeds {p['seeds']})", "",
         "| split | elapsed (s) | crushes/hour | steps/s (all crushes) | steps per crush |", "|---|---|---|---|---|"]
    for k, name in (("mpi2_sequential", "2 ranks, one crush at a time"), ("serial_concurrent", "2 serial crushes at once")):
        x = p[k]
        L.append(f"| {name} | {x['elapsed']:.1f} | {x['crushes_per_hour']:.1f} | {x['steps_per_s']:.0f} | "
                 + ", ".join(str(y["steps"]) for y in x["runs"]) + " |")
    L += ["", f"Serial-concurrent / MPI throughput: {p['throughput_ratio_serial_over_mpi']:.2f} in crushes, "
              f"{p['step_throughput_ratio_serial_over_mpi']:.2f} in steps (crushes are chaotic: 2 ranks change the step "
              f"count of the same grain). One 2-rank crush is {p['mpi_speedup_per_crush']:.2f}× faster per step than a serial crush "
              f"running beside another. Faster: **{p['faster']}**. `run_sweep`'s default: {p['sweep_default']}"
              + (" — already the faster split." if p["faster"] == "serial_concurrent" else " — not the faster split here."), "",
          ("Under other jobs' load an MPI rank that waits for its partner loses its core to them, which penalises "
           "MPI (the quick run of 2026-12-14, load average 4-8, measured 2.36× for the serial split); on an idle "
           "machine two ranks speed one crush up 1.43-1.66× (`../shared/notes/lammps-bpm-facts.md`), so the two "
           "splits come close, and the serial one never loses: it needs no communication and keeps both cores "
           "busy when one crush ends early."), ""]
    return L


def tuning_section(t: dict) -> list[str]:
    """Section 5: each LAMMPS tuning variant's cost per step and peak against the default deck."""
    noise = t.get("noise")
    L = [f"## 5. LAMMPS tuning ({t['spheres']} spheres, seeds {t['seeds']}, complete crushes, 2 at a time)", "",
         ("| variant | CPU per step vs default (geometric mean of per-grain ratios) | per grain | beyond the noise | "
          "wall per step vs default | mean peak F (N) | peak F vs default |"), "|---|---|---|---|---|---|---|"]
    for name, x in t["variants"].items():
        beyond = {True: "yes", False: "no"}.get(x.get("beyond_noise"), "not measured")
        L.append(f"| {name} | {x['cost_per_step_ratio']:.3f} | {', '.join(f'{v:.2f}' for v in x['cost_per_step_ratio_per_grain'])} "
                 f"| {beyond} | {x['wall_per_step_ratio']:.3f} | {x['peak_force_mean']:.0f} | {x['peak_force_ratio']:.3f} |")
    L += ["", ("Default deck: `neighbor 0.3·r_mean bin`, `neigh_modify every 1 delay 0 check yes`, LAMMPS's default "
               "atom sorting (every 1000 steps), platen table/break dump every 2 µm of travel, thermo once per chunk "
               "(0.25 % of the gap). 'output x5' writes the platen table 5× less often, which also samples the peak "
               "more coarsely.")]
    if noise:
        lo, hi = noise["mean_ratio_band"]
        L.append(f"The default deck ran twice on every grain (the second time last, at another moment); the ratios "
                 f"are against the geometric mean of the two. Their spread gives one run's noise, "
                 f"{noise['run_sd']:.1%} (SD of the log CPU per step), so a variant's mean ratio between {lo:.3f} and "
                 f"{hi:.3f} is within the noise.")
    else:
        L.append("This record has no repeated default run, so the run-to-run noise was not measured.")
    L.append("")
    return L


def peer_section(y: dict) -> list[str]:
    """Section 6: YADE JCFpm on the same aggregate (its own Markdown, from ``benchmarks/yade_peer.py``)."""
    L = ["## 6. Peer: YADE JCFpm on the same aggregate", ""]
    if "error" in y:
        return L + [f"Not measured: {y['error']}", ""]
    return L + [*y.get("markdown", []), ""]


def goals_section(es: dict, results: Path) -> list[str]:
    """The goals: the campaign time projected and as measured, the resolution an hour allows, a cluster.

    Parameters
    ----------
    es : dict
        The record's ``estimates``.
    results : Path
        Where the campaign comparison's record (``CAMPAIGN_2500``) is read.
    """
    campaign = _load(results, CAMPAIGN_2500)
    return ["## Goals", "",
            (f"* Full campaign (5 classes × 35 grains) at 2,500 spheres: per crush ≈ {es['per_crush_2500_s']:.0f} s "
             f"({es['per_crush_2500_source']}; CPU s of LAMMPS + Python phases, i.e. idle-machine wall time), "
             f"{es['concurrent_crushes']} at a time → **≈ {es['campaign_2500_h']:.2f} h** at I = 0.01 "
             f"(≈ {es['campaign_2500_h_at_I_0.0025']:.1f} h at I = 0.0025, 4× the steps): a projection from one "
             "grain of the benchmark's profile, whose strength sets the steps; the campaign as run is below. Goal ≤ 1.5 h."),
            *measured_campaign_lines(results, campaign),
            (f"* One hour on this machine allows {es['per_crush_budget_for_1h_s']:.0f} s per crush: "
             f"≈ **{es['spheres_for_1h']:.0f} spheres** per grain at I = 0.01 (from the fitted power law)."),
            cluster_line(es["cores_for_1h_2500"], campaign), ""]


def cluster_line(projected_core_hours: float, eq: dict | None) -> str:
    """The campaign at 2,500 spheres on a cluster.

    Its core-hours as measured on the slow reference when that campaign was run (its grains'
    strengths set the steps, one benchmark grain does not), else the projection, and the single-core
    workers that finish it in about an hour.

    Parameters
    ----------
    projected_core_hours : float
        The projection from the scaling runs.
    eq : dict or None
        The campaign comparison's record (``CAMPAIGN_2500``), or None where it was not run.
    """
    if eq:
        hours = eq["cost"][eq["labels"][0]]["crush_hours"]
        source = (f"measured on the {eq['labels'][0]} campaign, {CAMPAIGN_2500.replace('.json', '.md')}; "
                  f"the one-grain projection above gives {projected_core_hours:.1f}")
    else:
        hours, source = projected_core_hours, "projected"
    return (f"* The rest on a cluster: the campaign at 2,500 spheres is {hours:.1f} core-hours of independent serial "
            f"crushes ({source}), so `crushgen sweep --slurm --workers {math.ceil(hours)}` (or `--scheduler` with as "
            "many single-core workers) finishes it in about an hour.")


def measured_campaign_lines(results: Path, eq: dict | None, workers: int = 2) -> list[str]:
    """The 2,500-sphere campaigns as run (fast settings against the slow reference).

    Each one's wall time on ``workers`` cores from its crushes' summed wall times, the equivalence
    verdict with what it rests on (class by class, pooled, the test's own false-failure rate), and
    any replicate draws of single classes (``campaign_equivalence_2500_*.json`` in ``results``).

    Parameters
    ----------
    results : Path
        Where the replicate draws' records are read.
    eq : dict or None
        The record of ``CAMPAIGN_2500``, or None where it was not run.
    workers : int
        Cores the crush-hours are shared by.
    """
    if not eq:
        return [f"* Not yet measured on whole campaigns ({CAMPAIGN_2500} is missing)."]
    ref, fast = (eq["cost"][k] for k in eq["labels"])
    verdict = "equivalent" if eq["passes"] else "**not** equivalent"
    lines = [(f"* Measured ({CAMPAIGN_2500.replace('.json', '.md')}): {eq['labels'][1]}, {fast['crushes']} crushes, "
              f"{fast['crush_hours']:.2f} crush-hours → **{fast['crush_hours'] / workers:.2f} h** on {workers} cores, "
              f"{fast['mean_steps']:.0f} steps per crush; {eq['labels'][0]}: {ref['crush_hours']:.2f} crush-hours → "
              f"{ref['crush_hours'] / workers:.2f} h, {ref['mean_steps']:.0f} steps; {verdict} by the 3 % test. "
              f"Hours on {workers} cores are the crush-hours shared by the cores: a campaign's wall time adds its tail "
              "(fewer grains left than cores) and any part stopped by hand; each campaign's README gives it as run.")]
    lines.append(_verdict_detail(eq))
    for f in sorted(results.glob(CAMPAIGN_2500.replace(".json", "_*.json"))):
        rep = json.loads(f.read_text())
        c = rep["classes"]
        ratios = ", ".join(f"{x['size_class']} σ0 ×{x['sigma0_ratio']:.3f}, paired ×{x['paired_sigma_ratio']:.3f} "
                           f"({x['paired_sigma_ratio_ci'][0]:.3f}-{x['paired_sigma_ratio_ci'][1]:.3f})" for x in c)
        lines.append(f"* Replicate draw ({f.with_suffix('.md').name}, {sum(x['n'] for x in c)} grains of other seeds): "
                     f"{ratios}: {'equivalent' if rep['passes'] else '**not** equivalent'} by the 3 % test.")
    return lines


def _verdict_detail(eq: dict) -> str:
    """What a campaign comparison's verdict rests on: per class the 3 % test and the interval test, pooled
    the paired ratio, and how often the per-class test fails with no bias at all."""
    c = eq["classes"]
    within = [x["size_class"] for x in c if not x["sigma0_within_tolerance"]]
    inside = sum(x["inside_each_other"] for x in c)
    text = (f"  Class by class: σ0 within 3 % in {len(c) - len(within)} of {len(c)} classes"
            + (f" (not in {', '.join(within)})" if within else "")
            + f"; σ0 and m inside each other's 95 % intervals in {inside} of {len(c)}.")
    if eq.get("pooled"):
        p = eq["pooled"]
        text += (f" Pooled over {p['n']} grains the paired σ ratio is {p['paired_sigma_ratio']:.3f} "
                 f"({p['paired_sigma_ratio_ci'][0]:.3f}-{p['paired_sigma_ratio_ci'][1]:.3f}, Wilcoxon p {p['wilcoxon_p']:.2f}).")
    if eq.get("null_failure_rate"):
        text += (f" With no bias at all the per-class test fails in {eq['null_failure_rate']['any_class']:.1%} of "
                 "campaigns like these (its false-failure rate).")
    return text


# ---------------------------------------------------------------------------------------------
# the speed levers


def levers_section(r: dict, results: Path) -> list[str]:
    """How each speed lever contributes: its cost factor and what it does to the peak.

    Parameters
    ----------
    r : dict
        The performance record (its parallel and tuning sections give a lever each).
    results : Path
        Where the other benchmarks' records are read (each names its run).

    Returns
    -------
    list of str
        The levers' table, then one paragraph per whole-campaign comparison.
    """
    rows = [*_quasi_static_lever(results),
            ("mass scaling S at fixed I", "none: dt ∝ √S and v ∝ 1/√S cancel",
             "none: bond damping is set as a fraction of critical with the scaled mass, so S is a change of units",
             "`generator/micro.py`"),
            *_timestep_lever(results), *_mass_floor_lever(results), *_stop_rule_lever(results),
            *_approach_lever(results),
            *_knob_row(results, "convergence-intact_speedup.json", 1.0, 4.0,
                       "intact speed-up 4 (the platen 4× faster until 0.5 % of the bonds are broken)",
                       "bonds broken before 10 % of the peak {early}", early=True),
            *lever_steps_rows(results)]
    if "parallel" in r:
        p = r["parallel"]
        rows.append(("2 serial crushes at once instead of one 2-rank crush", f"throughput ×{p['throughput_ratio_serial_over_mpi']:.2f}",
                     "none (each crush serial)", "section 4"))
    rows.append(("fixed box boundaries instead of shrink-wrapped", ("×3.3 at 987 spheres (cost per step no longer grows "
                 "when fragments fly off)"), "none", "`../shared/notes/lammps-bpm-facts.md`"))
    if "tuning" in r:
        rows.append(tuning_lever_row(r["tuning"]))
    L = ["## Speed levers and what each contributes", "",
         "| lever | cost | effect on the result | measured in |", "|---|---|---|---|",
         *[f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows], ""]
    return L + campaign_comparison_lines(results)


def _quasi_static_lever(results: Path) -> list[tuple]:
    """The platen speed the quasi-static number sets, against the laboratory's, from quasi_static.json."""
    qs = _load(results, "quasi_static.json")
    if not (qs and qs.get("mean_ratio") is not None):
        return []
    lab = 1e-3 / 60  # the study's 1 mm/min
    from crushgen.config import load_config

    scale = load_config(profile=qs.get("profile")).loading.density_scale
    return [("quasi-static number I = 0.01 (platen speed with mass scaling S, effective speed v·√S)",
             (f"×{qs['default_speed'] * math.sqrt(scale) / lab:.0f} faster than the laboratory's 1 mm/min "
              f"(v = {qs['default_speed']:.3g} m/s, S = {scale:g})"),
             (f"support peak {qs['mean_ratio']:.3f}× (95 % CI {qs['mean_ratio_ci95'][0]:.2f}-"
              f"{qs['mean_ratio_ci95'][1]:.2f}) that at I = 0.0025, {qs['grains']} grains"), "quasi_static.md")]


def _timestep_lever(results: Path) -> list[tuple]:
    """The time step factor doubled, from the convergence of ``loading.timestep_factor``."""
    conv = _load(results, "convergence-timestep_factor.json")
    by = {c["value"]: c for c in conv["table"]} if conv else {}
    if not (0.1 in by and 0.2 in by):
        return []
    a, b = by[0.1], by[0.2]
    return [("timestep factor 0.1 → 0.2", f"steps ×{b['mean_steps'] / a['mean_steps']:.2f}",
             (f"peak {b['ratio_to_reference']['mean'] / a['ratio_to_reference']['mean']:.3f}× (10 grains; "
              f"0.3 still passes, 0.4 breaks {by.get(0.4, {}).get('early_breaks', float('nan')):.1%} of the "
              "bonds before the load)"), "convergence-timestep_factor.md")]


def _mass_floor_lever(results: Path) -> list[tuple]:
    """The mass floor, shown where the time step factor 0.4 was also measured with it."""
    floored = _load(results, "convergence-timestep_factor-mass_floor1.json")
    at = {c["value"]: c for c in floored["table"]} if floored else {}
    if 0.4 not in at:
        return []
    return _knob_row(results, "convergence-mass_floor.json", 0.0, 1.0,
                     "mass floor 1 (no sphere lighter than one of the mean radius) at timestep factor 0.2",
                     f"with it, factor 0.4 breaks {at[0.4]['early_breaks']:.1%} of the bonds before the load: the "
                     "floor spends the margin a larger factor would, so the two do not combine")


def _stop_rule_lever(results: Path) -> list[tuple]:
    """The strength-only stop setting against the default rule, from the campaign replay (stop_rules.json)."""
    sr = _load(results, "stop_rules.json")
    if not sr:
        return []
    rules = {(x["stop_drop"], x["stop_travel"], x["stop_broken"]): x for x in sr["rules"]}
    old, new = rules.get((0.3, 0.03, 0.02)), rules.get((0.6, 0.01, 0.15))
    if not (old and new):
        return []
    ws = {tuple(w["rule"]): w for w in sr.get("weibull_summary", [])}
    w = ws.get((0.6, 0.01, 0.15), {})
    modes = {tuple(m["rule"]): m for m in sr.get("modes", [])}
    mode_i = ""
    if (0.6, 0.01, 0.15) in modes and (0.3, 0.03, 0.02) in modes:
        mode_i = (f"; Mode I in {modes[(0.6, 0.01, 0.15)]['I']} crushes instead of "
                  f"{modes[(0.3, 0.03, 0.02)]['I']} (fragments judged before the grain splits)")
    return [("strength-only stop setting (60 %, 1 %, 15 %) instead of the default (30 %, 3 %, 2 %)",
             (f"steps ×{new['mean_ratio'] / old['mean_ratio']:.2f} ({old['mean_ratio']:.2f} → "
              f"{new['mean_ratio']:.2f} × the steps to the peak)"),
             (f"σ0 {w.get('sigma0_ratio_min', float('nan')):.3f}-{w.get('sigma0_ratio_max', float('nan')):.3f}×, "
              f"m ≥ {w.get('m_ratio_min', float('nan')):.3f}× per class, {sr['crushes']} crushes" + mode_i),
             "stop_rules.md")]


def _approach_lever(results: Path) -> list[tuple]:
    """Upper bounds of a fast approach or a platen faster while intact, from approach.json."""
    ap = _load(results, "approach.json")
    if not (ap and "share_of_all_steps" in ap):
        return []
    o = ap["share_of_all_steps"]
    return [("a fast approach (until the support carries 1 % / 5 % of the peak; not built) or a platen "
             "faster while no bonds break (until 0.5 % / 1 % are broken: loading.intact_speedup)",
             (f"at most steps ×{1 - o['seating_0.01']:.2f} / ×{1 - o['seating_0.05']:.2f}, or "
              f"×{1 - o['intact_0.005']:.2f} / ×{1 - o['intact_0.01']:.2f}, at an infinitely fast platen"),
             f"upper bounds read from {ap['crushes']} recorded crushes (the platen starts on the grain: the "
             "first steps seat it, they are no travel through air)", "approach.md")]


def _knob_row(results: Path, name: str, reference: float, value: float, lever: str, note: str,
              early: bool = False) -> list[tuple]:
    """A speed-lever row from a convergence benchmark (benchmarks/convergence.py): the steps to the peak
    and run, and the peak, at ``value`` against ``reference`` on the same grains (none if not measured)."""
    conv = _load(results, name)
    by = {c["value"]: c for c in conv["table"]} if conv else {}
    if reference not in by or value not in by:
        return []
    a, b = by[reference], by[value]
    if early:
        note = note.format(early=f"{b['early_breaks']:.2%} against {a['early_breaks']:.2%}")
    return [(lever,
             (f"steps to the peak ×{b['mean_step_at_peak'] / a['mean_step_at_peak']:.2f}, steps run "
              f"×{b['mean_steps'] / a['mean_steps']:.2f} (after the peak a grain comes apart on a new path)"),
             f"peak {b['ratio_to_reference']['mean']:.3f}× ({len(conv['seeds'])} grains); {note}", name.replace(".json", ".md"))]


def lever_steps_rows(results: Path) -> list[tuple]:
    """The levers of the 2,500-sphere fast campaign, each with the steps it saved on the campaign's own
    crushes, and the reference's steps that accounting predicts against those it ran."""
    ls = _load(results, LEVER_STEPS_2500)
    if not ls:
        return []
    every, lv = ls["classes"][-1], ls["levers"]
    check = ""
    if "reference_steps" in every:
        check = (f"; all three predict {every['predicted_reference_steps']:.0f} steps a crush without them, the "
                 f"reference ran {every['reference_steps']:.0f} (×{every['predicted_over_measured']:.2f}; to the peak "
                 f"×{every['predicted_over_measured_peak']:.2f}); together ×{every['measured_saving']:.2f} the steps")
    where = LEVER_STEPS_2500.replace(".json", ".md")
    effect = "on the campaign's σ0, m and modes: `campaign_equivalence_2500.md`"
    return [
        (f"time step factor {ls['reference_factor']:g} → {lv['loading.timestep_factor']:g} (campaign at 2,500 spheres)",
         f"steps ×{1 / every['dt_factor']:.2f} ({every['crushes']} crushes)", effect, where),
        (f"intact speed-up {lv['loading.intact_speedup']:g} (campaign at 2,500 spheres)",
         f"steps ×{1 / every['intact_factor']:.2f} ({every['share_intact']:.1%} of the steps run fast while intact)",
         effect, where),
        (f"post-peak speed-up {lv['loading.post_peak_speedup']:g} (campaign at 2,500 spheres)",
         f"steps ×{1 / every['post_peak_factor']:.2f} ({every['share_fast']:.1%} of the steps run fast after the peak)"
         + check, effect, where),
    ]


def tuning_lever_row(t: dict) -> tuple:
    """The levers-table row of the LAMMPS tuning: the cheapest variant, and whether it is beyond the
    run-to-run noise the repeated default measured."""
    name, best = min(((n, x) for n, x in t["variants"].items() if n not in ("default", REPEAT)),
                     key=lambda nx: nx[1]["cost_per_step_ratio"])
    if "noise" not in t:
        verdict = "not kept (the run-to-run noise was not measured in this record)"
    elif best["beyond_noise"]:
        verdict = (f"beyond the run-to-run noise ({t['noise']['run_sd']:.0%} a run): a candidate, not adopted before a "
                   "campaign comparison")
    else:
        verdict = f"not kept: within the run-to-run noise ({t['noise']['run_sd']:.0%} a run)"
    return ("neighbour skin, sorting, output interval", f"best ({name}) ×{best['cost_per_step_ratio']:.2f} per step: {verdict}",
            f"peak {best['peak_force_ratio']:.3f}×", "section 5")


def campaign_comparison_lines(results: Path) -> list[str]:
    """One paragraph per campaign comparison ``benchmarks/campaign_equivalence.py`` wrote in ``results``
    (the same grains, other settings): the verdict, the largest σ0 change and the steps per crush."""
    L = []
    for f in sorted(results.glob("campaign_equivalence*.json")):
        eq = json.loads(f.read_text())
        ok = "equivalent" if eq["passes"] else "not equivalent"
        c0, c1 = (eq["cost"][k] for k in eq["labels"])
        worst = max(eq["classes"], key=lambda x: abs(x["sigma0_ratio"] - 1))
        L += [(f"On a whole campaign (`{f.with_suffix('.md').name}`): {eq['labels'][1]} against "
               f"{eq['labels'][0]}, {c1['crushes']} grains of the same seeds: **{ok}** by the test (every class's σ0 "
               f"within 3 % and σ0, m inside each other's intervals); largest σ0 change {worst['sigma0_ratio']:.3f}× "
               f"in {worst['size_class']}; {c1['mean_steps'] / c0['mean_steps']:.2f}× the steps per crush."), ""]
    return L
