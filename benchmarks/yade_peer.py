"""YADE (JCFpm) side by side with crushgen's LAMMPS crush of the same aggregate.

    python benchmarks/yade_peer.py RUN_DIR [RUN_DIR ...] [--calibrate] [--timeout S] [--out DIR]

RUN_DIR is a crushed crushgen run directory (``result.json``): its ``spheres.csv`` (centres,
radii) and ``bonds.csv`` (bond pairs and per-bond tensile strength and cohesion) are written
into a YADE script:

* spheres as ``JCFpmMat`` (type 1, E = E*·stiffness scale, ``poisson`` = k_s/k_n = 1/κ, friction
  atan μ, density ρ·S as in the deck, so the effective platen speed is the same);
* bonds formed on the first step for pairs closer than the largest bonded distance/(r_i + r_j)
  of crushgen (its 5 % gap tolerance is applied before the radii are shrunk to remove overlaps), then each bond's limits set from its own crushgen strength:
  FnMax = σ_c·π R̄², FsMax = c·π R̄² (R̄ = λ min r, as in crushgen); pairs crushgen did not bond
  are made cohesionless;
* platens as ``utils.wall`` of a non-bonding material (type 0); the top one moves at the deck's
  platen speed; Cundall damping 0.7 (``NewtonIntegrator.damping``); dt = 0.5 × P-wave step;
* the same stop rule as crushgen (force below 30 % of the peak and 3 % of the gap past it, or 30 %
  of the gap).

``--calibrate`` runs YADE a second time with every bond strength multiplied by F_LAMMPS/F_YADE
(one secant step: a brittle grain's peak scales about linearly with its bond strengths).
Reports wall time per mm of platen travel and the peak force of both codes.  Writes
``OUT/yade_peer.json`` (and prints it).  Given several run directories, it compares each in
``OUT/<run>/`` and writes the ratios' mean and spread across grains to ``OUT/yade_peer.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np

from crushgen.store import read_manifest
from crushgen.runs.launch import read_result
from provenance import write_record

YADE_SCRIPT = r'''
import json, math, time, sys
from yade import utils
from yade.wrapper import *
P = json.load(open(PARAMS))
O.reset()
sph = JCFpmMat(type=1, young=P["young"], poisson=P["poisson"], frictionAngle=math.atan(P["friction"]),
               density=P["density"], tensileStrength=1e30, cohesion=1e30, label="sph")
wal = JCFpmMat(type=0, young=P["young"], poisson=P["poisson"], frictionAngle=math.atan(P["platen_friction"]),
               density=P["density"], tensileStrength=0, cohesion=0, label="wal")
O.materials.append(sph); O.materials.append(wal)
import csv
rows = list(csv.DictReader(open(P["spheres"])))
for r in rows:
    O.bodies.append(utils.sphere((float(r["x"]), float(r["y"]), float(r["z"])), float(r["radius"]), material=sph))
n = len(rows)
bottom = O.bodies.append(utils.wall(0.0, axis=2, material=wal))
top = O.bodies.append(utils.wall(P["z_top0"], axis=2, material=wal))
O.bodies[top].state.vel = Vector3(0, 0, -P["speed"])
# crushgen bonds pairs closer than 1.05 (ri + rj) *before* shrinking every radius to remove the
# overlaps (spheres.csv holds the shrunk radii): detect up to the largest bonded ratio, then keep
# only crushgen's pairs cohesive
pos = [(float(r["x"]), float(r["y"]), float(r["z"])) for r in rows]
rad = [float(r["radius"]) for r in rows]
brows = list(csv.DictReader(open(P["bonds"])))
def ratio(a, b):
    return math.dist(pos[a], pos[b]) / (rad[a] + rad[b])
f = 1.001 * max(ratio(int(r["id1"]) - 1, int(r["id2"]) - 1) for r in brows)
bo = Bo1_Sphere_Aabb(aabbEnlargeFactor=f)
ig = Ig2_Sphere_Sphere_ScGeom(interactionDetectionFactor=f)
O.engines = [
    ForceResetter(),
    InsertionSortCollider([bo, Bo1_Wall_Aabb()], verletDist=-0.1),
    InteractionLoop([ig, Ig2_Wall_Sphere_ScGeom()],
                    [Ip2_JCFpmMat_JCFpmMat_JCFpmPhys(cohesiveTresholdIteration=1)],
                    [Law2_ScGeom_JCFpmPhys_JointedCohesiveFrictionalPM(smoothJoint=False)]),
    NewtonIntegrator(damping=P["damping"]),
]
O.dt = P["dt_factor"] * utils.PWaveTimeStep()
O.step()
bo.aabbEnlargeFactor = -1; ig.interactionDetectionFactor = -1
bonds = {}
for r in brows:
    a, b = int(r["id1"]) - 1, int(r["id2"]) - 1
    area = math.pi * float(r["radius"]) ** 2
    bonds[(min(a, b), max(a, b))] = (float(r["tensile_strength"]) * area * P["strength_factor"],
                                     float(r["cohesion"]) * area * P["strength_factor"])
matched = extra = 0
for i in O.interactions:
    if not i.isReal or i.id1 >= n or i.id2 >= n:
        continue
    key = (min(i.id1, i.id2), max(i.id1, i.id2))
    if key in bonds and i.phys.isCohesive:
        i.phys.FnMax, i.phys.FsMax = bonds[key]
        matched += 1
    elif i.phys.isCohesive:
        i.phys.isCohesive = False
        extra += 1
def n_cohesive():
    return sum(1 for i in O.interactions if i.isReal and i.id1 < n and i.id2 < n and i.phys.isCohesive)
bonds0 = n_cohesive()
gap0 = P["z_top0"]
dz = P["speed"] * O.dt
every = max(1, int(round(P["sample_travel"] / dz)))
check = max(every, int(round(0.0025 * gap0 / dz / every)) * every)
curve = []
peak, peak_travel = 0.0, 0.0
t0, c0 = time.perf_counter(), time.process_time()
while True:
    O.run(every, True)
    travel = gap0 - O.bodies[top].state.pos[2]
    F = O.forces.f(top, sync=True)[2]  # force of the grain on the top platen, upwards
    Fb = -O.forces.f(bottom, sync=True)[2]
    curve.append((O.iter, travel, F, Fb))
    if F > peak:
        peak, peak_travel = F, travel
    if O.iter % check < every:
        if travel > P["max_travel"] * gap0:
            break
        if travel - peak_travel > P["stop_travel"] * gap0 and F < P["stop_drop"] * peak:
            break
        if time.perf_counter() - t0 > P["timeout"]:
            break
wall = time.perf_counter() - t0
cpu = time.process_time() - c0
out = {"cpu": cpu, "cpu_s_per_mm": cpu / (1e3 * travel),"peak_force": peak, "travel_at_peak": peak_travel, "final_travel": travel, "steps": O.iter, "dt": O.dt,
       "wall": wall, "s_per_mm": wall / (1e3 * travel), "s_per_1000_steps": 1000 * wall / O.iter,
       "bonds_matched": matched, "bonds_in_crushgen": len(bonds), "extra_pairs_made_cohesionless": extra,
       "bonds_start": bonds0, "bonds_broken": bonds0 - n_cohesive(), "spheres": n,
       "timed_out": wall > P["timeout"], "strength_factor": P["strength_factor"],
       "threads": O.numThreads, "detection_factor": f}
json.dump({"result": out, "curve": curve}, open(P["result"], "w"))
sys.exit(0)
'''


def run_yade(run_dir: Path, out: Path, factor: float, timeout: float, threads: int = 1) -> dict:
    manifest = read_manifest(run_dir)
    cfg, deck = manifest["config"], manifest["deck"]
    out.mkdir(parents=True, exist_ok=True)
    tag = f"f{factor:.4g}"
    params = {
        "spheres": str(run_dir / "spheres.csv"), "bonds": str(run_dir / "bonds.csv"),
        "young": cfg["material"]["effective_modulus"] * cfg["material"].get("stiffness_scale", 1.0),
        "poisson": 1.0 / cfg["material"]["stiffness_ratio"],
        "friction": cfg["material"]["friction"], "platen_friction": cfg["material"]["platen_friction"],
        "density": deck["density_scaled"], "speed": deck["speed"], "z_top0": deck["z_top0"],
        "damping": cfg["loading"]["local_damping"], "dt_factor": 0.5, "strength_factor": factor,
        "sample_travel": 1e-5, "stop_drop": cfg["loading"]["stop_drop"], "stop_travel": cfg["loading"]["stop_travel"],
        "max_travel": cfg["loading"]["max_travel"], "timeout": timeout, "result": str(out / f"yade_{tag}.json"),
    }
    (out / f"params_{tag}.json").write_text(json.dumps(params, indent=1))  # the YADE script's input
    script = out / f"crush_{tag}.py"
    script.write_text(f"PARAMS = {str(out / f'params_{tag}.json')!r}\n" + YADE_SCRIPT)
    t0 = time.perf_counter()
    proc = subprocess.run(["yade", f"-j{threads}", "-n", "-x", str(script)], cwd=out, capture_output=True, text=True,
                          timeout=timeout + 600)
    total = time.perf_counter() - t0
    (out / f"yade_{tag}.log").write_text(proc.stdout + proc.stderr)
    if proc.returncode != 0 or not Path(params["result"]).exists():
        raise RuntimeError(f"yade exited {proc.returncode}: {(proc.stdout + proc.stderr)[-2000:]}")
    res = json.loads(Path(params["result"]).read_text())["result"]
    res["process_wall"] = total
    return res


def compare(run_dir: Path, out: Path, calibrate: bool = True, timeout: float = 600.0, threads: int = 1,
            lammps_cpu: float | None = None) -> dict:
    """YADE on one crushed crushgen run directory (and once more with the secant strength factor when
    ``calibrate``): both codes' figures, a markdown table, written to ``out``/yade_peer.json."""
    lmp = read_result(run_dir)  # in the current summary version (the support's force)
    if lmp is None:
        raise SystemExit(f"{run_dir}: no finished crush (result.json missing or damaged)")
    lmp_side = {"peak_force": lmp["peak_force"], "travel_at_peak": lmp["travel_at_peak"], "final_travel": lmp["final_travel"],
                "steps": lmp["steps"], "wall": lmp["wall_time"], "s_per_mm": lmp["wall_time"] / (1e3 * lmp["final_travel"]),
                "s_per_1000_steps": 1000 * lmp["wall_time"] / lmp["steps"],
                "dt": read_manifest(run_dir)["deck"]["dt"], "spheres": lmp["spheres"],
                "cpu": lammps_cpu, "cpu_s_per_mm": lammps_cpu / (1e3 * lmp["final_travel"]) if lammps_cpu else None}
    runs = [run_yade(run_dir, out, 1.0, timeout, threads)]
    if calibrate and runs[0]["peak_force"] > 0 and not runs[0]["timed_out"]:
        k = lmp["peak_force"] / runs[0]["peak_force"]
        runs.append(run_yade(run_dir, out, k, timeout, threads))
    md = ["| code | strength factor | peak F (N) | travel at peak (mm) | travel run (mm) | steps | dt (s) | "
          "s/1000 steps | wall (s) | **wall s per mm** | CPU s per mm |", "|---|---|---|---|---|---|---|---|---|---|---|",
          f"| LAMMPS (crushgen) | 1 | {lmp_side['peak_force']:.0f} | {1e3 * lmp_side['travel_at_peak']:.3f} | "
          f"{1e3 * lmp_side['final_travel']:.3f} | {lmp_side['steps']} | {lmp_side['dt']:.3g} | {lmp_side['s_per_1000_steps']:.2f} | "
          f"{lmp_side['wall']:.1f} | {lmp_side['s_per_mm']:.1f} | "
          + (f"{lmp_side['cpu_s_per_mm']:.1f} |" if lmp_side["cpu_s_per_mm"] else "n/a |")]
    for r in runs:
        md.append(f"| YADE JCFpm -j{r['threads']} | {r['strength_factor']:.3g} | {r['peak_force']:.0f} | {1e3 * r['travel_at_peak']:.3f} | "
                  f"{1e3 * r['final_travel']:.3f} | {r['steps']} | {r['dt']:.3g} | {r['s_per_1000_steps']:.2f} | {r['wall']:.1f} | "
                  f"{r['s_per_mm']:.1f} | {r['cpu_s_per_mm']:.1f} |" + (" (stopped by the time limit)" if r["timed_out"] else ""))
    r0 = runs[0]
    md += ["", f"{lmp_side['spheres']} spheres; YADE matched {r0['bonds_matched']} of crushgen's {r0['bonds_in_crushgen']} bonds "
           f"({r0['extra_pairs_made_cohesionless']} extra pairs made cohesionless). YADE's own per-step cost is "
           f"{r0['s_per_1000_steps'] / lmp_side['s_per_1000_steps']:.2f}× LAMMPS's, its dt {r0['dt'] / lmp_side['dt']:.2f}× "
           f"larger; per mm of travel YADE is {lmp_side['s_per_mm'] / r0['s_per_mm']:.2f}× as fast in wall time"
           + (f", {lmp_side['cpu_s_per_mm'] / r0['cpu_s_per_mm']:.2f}× in CPU time" if lmp_side["cpu_s_per_mm"] else "")
           + " (>1: YADE faster). "
           "Both ran under the same machine load (one process each, not at the same time)."]
    if len(runs) > 1:
        md.append(f"Calibrated (one secant step on the strength factor, {runs[1]['strength_factor']:.3g}): YADE peak "
                  f"{runs[1]['peak_force']:.0f} N against LAMMPS {lmp_side['peak_force']:.0f} N.")
    elif calibrate:
        md.append("Not calibrated: the uncalibrated YADE run hit the time limit or carried no load.")
    report = {"run_dir": str(run_dir), "lammps": lmp_side, "yade": runs, "markdown": md}
    out.mkdir(parents=True, exist_ok=True)
    write_record(out / "yade_peer.json", report)
    print("\n".join(md))
    return report


def summarise(reports: list[dict]) -> dict:
    """Across grains: YADE's wall seconds per mm of platen travel over crushgen's (the calibrated YADE run
    where there is one), and its calibrated peak over crushgen's; mean, range and sample SD."""
    speed, whole, peak = [], [], []
    for r in reports:
        yade = r["yade"][-1]
        speed.append(yade["s_per_mm"] / r["lammps"]["s_per_mm"])
        whole.append(yade["wall"] / r["lammps"]["wall"])
        peak.append(yade["peak_force"] / r["lammps"]["peak_force"])
    speed, peak = np.array(speed), np.array(peak)
    return {"grains": len(reports), "yade_over_crushgen_s_per_mm": speed.tolist(),
            "yade_over_crushgen_whole_crush": whole,
            "mean": float(speed.mean()), "min": float(speed.min()), "max": float(speed.max()),
            "sd": float(speed.std(ddof=1)) if len(speed) > 1 else None,
            "calibrated_peak_ratio": peak.tolist()}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dirs", nargs="+", help="crushed crushgen run directories (one comparison each)")
    ap.add_argument("--out", default="runs/yade_peer")
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds of YADE loop per run (then stopped)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--lammps-cpu", type=float, help="CPU seconds of the LAMMPS run (from performance.py; one run only)")
    a = ap.parse_args(argv)
    if a.lammps_cpu is not None and len(a.run_dirs) > 1:
        ap.error("--lammps-cpu is the CPU time of one run: give one run directory with it")
    out = Path(a.out).resolve()
    if len(a.run_dirs) == 1:  # one grain: its report where performance.py reads it
        return compare(Path(a.run_dirs[0]).resolve(), out, a.calibrate, a.timeout, a.threads, a.lammps_cpu)
    reports = [compare(Path(d).resolve(), out / Path(d).name, a.calibrate, a.timeout, a.threads) for d in a.run_dirs]
    summary = summarise(reports)
    md = [f"YADE JCFpm against crushgen on {summary['grains']} grains: YADE's wall seconds per mm of travel over "
          f"crushgen's, mean {summary['mean']:.2f} (range {summary['min']:.2f}-{summary['max']:.2f}"
          + (f", SD {summary['sd']:.2f}" if summary["sd"] is not None else "") + "; >1: crushgen faster); "
          "per whole crush (each code to its own stop): " + ", ".join(f"{x:.2f}" for x in summary["yade_over_crushgen_whole_crush"])
          + "; calibrated YADE peak over crushgen's: " + ", ".join(f"{x:.2f}" for x in summary["calibrated_peak_ratio"]) + "."]
    report = {"grains": [r["run_dir"] for r in reports], "summary": summary, "markdown": md,
              "per_grain": [r["markdown"] for r in reports]}
    write_record(out / "yade_peer.json", report)
    print("\n".join(md))
    return report


if __name__ == "__main__":
    main()
