"""Performance of a crush (issue 8): cost vs resolution, overhead, step economy, parallel split, tuning, peer.

    benchmarks/run --quick          # 250/500/1000 spheres, under 15 min on a 2-core machine -> performance-quick.md
    benchmarks/run                  # full: 500-10,000 spheres, 2,500-sphere overhead and parallel tests (about an hour) -> performance.md
    benchmarks/run --replay DIR     # stop rules replayed on every crush under DIR -> stop_rules.md

Every crush is a 9-12 mm grain of the default profile (``qiu2023-basalt``, the study's campaign's,
I = 0.01; its strength scale is recorded in the report) with ``packing.spheres`` set, seed 1 unless said otherwise.  Each measured crush
runs in a fresh Python process (spawned), so ``getrusage(RUSAGE_CHILDREN)`` there is that one
LAMMPS's peak memory and CPU time.  CPU time of a serial LAMMPS is the contention-robust cost:
on a machine shared with other jobs, wall times are inflated but their *ratios* within one run,
and the CPU seconds, still mean something.

Sections (all in ``benchmarks/results/performance.json`` and ``.md``; ``performance-quick.*`` for --quick):

1. scaling: steps to the peak, steps run, wall and CPU time, atom-steps/s, peak RSS per sphere
   count, and the fitted exponent of time vs spheres;
2. overhead: crushgen end to end (generate+pack, render, LAMMPS, parse) vs the bare binary on
   the same deck; packing time at the largest resolution;
3. step economy: steps run / steps to the peak with the automatic stop;
4. parallel: 2 MPI ranks per crush vs 2 concurrent serial crushes, same grains;
5. tuning: neighbour skin, atom sorting, output interval, each a ratio vs the default deck;
6. peer: YADE JCFpm on the same aggregate (``benchmarks/yade_peer.py``), when ``yade`` is installed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from crushgen.store import read_manifest
from crush_runs import (PROFILE, SIZE, bare, copy_inputs, crush, early_breaks, edit_deck, fresh_processes, generate,
                        grain_config, one)
from performance_report import REPEAT, markdown
from provenance import code_version, load_average, other_lammps, write_page, write_record
from stop_replay import replay_campaign, replay_stop_rules

HERE = Path(__file__).resolve().parent
CAMPAIGN = 5 * 35  # crushes in a full campaign

#: the tuning's deck variants, each a list of ``edit_deck`` edits of the default deck
TUNING_VARIANTS = {
    "default": [],
    "skin x0.5": [[r"^(neighbor\s+)(\S+)", lambda m: f"{m.group(1)}{float(m.group(2)) * 0.5:.6g}"]],
    "skin x2": [[r"^(neighbor\s+)(\S+)", lambda m: f"{m.group(1)}{float(m.group(2)) * 2:.6g}"]],
    "sort off": [[r"^(read_data.*)$", r"\1\natom_modify     sort 0 0.0"]],
    "output x5": [[r"^(fix\s+platen_table all print )(\d+)", lambda m: f"{m.group(1)}{int(m.group(2)) * 5}"],
                  [r"^(dump\s+breaks all local )(\d+)", lambda m: f"{m.group(1)}{int(m.group(2)) * 5}"],
                  [r"^(bond_style\s+bpm/rotational store/local brk )(\d+)",
                   lambda m: f"{m.group(1)}{int(m.group(2)) * 5}"]],
    # the same deck again, last so it runs at another moment than the first: the run-to-run
    # noise every other variant is judged against
    REPEAT: [],
}


# ---------------------------------------------------------------------------------------------
# analysis helpers


def fit_exponent(n, t) -> float | None:
    """Exponent k of ``t ∝ n^k`` fitted in log-log (None from fewer than two points)."""
    n, t = np.asarray(n, float), np.asarray(t, float)
    if len(n) < 2:
        return None
    return float(np.polyfit(np.log(n), np.log(t), 1)[0])


def power_law(n, t, at: float) -> float:
    """The power law fitted to ``t`` against ``n``, evaluated at ``n = at``."""
    slope, icpt = np.polyfit(np.log(np.asarray(n, float)), np.log(np.asarray(t, float)), 1)
    return float(np.exp(icpt + slope * np.log(at)))


def solve_power_law(n, t, target: float) -> float:
    """The ``n`` at which the power law fitted to ``t`` against ``n`` reaches ``target``."""
    slope, icpt = np.polyfit(np.log(np.asarray(n, float)), np.log(np.asarray(t, float)), 1)
    return float(np.exp((np.log(target) - icpt) / slope))


# ---------------------------------------------------------------------------------------------
# the command line and the run's phases


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The benchmark's command line (``--help``)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small resolutions; under 15 min on an idle 2-core machine")
    ap.add_argument("--sizes", help="comma-separated sphere counts for the scaling (overrides the mode)")
    ap.add_argument("--out", default="runs/performance", help="scratch directory (emptied first)")
    ap.add_argument("--results", default=str(HERE / "results"))
    ap.add_argument("--no-yade", action="store_true", help="skip the YADE peer")
    ap.add_argument("--yade-timeout", type=float, default=None, help="seconds per YADE run")
    ap.add_argument("--smoke", action="store_true", help=argparse.SUPPRESS)  # tiny grains: tests the script
    ap.add_argument("--skip", default="", help="comma-separated sections to skip: overhead,parallel,tuning,yade")
    ap.add_argument("--replay", metavar="DIR", help="replay stop rules on every crush under DIR (writes stop_rules.md)")
    ap.add_argument("--replay-name", default="stop_rules", help="file stem of the replay's report")
    ap.add_argument("--replay-modes", action="store_true", help="also classify each crush's failure mode under each rule")
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite performance.md from performance.json (replaying stop rules on its run directories where they "
                    "still exist; "
                    "with --quick, performance-quick.*)")
    return ap.parse_args(argv)


def resolutions(a: argparse.Namespace) -> dict:
    """The sphere counts and seeds of each phase, by mode (quick, full, or the tests' smoke)."""
    quick = a.quick
    plan = {
        "sizes": [int(s) for s in a.sizes.split(",")] if a.sizes else ([250, 500, 1000] if quick else [500, 1000, 2500, 5000, 10000]),
        "overhead_n": 1000 if quick else 2500,
        "parallel_n": 1000 if quick else 2500,
        "tuning_n": 500 if quick else 1000,
        "tuning_seeds": [1, 2, 3] if quick else [1, 2, 3, 4, 5],
    }
    if a.smoke:
        plan.update(sizes=[200, 300], overhead_n=300, parallel_n=200, tuning_n=200, tuning_seeds=[1, 2])
    return plan


def run_header(quick: bool, engine) -> dict:
    """The record's opening: mode, grains, engine, machine, the machine's load and the code."""
    return {
        "mode": "quick" if quick else "full",
        "profile": PROFILE,
        "strength_scale": grain_config(2500, 1).bonds.strength_scale,
        "size_class": SIZE,
        "engine": engine.describe(),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": sys.version.split()[0]},
        "contention": {"load_average_start": load_average(), "other_lammps_start": other_lammps()},
        "code": code_version(),
    }


def scaling_phase(sizes: list[int], out: Path, engine, log) -> dict:
    """Phase 1: one crush per sphere count, one at a time, and the growth exponents of its costs."""
    scaling = []
    for n in sizes:
        log(f"scaling: {n} spheres")
        scaling.append(one(crush, {"spheres": n, "seed": 1, "out": str(out / "scaling"), "engine": engine,
                                   "label": f"scaling-{n}"}))
        r = scaling[-1]
        log(f"  {r['steps']} steps, peak at {r['step_at_peak']}, LAMMPS {r['t_lammps']:.1f} s (cpu {r['cpu_lammps']:.1f} s)")
    ns = [r["spheres"] for r in scaling]
    return {
        "runs": scaling,
        "exponent_wall": fit_exponent(ns, [r["t_lammps"] for r in scaling]),
        "exponent_cpu": fit_exponent(ns, [r["cpu_lammps"] for r in scaling]),
        "exponent_total": fit_exponent(ns, [r["t_total"] for r in scaling]),
        "exponent_steps": fit_exponent(ns, [r["steps"] for r in scaling]),
        "exponent_cost_per_step": fit_exponent(ns, [r["cpu_lammps"] / r["steps"] for r in scaling]),
        "exponent_pack": fit_exponent(ns, [r["t_pack"] for r in scaling]),
    }


def overhead_phase(scaling: list[dict], overhead_n: int, quick: bool, out: Path, engine, log) -> dict:
    """Phase 2: crushgen's launch and parse against the bare binary on copies of one deck, side by side.

    Returns
    -------
    dict
        The record's ``overhead`` and ``packing_largest`` (the packing's share at the largest count).
    """
    base = next((r for r in scaling if r["spheres"] == overhead_n or abs(r["spheres"] - overhead_n) < 5), None)
    if base is None:
        log(f"overhead: crushgen end to end at {overhead_n} spheres")
        base = one(crush, {"spheres": overhead_n, "seed": 1, "out": str(out / "overhead"), "engine": engine})
    log(f"overhead: crushgen's launch+parse and bare lmp on copies of the same deck ({base['spheres']} spheres), "
        "side by side (same machine load)")
    paired = copy_inputs(base["run_dir"], out / "overhead-crushgen")
    with fresh_processes(2) as pool:
        fut_c = pool.submit(crush, {"run_dir": str(paired), "engine": engine, "label": "overhead"})
        fut_b = pool.submit(bare, {"run_dir": base["run_dir"], "dst": str(out / "bare"), "engine": engine})
        c, b = fut_c.result(), fut_b.result()
    phases = {k: base[k] for k in ("t_generate", "t_pack", "t_bond", "t_render", "t_launch", "t_lammps", "t_parse")}
    python = base["cpu_generate"] + base["t_render"] + c["t_parse"] + c["t_launch"]
    oh = {
        "spheres": base["spheres"],
        "crushgen": phases,
        "crushgen_total": base["t_total"],
        "paired_crushgen": {k: c[k] for k in ("t_launch", "t_lammps", "t_parse", "cpu_lammps", "steps", "peak_force")},
        "bare": b,
        # run side by side: the launcher's own cost, free of the load changing between runs
        "ratio_lammps_paired_wall": (c["t_lammps"] + c["t_launch"] + c["t_parse"]) / b["t_bare"],
        "ratio_lammps_paired_cpu": c["cpu_lammps"] / b["cpu_bare"],
        # end to end: CPU of the Python phases + crushgen's LAMMPS, against the bare LAMMPS's CPU
        "ratio_cpu": (python + c["cpu_lammps"]) / b["cpu_bare"],
        # the same with wall times of the sequential scaling run (inflated by the other jobs' load)
        "ratio_wall_sequential": base["t_total"] / b["t_bare"],
        "python_share": (base["t_total"] - base["t_lammps"]) / base["t_total"],
        "python_cpu": python,
        "bare_identical": b["steps"] == base["steps"] and abs(b["peak_force"] - base["peak_force"]) <= 1e-9 * base["peak_force"],
    }
    if quick:
        log("overhead: generate + render at 2500 spheres (no crush)")
        g = one(generate, {"spheres": 2500, "seed": 1, "out": str(out / "pack2500")})
        est = power_law([r["spheres"] for r in scaling], [r["cpu_lammps"] for r in scaling], g["spheres"])
        py = g["cpu_generate"] + g["t_render"] + c["t_parse"] * 2.5 + c["t_launch"]
        oh["at_2500_estimated"] = {"generate_render": g, "lammps_cpu_estimated": est,
                                   "ratio_estimated": (est + py) / est}
    big = max(scaling, key=lambda r: r["spheres"])
    return {"overhead": oh,
            "packing_largest": {"spheres": big["spheres"], "t_pack": big["t_pack"], "t_bond": big["t_bond"],
                                "t_generate": big["t_generate"], "t_lammps": big["t_lammps"],
                                "share": big["t_generate"] / big["t_total"]}}


def step_floor(run: dict) -> float:
    """The least steps / steps-to-peak the deck's stop rule allows a crush.

    The platen moves at constant speed, so steps are proportional to travel, and the rule runs at
    least ``stop_travel`` past the peak.
    """
    return 1 + deck_of(run["run_dir"])["stop_travel"] / run["travel_at_peak"]


def step_economy_phase(scaling: list[dict]) -> dict:
    """Phase 3: steps run against steps to the peak for each scaling crush, and the quasi-static check."""
    economy = {
        "per_run": [{"spheres": r["spheres"], "step_at_peak": r["step_at_peak"], "steps": r["steps"],
                     "ratio": r["steps"] / max(1, r["step_at_peak"]),
                     "travel_at_peak_mm": 1e3 * r["travel_at_peak"], "final_travel_mm": 1e3 * r["final_travel"],
                     "floor": step_floor(r), "early_breaks": early_breaks(r["run_dir"])}
                    for r in scaling],
    }
    qs = quasi_static_summary(HERE / "results")
    if qs:
        economy["quasi_static_benchmark"] = qs
    return economy


def parallel_phase(parallel_n: int, out: Path, engine, log) -> dict:
    """Phase 4: the same grains as one crush at a time on 2 MPI ranks, then as 2 serial crushes at once."""
    seeds = [2, 3]
    log(f"parallel: rendering seeds {seeds} at {parallel_n} spheres")
    dirs = {s: one(generate, {"spheres": parallel_n, "seed": s, "out": str(out / "parallel-src")}) for s in seeds}

    def copy(seed: int, tag: str) -> str:
        return str(copy_inputs(dirs[seed]["run_dir"], out / "parallel" / f"{tag}-seed{seed}"))

    log("parallel: A = 2 MPI ranks per crush, one crush after the other")
    t0 = time.perf_counter()
    mpi_runs = [one(crush, {"run_dir": copy(s, "mpi2"), "engine": engine, "ranks": 2, "seed": s}) for s in seeds]
    t_mpi = time.perf_counter() - t0
    log(f"  {t_mpi:.1f} s for {len(seeds)} crushes")
    log("parallel: B = 2 concurrent serial crushes")
    t0 = time.perf_counter()
    with fresh_processes(2) as pool:
        ser_runs = list(pool.map(crush, [{"run_dir": copy(s, "serial"), "engine": engine, "ranks": 1, "seed": s}
                                         for s in seeds]))
    t_ser = time.perf_counter() - t0
    log(f"  {t_ser:.1f} s for {len(seeds)} crushes")
    steps_mpi = sum(r["steps"] for r in mpi_runs)
    steps_ser = sum(r["steps"] for r in ser_runs)
    p = {
        "spheres": parallel_n,
        "seeds": seeds,
        "mpi2_sequential": {"elapsed": t_mpi, "crushes_per_hour": 3600 * len(seeds) / t_mpi,
                            "steps_per_s": steps_mpi / t_mpi, "runs": mpi_runs},
        "serial_concurrent": {"elapsed": t_ser, "crushes_per_hour": 3600 * len(seeds) / t_ser,
                              "steps_per_s": steps_ser / t_ser, "runs": ser_runs},
        # crushes are chaotic: the same grain takes other step counts with 2 ranks, so compare steps/s too
        "throughput_ratio_serial_over_mpi": (len(seeds) / t_ser) / (len(seeds) / t_mpi),
        "step_throughput_ratio_serial_over_mpi": (steps_ser / t_ser) / (steps_mpi / t_mpi),
        "mpi_speedup_per_crush": float(np.mean([s["s_per_1000_steps"] for s in ser_runs])
                                       / np.mean([m["s_per_1000_steps"] for m in mpi_runs])),
    }
    p["faster"] = "serial_concurrent" if p["step_throughput_ratio_serial_over_mpi"] > 1 else "mpi2_sequential"
    p["sweep_default"] = ("run_sweep: LocalCluster(n_workers=--workers 2, threads_per_worker=1), each worker one "
                          "run_lammps with ranks = run.mpi_ranks = 1 (config default): 2 concurrent serial crushes")
    return p


def tuning_phase(tuning_n: int, tuning_seeds: list[int], out: Path, engine, log) -> dict:
    """Phase 5: every deck variant of ``TUNING_VARIANTS`` on each grain, two crushes at a time."""
    log(f"tuning: rendering seeds {tuning_seeds} at {tuning_n} spheres")
    src = {s: one(generate, {"spheres": tuning_n, "seed": s, "out": str(out / "tuning-src")}) for s in tuning_seeds}
    specs = []
    for s in tuning_seeds:  # grain-major: every variant of a grain runs close in time
        for name, edits in TUNING_VARIANTS.items():
            slug = re.sub(r"\W+", "_", name).strip("_")
            dst = copy_inputs(src[s]["run_dir"], out / "tuning" / f"seed{s}-{slug}")
            edit_deck(str(dst), edits)
            specs.append({"run_dir": str(dst), "engine": engine, "seed": s, "label": name})
    log(f"tuning: {len(specs)} crushes, 2 at a time")
    with fresh_processes(2) as pool:
        runs = list(pool.map(crush, specs))
    table, noise = tuning_table(runs, list(TUNING_VARIANTS))
    return {"spheres": tuning_n, "seeds": tuning_seeds, "variants": table, "noise": noise, "runs": runs}


def peer_phase(scaling: list[dict], timeout: float, out: Path, log) -> dict:
    """Phase 6: YADE JCFpm on the aggregate of the first scaling crush of at least 900 spheres."""
    peer = next((r for r in scaling if r["spheres"] >= 900), scaling[-1])
    peer_dir = peer["run_dir"]
    if not shutil.which("yade"):
        return {"error": "yade is not installed (Debian: apt-get install yade)"}
    log(f"peer: YADE JCFpm on {peer_dir}")
    cmd = [sys.executable, str(HERE / "yade_peer.py"), peer_dir, "--out", str(out / "yade"), "--calibrate",
           "--lammps-cpu", str(peer["cpu_lammps"])]
    cmd += ["--timeout", str(timeout)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    try:
        return json.loads((out / "yade" / "yade_peer.json").read_text())
    except OSError:
        return {"error": f"yade_peer.py exited {proc.returncode}", "stderr": proc.stderr[-3000:]}


def _logger(t_begin: float):
    """A progress printer stamping each message with the seconds since ``t_begin``."""
    def log(msg: str) -> None:
        print(f"[{time.time() - t_begin:7.1f} s] {msg}", flush=True)
    return log


def _fresh_scratch(path: str) -> Path:
    """The scratch folder ``path``, emptied (made if missing)."""
    out = Path(path).resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    return out


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark (or only its stop-rule replay, or only its report) and write its record.

    Parameters
    ----------
    argv : list of str, optional
        The command line (``sys.argv[1:]`` when None).

    Returns
    -------
    dict
        The record written.
    """
    a = parse_args(argv)
    if a.replay:
        return replay_campaign(Path(a.replay).resolve(), Path(a.results), a.replay_name, a.replay_modes)
    if a.report_only:
        return rewrite(Path(a.results), report_stem(a.quick))

    from crushgen.runs.engine import find_engine

    quick, plan = a.quick, resolutions(a)
    skip = set(filter(None, a.skip.split(",")))
    out = _fresh_scratch(a.out)
    engine = find_engine()
    t_begin = time.time()
    log = _logger(t_begin)
    report = run_header(quick, engine)
    report["scaling"] = scaling_phase(plan["sizes"], out, engine, log)
    scaling = report["scaling"]["runs"]
    if "overhead" not in skip:
        report.update(overhead_phase(scaling, plan["overhead_n"], quick, out, engine, log))
    report["step_economy"] = step_economy_phase(scaling)
    if "parallel" not in skip:
        report["parallel"] = parallel_phase(plan["parallel_n"], out, engine, log)
    if "tuning" not in skip:
        report["tuning"] = tuning_phase(plan["tuning_n"], plan["tuning_seeds"], out, engine, log)
    if "yade" not in skip and not a.no_yade:
        report["yade"] = peer_phase(scaling, a.yade_timeout or (300 if quick else 1800), out, log)

    report["step_economy"]["replay"] = replay_stop_rules(crush_dirs(report))
    report["contention"].update({"load_average_end": load_average(), "other_lammps_end": other_lammps()})
    report["elapsed"] = time.time() - t_begin
    report["estimates"] = estimates(report)
    res = Path(a.results)
    res.mkdir(parents=True, exist_ok=True)
    write_record(res / f"{report_stem(quick)}.json", report, default=str)
    md = markdown(report)
    write_page(res / f"{report_stem(quick)}.md", md)
    print(md)
    return report


# ---------------------------------------------------------------------------------------------
# the record


def deck_of(run_dir: str) -> dict:
    """The deck settings a run directory's manifest records."""
    return read_manifest(run_dir)["deck"]


def crush_dirs(report: dict) -> list[str]:
    """The run directories of a record's crushes whose platen tables the stop-rule replay can read.

    The tuning's 'output x5' variant is left out: its platen table is written five times less often,
    so its rows miss chunk ends at which the deck's rule was checked.
    """
    dirs = [x["run_dir"] for x in report["scaling"]["runs"]]
    dirs += [x["run_dir"] for x in report.get("tuning", {}).get("runs", []) if x["label"] != "output x5"]
    for k in ("mpi2_sequential", "serial_concurrent"):
        dirs += [x["run_dir"] for x in report.get("parallel", {}).get(k, {}).get("runs", [])]
    return dirs


def quasi_static_summary(results: Path) -> dict | None:
    """What benchmarks/quasi_static.py last found (its own, slower run), for the step-economy section."""
    qs = results / "quasi_static.json"
    if not qs.exists():
        return None
    q = json.loads(qs.read_text())
    return {"mean_ratio": q.get("mean_ratio"), "mean_ratio_ci95": q.get("mean_ratio_ci95"), "mean_ratio_top": q.get("mean_ratio_top"),
            "grains": q.get("grains"), "overrides": q.get("overrides"),
            "profile": q.get("profile"), "quasi_static_number": q.get("default_quasi_static_number", 0.01),
            "per_grain": [{k: g.get(k) for k in ("seed", "spheres", "steps", "steps_slow", "peak_force", "peak_force_slow")}
                          for g in q.get("per_grain", [])]}


def report_stem(quick: bool) -> str:
    """The quick and the full benchmark keep separate reports: neither overwrites the other."""
    return "performance-quick" if quick else "performance"


def rewrite(results: Path, stem: str = "performance") -> dict:
    """Rewrite a record and its report from ``results/<stem>.json`` (``--report-only``).

    What is measured on the crushes (the stop-rule replay, the floors, the early breaks) is
    measured again where their run directories still exist, else kept as recorded; the estimates
    and the report are redone, so the report gains what the other benchmarks recorded since.

    Parameters
    ----------
    results : Path
        The folder of the record; the record and its Markdown are rewritten there.
    stem : str
        The record's file stem (``report_stem``).

    Returns
    -------
    dict
        The record rewritten.
    """
    report = json.loads((results / f"{stem}.json").read_text())
    qs = quasi_static_summary(results)
    if qs:
        report["step_economy"]["quasi_static_benchmark"] = qs
    dirs = crush_dirs(report)
    gone = [d for d in dirs if not Path(d).is_dir()]
    if gone:
        # the scratch directory of the run is gone: what was measured from its crushes stays as recorded
        print(f"{len(gone)} run directories of this benchmark are gone (the first: {gone[0]}); the stop-rule replay, "
              f"floors and early breaks are kept from {stem}.json", file=sys.stderr)
    else:
        report["step_economy"]["replay"] = replay_stop_rules(dirs)
        for x, run in zip(report["step_economy"]["per_run"], report["scaling"]["runs"]):
            x["floor"] = step_floor(run)
            x["early_breaks"] = early_breaks(run["run_dir"])
    report["estimates"] = estimates(report)
    write_record(results / f"{stem}.json", report, default=str)
    md = markdown(report)
    write_page(results / f"{stem}.md", md)
    print(md)
    return report


def estimates(r: dict) -> dict:
    """Campaign time from the per-crush CPU cost (a serial crush's uncontended wall time) and the split.

    Parameters
    ----------
    r : dict
        The record, with its scaling runs (and parallel section, if measured).

    Returns
    -------
    dict
        The cost of a 2,500-sphere crush and campaign, the cores that finish it in an hour, and the
        sphere count a one-hour campaign allows.
    """
    runs = r["scaling"]["runs"]
    ns = [x["spheres"] for x in runs]
    cpu = [x["cpu_lammps"] + x["cpu_generate"] + x["t_render"] + x["t_parse"] for x in runs]
    per_crush_2500 = power_law(ns, cpu, 2500)
    measured = next((c for n, c in zip(ns, cpu) if abs(n - 2500) < 10), None)
    if measured is not None:
        per_crush_2500 = measured
    workers = 2
    if "parallel" in r and r["parallel"]["faster"] == "mpi2_sequential":
        per_crush_2500 /= r["parallel"]["mpi_speedup_per_crush"]
        workers = 1
    campaign = CAMPAIGN * per_crush_2500 / workers
    target = 3600 * workers / CAMPAIGN  # seconds per crush that fit 175 crushes in one hour
    n_hour = solve_power_law(ns, cpu, target)
    per_crush_serial = measured if measured is not None else power_law(ns, cpu, 2500)
    return {
        # one crush per core, crushes independent: the sweep's Dask back-ends scale in cores
        "cores_for_1h_2500": CAMPAIGN * per_crush_serial / 3600,
        "per_crush_2500_s": per_crush_2500,
        "per_crush_2500_source": "measured" if measured is not None else "power-law fit of the scaling runs (CPU s)",
        "concurrent_crushes": workers,
        "campaign_2500_h": campaign / 3600,
        "campaign_2500_h_at_I_0.0025": 4 * campaign / 3600,
        "per_crush_budget_for_1h_s": target,
        "spheres_for_1h": n_hour,
    }


def tuning_table(runs: list[dict], names: list[str]) -> tuple[dict, dict]:
    """Each tuning variant's CPU per step against the default deck, grain by grain, and whether it lies
    beyond the run-to-run noise.

    The default runs twice on every grain; its reference cost is the geometric mean of the two, and the
    spread of their ratio gives the noise of one run (a shared machine moves a serial crush's CPU time
    per step by tens of percent).  A variant differs from the default beyond that noise when its mean
    log ratio exceeds twice its standard error under that noise.

    Parameters
    ----------
    runs : list of dict
        ``crush`` rows of every variant on every grain, labelled with the variant's name.
    names : list of str
        The variants, in the table's order; ``"default"`` and ``REPEAT`` among them.

    Returns
    -------
    tuple of (dict, dict)
        The table by variant, and the noise: one run's SD of the log CPU per step and the band of
        mean ratios within it.
    """
    per_step = {(r["seed"], r["label"]): r["cpu_lammps"] / r["steps"] for r in runs}
    peak = {r["seed"]: r["peak_force"] for r in runs if r["label"] == "default"}
    seeds = sorted({r["seed"] for r in runs})
    ref = {s: math.sqrt(per_step[s, "default"] * per_step[s, REPEAT]) for s in seeds}
    twin = np.log([per_step[s, "default"] / per_step[s, REPEAT] for s in seeds])
    noise = float(np.std(twin, ddof=1) / math.sqrt(2)) if len(seeds) > 1 else float("nan")
    # a variant's log ratio to the two-run reference carries one run's noise plus half of one
    se = noise * math.sqrt(1.5 / len(seeds))
    table = {}
    for name in names:
        rs = [r for r in runs if r["label"] == name]
        log_ratio = np.log([per_step[r["seed"], name] / ref[r["seed"]] for r in rs])
        table[name] = {
            "peak_force_mean": float(np.mean([r["peak_force"] for r in rs])),
            "s_per_1000_steps_mean": float(np.mean([r["s_per_1000_steps"] for r in rs])),
            "cpu_per_1000_steps_mean": float(1000 * np.mean([per_step[r["seed"], name] for r in rs])),
            "wall_mean": float(np.mean([r["t_lammps"] for r in rs])),
            "steps_mean": float(np.mean([r["steps"] for r in rs])),
            "cost_per_step_ratio": float(np.exp(log_ratio.mean())),
            "cost_per_step_ratio_per_grain": np.exp(log_ratio).tolist(),
            "beyond_noise": bool(abs(log_ratio.mean()) > 2 * se),
            # the default's two runs share one trajectory, so either one's peak is the reference
            "peak_force_ratio_per_grain": [r["peak_force"] / peak[r["seed"]] for r in rs],
        }
    d = {k: np.mean([table[n][k] for n in ("default", REPEAT)]) for k in ("s_per_1000_steps_mean", "peak_force_mean")}
    for name, row in table.items():
        row["wall_per_step_ratio"] = float(row["s_per_1000_steps_mean"] / d["s_per_1000_steps_mean"])
        row["peak_force_ratio"] = float(row["peak_force_mean"] / d["peak_force_mean"])
    return table, {"run_sd": noise, "mean_ratio_band": [float(np.exp(-2 * se)), float(np.exp(2 * se))]}


if __name__ == "__main__":
    main()
