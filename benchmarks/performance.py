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
import multiprocessing as mp
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from crushgen import store
from crushgen.store import LOAD_CELL, RunDir, read_manifest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from convergence import early_breaks
from stop_replay import replay_campaign, replay_stop_rules, replay_table
from provenance import write_record, write_page

HERE = Path(__file__).resolve().parent
PROFILE = "qiu2023-basalt"
SIZE = "9-12"
INPUTS = (*store.INPUTS, store.MANIFEST)
CAMPAIGN = 5 * 35  # crushes in a full campaign

# ---------------------------------------------------------------------------------------------
# work done in fresh processes


def _children() -> tuple[float, int]:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime, ru.ru_maxrss  # s, KiB


def _config(spheres: int, seed: int):
    from crushgen.config import load_config

    return load_config(profile=PROFILE, overrides=[f'grain.size_class="{SIZE}"', f"seed={seed}",
                                                   f"packing.spheres={spheres}"])


def generate(spec: dict) -> dict:
    """Generate (geometry, packing, bonds) and render one grain; time each phase."""
    import crushgen.generator.grain as G
    from crushgen.generator.deck import run_dir_name, write_run_dir

    packing_time = []
    original = G.pack_spheres

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return original(*a, **k)
        finally:
            packing_time.append(time.perf_counter() - t)

    G.pack_spheres = timed
    cfg = _config(spec["spheres"], spec["seed"])
    t0, c0 = time.perf_counter(), time.process_time()
    grain = G.build_grain(cfg)
    t1, c1 = time.perf_counter(), time.process_time()
    path = Path(spec["out"]) / (run_dir_name(cfg) + spec.get("suffix", ""))
    write_run_dir(grain, cfg, path)
    t2 = time.perf_counter()
    return {
        "run_dir": str(path),
        "spheres": int(grain.n_spheres),
        "bonds": int(grain.n_bonds),
        "t_config": 0.0,
        "t_generate": t1 - t0,
        "cpu_generate": c1 - c0,
        "t_pack": sum(packing_time),
        "t_bond": (t1 - t0) - sum(packing_time),
        "t_render": t2 - t1,
        "python_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def edit_deck(run_dir: str, edits: list[list[str]]) -> None:
    deck = Path(run_dir) / "in.crush"
    text = deck.read_text()
    for pattern, repl in edits:
        new = re.sub(pattern, repl, text, count=1, flags=re.M)
        if new == text:
            raise RuntimeError(f"deck edit {pattern!r} matched nothing")
        text = new
    deck.write_text(text)
    RunDir(run_dir).accept_inputs()  # an edit made on purpose: the deck that runs is this one


def crush(spec: dict) -> dict:
    """crushgen end to end on one grain (or only the launch when ``spec['run_dir']`` exists)."""
    from crushgen.postproc.crush import summarise
    from crushgen.runs.launch import run_lammps

    t_start = time.perf_counter()
    info = {} if spec.get("run_dir") else generate(spec)
    run_dir = spec.get("run_dir") or info["run_dir"]
    if spec.get("edits"):
        edit_deck(run_dir, spec["edits"])
    cpu0, _ = _children()
    t0 = time.perf_counter()
    row = run_lammps(run_dir, engine=spec["engine"], ranks=spec.get("ranks", 1))
    t1 = time.perf_counter()
    cpu1, maxrss = _children()
    summarise(run_dir)  # what run_lammps did after LAMMPS exited, timed alone
    t_parse = time.perf_counter() - t1
    lmp = row["wall_time"]
    info.update({
        "run_dir": run_dir,
        "label": spec.get("label", ""),
        "seed": spec.get("seed"),
        "ranks": spec.get("ranks", 1),
        "spheres": row["spheres"],
        "bonds": row["bonds"],
        "peak_force": row["peak_force"],
        "travel_at_peak": row["travel_at_peak"],
        "final_travel": row["final_travel"],
        "step_at_peak": row["step_at_peak"],
        "steps": row["steps"],
        "t_lammps": lmp,
        "t_parse": t_parse,
        "t_launch": max(0.0, (t1 - t0) - lmp - t_parse),
        "t_run_lammps": t1 - t0,
        "t_total": time.perf_counter() - t_start - t_parse,  # the second summarise is not part of it
        "cpu_lammps": cpu1 - cpu0,
        "lammps_maxrss_mb": maxrss / 1024,
        "atom_steps_per_s": row["spheres"] * row["steps"] / lmp,
        "atom_steps_per_cpu_s": row["spheres"] * row["steps"] / (cpu1 - cpu0),
        "s_per_1000_steps": 1000 * lmp / row["steps"],
        "started": t_start,
        "finished": time.perf_counter(),
    })
    return info


def bare(spec: dict) -> dict:
    """``lmp -in in.crush`` on a copy of a rendered deck, nothing else."""
    src, dst = Path(spec["run_dir"]), Path(spec["dst"])
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    for name in INPUTS:
        shutil.copy2(src / name, dst / name)
    engine = spec["engine"]
    t0 = time.perf_counter()
    with open(dst / "screen.txt", "w") as out:
        proc = subprocess.run([str(engine.path), "-in", "in.crush"], cwd=dst, env=engine.environment(),
                              stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    cpu, maxrss = _children()
    log = (dst / "log.lammps").read_text(errors="replace")
    done = re.search(r"^CRUSHGEN_DONE ", log, flags=re.M) is not None
    from crushgen.postproc.crush import force_displacement

    table = force_displacement(dst)
    return {"run_dir": str(dst), "returncode": proc.returncode, "t_bare": wall, "cpu_bare": cpu,
            "maxrss_mb": maxrss / 1024, "done": done, "peak_force": float(table[LOAD_CELL].max()),
            "steps": int(table["step"].iloc[-1])}


def _pool(workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), max_tasks_per_child=1)


def one(fn, spec: dict) -> dict:
    with _pool(1) as pool:
        return pool.submit(fn, spec).result()


# ---------------------------------------------------------------------------------------------
# analysis helpers


def fit_exponent(n, t) -> float | None:
    n, t = np.asarray(n, float), np.asarray(t, float)
    if len(n) < 2:
        return None
    return float(np.polyfit(np.log(n), np.log(t), 1)[0])


def power_law(n, t, at: float) -> float:
    slope, icpt = np.polyfit(np.log(np.asarray(n, float)), np.log(np.asarray(t, float)), 1)
    return float(np.exp(icpt + slope * np.log(at)))


def solve_power_law(n, t, target: float) -> float:
    slope, icpt = np.polyfit(np.log(np.asarray(n, float)), np.log(np.asarray(t, float)), 1)
    return float(np.exp((np.log(target) - icpt) / slope))


def code_version() -> dict:
    import crushgen

    src = Path(crushgen.__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=HERE, capture_output=True, text=True).stdout.strip()
        inside = str(src).startswith(str(HERE.parent))
        dirty = (subprocess.run(["git", "diff", "--quiet", "HEAD", "--", str(src)], cwd=HERE,
                                capture_output=True).returncode != 0) if inside else None
    except OSError:
        head, dirty = "", None
    return {"crushgen": str(src), "git_head": head, "imported_from_this_tree": str(src).startswith(str(HERE.parent)),
            "tree_src_modified": dirty}


def load_average() -> list[float]:
    try:
        return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        return []


def other_lammps() -> int:
    """LAMMPS processes on the machine not started by this benchmark (a contention indicator)."""
    mine = os.getpid()
    count = 0
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            cmd = (p / "cmdline").read_bytes().split(b"\0")
            status = (p / "status").read_text()
        except OSError:
            continue
        if cmd and cmd[0].endswith(b"lmp") and b"-in" in cmd:
            ppid = int(re.search(r"PPid:\s+(\d+)", status).group(1))
            # ours descend from a spawned worker of this process; count only the others
            try:
                grand = int(re.search(r"PPid:\s+(\d+)", Path(f"/proc/{ppid}/status").read_text()).group(1))
            except (OSError, AttributeError):
                grand = -1
            if mine not in (ppid, grand):
                count += 1
    return count


# ---------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> dict:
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
    a = ap.parse_args(argv)
    if a.replay:
        return replay_campaign(Path(a.replay).resolve(), Path(a.results), a.replay_name, a.replay_modes)
    if a.report_only:
        return rewrite(Path(a.results), report_stem(a.quick))

    from crushgen.runs.engine import find_engine

    quick = a.quick
    sizes = [int(s) for s in a.sizes.split(",")] if a.sizes else ([250, 500, 1000] if quick else [500, 1000, 2500, 5000, 10000])
    overhead_n = 1000 if quick else 2500
    parallel_n = 1000 if quick else 2500
    tuning_n = 500 if quick else 1000
    tuning_seeds = [1, 2, 3] if quick else [1, 2, 3, 4, 5]
    if a.smoke:
        sizes, overhead_n, parallel_n, tuning_n, tuning_seeds = [200, 300], 300, 200, 200, [1, 2]
    skip = set(filter(None, a.skip.split(",")))
    out = Path(a.out).resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    engine = find_engine()
    t_begin = time.time()
    report: dict = {
        "mode": "quick" if quick else "full",
        "profile": PROFILE,
        "strength_scale": _config(2500, 1).bonds.strength_scale,
        "size_class": SIZE,
        "engine": engine.describe(),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": sys.version.split()[0]},
        "contention": {"load_average_start": load_average(), "other_lammps_start": other_lammps()},
        "code": code_version(),
    }

    def log(msg: str) -> None:
        print(f"[{time.time() - t_begin:7.1f} s] {msg}", flush=True)

    # 1. scaling (one crush at a time) -----------------------------------------------------------
    scaling = []
    for n in sizes:
        log(f"scaling: {n} spheres")
        scaling.append(one(crush, {"spheres": n, "seed": 1, "out": str(out / "scaling"), "engine": engine,
                                   "label": f"scaling-{n}"}))
        r = scaling[-1]
        log(f"  {r['steps']} steps, peak at {r['step_at_peak']}, LAMMPS {r['t_lammps']:.1f} s (cpu {r['cpu_lammps']:.1f} s)")
    ns = [r["spheres"] for r in scaling]
    report["scaling"] = {
        "runs": scaling,
        "exponent_wall": fit_exponent(ns, [r["t_lammps"] for r in scaling]),
        "exponent_cpu": fit_exponent(ns, [r["cpu_lammps"] for r in scaling]),
        "exponent_total": fit_exponent(ns, [r["t_total"] for r in scaling]),
        "exponent_steps": fit_exponent(ns, [r["steps"] for r in scaling]),
        "exponent_cost_per_step": fit_exponent(ns, [r["cpu_lammps"] / r["steps"] for r in scaling]),
        "exponent_pack": fit_exponent(ns, [r["t_pack"] for r in scaling]),
    }

    # 2. overhead --------------------------------------------------------------------------------
    if "overhead" not in skip:
        base = next((r for r in scaling if r["spheres"] == overhead_n or abs(r["spheres"] - overhead_n) < 5), None)
        if base is None:
            log(f"overhead: crushgen end to end at {overhead_n} spheres")
            base = one(crush, {"spheres": overhead_n, "seed": 1, "out": str(out / "overhead"), "engine": engine})
        log(f"overhead: crushgen's launch+parse and bare lmp on copies of the same deck ({base['spheres']} spheres), "
            "side by side (same machine load)")
        paired = out / "overhead-crushgen"
        paired.mkdir(parents=True)
        for name in INPUTS:
            shutil.copy2(Path(base["run_dir"]) / name, paired / name)
        with _pool(2) as pool:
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
            est = power_law(ns, [r["cpu_lammps"] for r in scaling], g["spheres"])
            py = g["cpu_generate"] + g["t_render"] + c["t_parse"] * 2.5 + c["t_launch"]
            oh["at_2500_estimated"] = {"generate_render": g, "lammps_cpu_estimated": est,
                                       "ratio_estimated": (est + py) / est}
        report["overhead"] = oh
        big = max(scaling, key=lambda r: r["spheres"])
        report["packing_largest"] = {"spheres": big["spheres"], "t_pack": big["t_pack"], "t_bond": big["t_bond"],
                                     "t_generate": big["t_generate"], "t_lammps": big["t_lammps"],
                                     "share": big["t_generate"] / big["t_total"]}

    # 3. step economy ----------------------------------------------------------------------------
    report["step_economy"] = {
        "per_run": [{"spheres": r["spheres"], "step_at_peak": r["step_at_peak"], "steps": r["steps"],
                     "ratio": r["steps"] / max(1, r["step_at_peak"]),
                     "travel_at_peak_mm": 1e3 * r["travel_at_peak"], "final_travel_mm": 1e3 * r["final_travel"],
                     # the platen moves at constant speed: steps ∝ travel, and the rule runs ≥ stop_travel past the peak
                     "floor": 1 + deck_of(r["run_dir"])["stop_travel"] / r["travel_at_peak"],
                     "early_breaks": early_breaks(r["run_dir"])}
                    for r in scaling],
    }
    qs = quasi_static_summary(HERE / "results")
    if qs:
        report["step_economy"]["quasi_static_benchmark"] = qs

    # 4. parallel split --------------------------------------------------------------------------
    if "parallel" not in skip:
        seeds = [2, 3]
        log(f"parallel: rendering seeds {seeds} at {parallel_n} spheres")
        dirs = {s: one(generate, {"spheres": parallel_n, "seed": s, "out": str(out / "parallel-src")}) for s in seeds}

        def copy(seed: int, tag: str) -> str:
            dst = out / "parallel" / f"{tag}-seed{seed}"
            dst.mkdir(parents=True)
            for name in INPUTS:
                shutil.copy2(Path(dirs[seed]["run_dir"]) / name, dst / name)
            return str(dst)

        log("parallel: A = 2 MPI ranks per crush, one crush after the other")
        t0 = time.perf_counter()
        mpi_runs = [one(crush, {"run_dir": copy(s, "mpi2"), "engine": engine, "ranks": 2, "seed": s}) for s in seeds]
        t_mpi = time.perf_counter() - t0
        log(f"  {t_mpi:.1f} s for {len(seeds)} crushes")
        log("parallel: B = 2 concurrent serial crushes")
        t0 = time.perf_counter()
        with _pool(2) as pool:
            ser_runs = list(pool.map(crush, [{"run_dir": copy(s, "serial"), "engine": engine, "ranks": 1, "seed": s}
                                             for s in seeds]))
        t_ser = time.perf_counter() - t0
        log(f"  {t_ser:.1f} s for {len(seeds)} crushes")
        steps_mpi = sum(r["steps"] for r in mpi_runs)
        steps_ser = sum(r["steps"] for r in ser_runs)
        report["parallel"] = {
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
        p = report["parallel"]
        p["faster"] = "serial_concurrent" if p["step_throughput_ratio_serial_over_mpi"] > 1 else "mpi2_sequential"
        p["sweep_default"] = ("run_sweep: LocalCluster(n_workers=--workers 2, threads_per_worker=1), each worker one "
                              "run_lammps with ranks = run.mpi_ranks = 1 (config default): 2 concurrent serial crushes")

    # 5. tuning ----------------------------------------------------------------------------------
    if "tuning" not in skip:
        variants = {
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
        log(f"tuning: rendering seeds {tuning_seeds} at {tuning_n} spheres")
        src = {s: one(generate, {"spheres": tuning_n, "seed": s, "out": str(out / "tuning-src")}) for s in tuning_seeds}
        specs = []
        for s in tuning_seeds:  # grain-major: every variant of a grain runs close in time
            for name, edits in variants.items():
                slug = re.sub(r"\W+", "_", name).strip("_")
                dst = out / "tuning" / f"seed{s}-{slug}"
                dst.mkdir(parents=True)
                for f in INPUTS:
                    shutil.copy2(Path(src[s]["run_dir"]) / f, dst / f)
                edit_deck(str(dst), edits)
                specs.append({"run_dir": str(dst), "engine": engine, "seed": s, "label": name})
        log(f"tuning: {len(specs)} crushes, 2 at a time")
        with _pool(2) as pool:
            runs = list(pool.map(crush, specs))
        table, noise = tuning_table(runs, list(variants))
        report["tuning"] = {"spheres": tuning_n, "seeds": tuning_seeds, "variants": table, "noise": noise, "runs": runs}

    # 6. peer ------------------------------------------------------------------------------------
    if "yade" not in skip and not a.no_yade:
        peer = next((r for r in scaling if r["spheres"] >= 900), scaling[-1])
        peer_dir = peer["run_dir"]
        if shutil.which("yade"):
            log(f"peer: YADE JCFpm on {peer_dir}")
            cmd = [sys.executable, str(HERE / "yade_peer.py"), peer_dir, "--out", str(out / "yade"), "--calibrate",
                   "--lammps-cpu", str(peer["cpu_lammps"])]
            cmd += ["--timeout", str(a.yade_timeout or (300 if quick else 1800))]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            try:
                report["yade"] = json.loads((out / "yade" / "yade_peer.json").read_text())
            except OSError:
                report["yade"] = {"error": f"yade_peer.py exited {proc.returncode}", "stderr": proc.stderr[-3000:]}
        else:
            report["yade"] = {"error": "yade is not installed (Debian: apt-get install yade)"}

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


def deck_of(run_dir: str) -> dict:
    return read_manifest(run_dir)["deck"]


def crush_dirs(report: dict) -> list[str]:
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
            x["floor"] = 1 + deck_of(run["run_dir"])["stop_travel"] / run["travel_at_peak"]
            x["early_breaks"] = early_breaks(run["run_dir"])
    report["estimates"] = estimates(report)
    write_record(results / f"{stem}.json", report, default=str)
    md = markdown(report)
    write_page(results / f"{stem}.md", md)
    print(md)
    return report


def estimates(r: dict) -> dict:
    """Campaign time from the per-crush CPU cost (a serial crush's uncontended wall time) and the split."""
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


def _f(x, fmt=".3g"):
    return "n/a" if x is None else format(x, fmt)


def markdown(r: dict) -> str:
    L = []
    c = r["contention"]
    L += [f"# Performance ({r['mode']} mode)", "",
          (f"Engine: LAMMPS {r['engine']['version']} ({r['engine']['origin']}), {r['machine']['cpus']} CPUs, "
          f"profile `{r['profile']}` (strength scale {_f(r.get('strength_scale'))}, I = 0.01), {r['size_class']} mm grains. "
          f"Run time {r['elapsed'] / 60:.1f} min. Code: crushgen from `{r.get('code', {}).get('crushgen')}` (repository HEAD "
          f"{r.get('code', {}).get('git_head', '')[:7]})."), "",
          (f"**Contention**: load average {c.get('load_average_start')} at the start and {c.get('load_average_end')} at "
          f"the end; other LAMMPS processes on the machine: {c.get('other_lammps_start')} at the start, "
          f"{c.get('other_lammps_end')} at the end. Wall times are then inflated; read ratios within this run and the "
          "CPU seconds (for a serial LAMMPS, its CPU time is its wall time on an idle core)."), ""]
    s = r["scaling"]
    L += ["## 1. Cost per crush vs resolution (seed 1, same grain shape)", "",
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
    if "overhead" in r:
        o = r["overhead"]
        ph = o["crushgen"]
        L += [f"## 2. Overhead: crushgen end to end vs bare `lmp -in in.crush` ({o['spheres']} spheres, same deck)", "",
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
        p = r["packing_largest"]
        L += ["", (f"Packing + bonding at {p['spheres']} spheres: {p['t_pack']:.1f} s + {p['t_bond']:.1f} s against "
              f"{p['t_lammps']:.0f} s of LAMMPS ({100 * p['share']:.1f} % of the crush)."), ""]
    e = r["step_economy"]
    rule = "the deck's rule"
    if Path(s["runs"][0]["run_dir"]).exists():
        ld = read_manifest(s["runs"][0]["run_dir"])["config"]["loading"]
        rule = (f"force < {ld['stop_drop']:.0%} of the peak, {ld['stop_travel']:.0%} of the gap past it, "
                f"{ld['stop_broken']:.0%} of the bonds broken")
    L += [f"## 3. Step economy (automatic stop: {rule})", "",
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
        q = e["quasi_static_benchmark"]
        top = q.get("mean_ratio_top")
        ci = q.get("mean_ratio_ci95") or [float("nan")] * 2
        L += ["", f"Not rerun here: `benchmarks/results/quasi_static.md` ({q['grains']} grains, profile {q.get('profile')}"
              f"{', ' + ', '.join(q['overrides']) if q.get('overrides') else ''}) found the support's peak force (the "
              f"crushing force) at I = {q.get('quasi_static_number', 0.01):g} a mean {q['mean_ratio']:.3f}× "
              f"(95 % CI {ci[0]:.2f}-{ci[1]:.2f}) that at a 4× slower platen"
              + (f" (the moving platen's {top:.2f}×)" if top is not None else "")
              + f"; the slower platen costs a mean {np.mean([g['steps_slow'] for g in q['per_grain']]):.0f} "
              f"instead of {np.mean([g['steps'] for g in q['per_grain']]):.0f} steps."]
    L.append("")
    if "parallel" in r:
        p = r["parallel"]
        L += [f"## 4. Parallel use: 2 MPI ranks per crush vs 2 concurrent serial crushes ({p['spheres']} spheres, seeds {p['seeds']})", "",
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
    if "tuning" in r:
        t = r["tuning"]
        noise = t.get("noise")
        L += [f"## 5. LAMMPS tuning ({t['spheres']} spheres, seeds {t['seeds']}, complete crushes, 2 at a time)", "",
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
    if "yade" in r:
        y = r["yade"]
        L += ["## 6. Peer: YADE JCFpm on the same aggregate", ""]
        if "error" in y:
            L += [f"Not measured: {y['error']}", ""]
        else:
            L += y.get("markdown", [])
            L.append("")
    L += levers_section(r, HERE / "results")
    es, campaign = r["estimates"], _load(HERE / "results", CAMPAIGN_2500)
    L += ["## Goals", "",
          (f"* Full campaign (5 classes × 35 grains) at 2,500 spheres: per crush ≈ {es['per_crush_2500_s']:.0f} s "
          f"({es['per_crush_2500_source']}; CPU s of LAMMPS + Python phases, i.e. idle-machine wall time), "
          f"{es['concurrent_crushes']} at a time → **≈ {es['campaign_2500_h']:.2f} h** at I = 0.01 "
          f"(≈ {es['campaign_2500_h_at_I_0.0025']:.1f} h at I = 0.0025, 4× the steps): a projection from one "
          "grain of the benchmark's profile, whose strength sets the steps; the campaign as run is below. Goal ≤ 1.5 h."),
          *measured_campaign_lines(HERE / "results", campaign),
          (f"* One hour on this machine allows {es['per_crush_budget_for_1h_s']:.0f} s per crush: "
          f"≈ **{es['spheres_for_1h']:.0f} spheres** per grain at I = 0.01 (from the fitted power law)."),
          cluster_line(es["cores_for_1h_2500"], campaign), ""]
    return "\n".join(L) + "\n"


def cluster_line(projected_core_hours: float, eq: dict | None) -> str:
    """The campaign at 2,500 spheres on a cluster: its core-hours as measured on the slow reference when
    that campaign was run (its grains' strengths set the steps, one benchmark grain does not), else the
    projection, and the single-core workers that finish it in about an hour. ``eq``: the campaign
    comparison's record (``CAMPAIGN_2500``), or None where it was not run."""
    if eq:
        hours = eq["cost"][eq["labels"][0]]["crush_hours"]
        source = (f"measured on the {eq['labels'][0]} campaign, {CAMPAIGN_2500.replace('.json', '.md')}; "
                  f"the one-grain projection above gives {projected_core_hours:.1f}")
    else:
        hours, source = projected_core_hours, "projected"
    return (f"* The rest on a cluster: the campaign at 2,500 spheres is {hours:.1f} core-hours of independent serial "
            f"crushes ({source}), so `crushgen sweep --slurm --workers {math.ceil(hours)}` (or `--scheduler` with as "
            "many single-core workers) finishes it in about an hour.")


#: the campaign comparison at the default resolution (benchmarks/campaign_equivalence.py --name)
CAMPAIGN_2500 = "campaign_equivalence_2500.json"


def measured_campaign_lines(results: Path, eq: dict | None, workers: int = 2) -> list[str]:
    """The 2,500-sphere campaigns as run (fast settings against the slow reference): each one's wall
    time on ``workers`` cores from its crushes' summed wall times, the equivalence verdict with what it
    rests on (class by class, pooled, the test's own false-failure rate), and any replicate draws of
    single classes (``campaign_equivalence_2500_*.json`` in ``results``). ``eq``: the record of
    ``CAMPAIGN_2500``, or None where it was not run."""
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


#: the tuning's control: the default deck run a second time on each grain
REPEAT = "default (repeat)"


def tuning_table(runs: list[dict], names: list[str]) -> tuple[dict, dict]:
    """Each tuning variant's CPU per step against the default deck, grain by grain, and whether it lies
    beyond the run-to-run noise.

    The default runs twice on every grain; its reference cost is the geometric mean of the two, and the
    spread of their ratio gives the noise of one run (a shared machine moves a serial crush's CPU time
    per step by tens of percent).  A variant differs from the default beyond that noise when its mean
    log ratio exceeds twice its standard error under that noise.  Returns the table by variant and that
    noise."""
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


def _load(results: Path, name: str) -> dict | None:
    f = results / name
    return json.loads(f.read_text()) if f.exists() else None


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


#: the steps each lever saved on the 2,500-sphere campaign (benchmarks/lever_steps.py --name)
LEVER_STEPS_2500 = "lever_steps_2500.json"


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


def levers_section(r: dict, results: Path) -> list[str]:
    """How each speed lever contributes: its cost factor and what it does to the peak, from the benchmarks'
    own result files (each names its run)."""
    rows = []
    qs = _load(results, "quasi_static.json")
    if qs and qs.get("mean_ratio") is not None:
        lab = 1e-3 / 60  # the study's 1 mm/min
        from crushgen.config import load_config

        scale = load_config(profile=qs.get("profile")).loading.density_scale
        rows.append(("quasi-static number I = 0.01 (platen speed with mass scaling S, effective speed v·√S)",
                     (f"×{qs['default_speed'] * math.sqrt(scale) / lab:.0f} faster than the laboratory's 1 mm/min "
                     f"(v = {qs['default_speed']:.3g} m/s, S = {scale:g})"),
                     (f"support peak {qs['mean_ratio']:.3f}× (95 % CI {qs['mean_ratio_ci95'][0]:.2f}-"
                     f"{qs['mean_ratio_ci95'][1]:.2f}) that at I = 0.0025, {qs['grains']} grains"), "quasi_static.md"))
    rows.append(("mass scaling S at fixed I", "none: dt ∝ √S and v ∝ 1/√S cancel",
                 "none: bond damping is set as a fraction of critical with the scaled mass, so S is a change of units",
                 "`generator/micro.py`"))
    conv = _load(results, "convergence-timestep_factor.json")
    if conv:
        by = {c["value"]: c for c in conv["table"]}
        if 0.1 in by and 0.2 in by:
            a, b = by[0.1], by[0.2]
            rows.append(("timestep factor 0.1 → 0.2", f"steps ×{b['mean_steps'] / a['mean_steps']:.2f}",
                         (f"peak {b['ratio_to_reference']['mean'] / a['ratio_to_reference']['mean']:.3f}× (10 grains; "
                         f"0.3 still passes, 0.4 breaks {by.get(0.4, {}).get('early_breaks', float('nan')):.1%} of the "
                         "bonds before the load)"), "convergence-timestep_factor.md"))
    floored = _load(results, "convergence-timestep_factor-mass_floor1.json")
    at = {c["value"]: c for c in floored["table"]} if floored else {}
    if 0.4 in at:
        rows += _knob_row(results, "convergence-mass_floor.json", 0.0, 1.0,
                          "mass floor 1 (no sphere lighter than one of the mean radius) at timestep factor 0.2",
                          f"with it, factor 0.4 breaks {at[0.4]['early_breaks']:.1%} of the bonds before the load: the "
                          "floor spends the margin a larger factor would, so the two do not combine")
    sr = _load(results, "stop_rules.json")
    if sr:
        rules = {(x["stop_drop"], x["stop_travel"], x["stop_broken"]): x for x in sr["rules"]}
        old, new = rules.get((0.3, 0.03, 0.02)), rules.get((0.6, 0.01, 0.15))
        ws = {tuple(w["rule"]): w for w in sr.get("weibull_summary", [])}
        if old and new:
            w = ws.get((0.6, 0.01, 0.15), {})
            modes = {tuple(m["rule"]): m for m in sr.get("modes", [])}
            mode_i = ""
            if (0.6, 0.01, 0.15) in modes and (0.3, 0.03, 0.02) in modes:
                mode_i = (f"; Mode I in {modes[(0.6, 0.01, 0.15)]['I']} crushes instead of "
                          f"{modes[(0.3, 0.03, 0.02)]['I']} (fragments judged before the grain splits)")
            rows.append(("strength-only stop setting (60 %, 1 %, 15 %) instead of the default (30 %, 3 %, 2 %)",
                         (f"steps ×{new['mean_ratio'] / old['mean_ratio']:.2f} ({old['mean_ratio']:.2f} → "
                          f"{new['mean_ratio']:.2f} × the steps to the peak)"),
                         (f"σ0 {w.get('sigma0_ratio_min', float('nan')):.3f}-{w.get('sigma0_ratio_max', float('nan')):.3f}×, "
                          f"m ≥ {w.get('m_ratio_min', float('nan')):.3f}× per class, {sr['crushes']} crushes" + mode_i),
                         "stop_rules.md"))
    ap = _load(results, "approach.json")
    if ap and "share_of_all_steps" in ap:
        o = ap["share_of_all_steps"]
        rows.append(("a fast approach (until the support carries 1 % / 5 % of the peak; not built) or a platen "
                     "faster while no bonds break (until 0.5 % / 1 % are broken: loading.intact_speedup)",
                     (f"at most steps ×{1 - o['seating_0.01']:.2f} / ×{1 - o['seating_0.05']:.2f}, or "
                      f"×{1 - o['intact_0.005']:.2f} / ×{1 - o['intact_0.01']:.2f}, at an infinitely fast platen"),
                     f"upper bounds read from {ap['crushes']} recorded crushes (the platen starts on the grain: the "
                     "first steps seat it, they are no travel through air)", "approach.md"))
    rows += _knob_row(results, "convergence-intact_speedup.json", 1.0, 4.0,
                      "intact speed-up 4 (the platen 4× faster until 0.5 % of the bonds are broken)",
                      "bonds broken before 10 % of the peak {early}", early=True)
    rows += lever_steps_rows(results)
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
    # every campaign comparison benchmarks/campaign_equivalence.py wrote (the same grains, other settings)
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


if __name__ == "__main__":
    main()
