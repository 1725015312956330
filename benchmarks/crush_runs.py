"""Run directories for the benchmarks: making them, crushing them, and reading back what a crush did.

A library module of the benchmark scripts (no command line of its own):

* a grain of the benchmark profile generated and rendered, each phase timed (``generate``), then
  crushed end to end with LAMMPS's CPU time and peak memory (``crush``), or by the bare LAMMPS
  binary alone (``bare``), each in a fresh process (``one``, ``fresh_processes``) so that the
  children's resource usage is that one LAMMPS's;
* a rendered deck copied (``copy_inputs``) or edited in place (``edit_deck``);
* a crush of a configuration rendered or read back when already finished (``crush_or_resume``), so
  that an interrupted benchmark resumes;
* what the crushes of the same grains under two settings say: the paired per-grain ratio
  (``paired_ratio``), a mean over the grains that have a value (``mean_of``), and the bonds broken
  before the grain carries load (``early_breaks``).
"""

from __future__ import annotations

import multiprocessing as mp
import re
import resource
import shutil
import subprocess
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy import stats

from crushgen import store
from crushgen.config import load_config
from crushgen.generator.deck import render, run_dir_name, write_run_dir
from crushgen.postproc.crush import force_displacement, summarise
from crushgen.runs.launch import read_result, run_lammps
from crushgen.store import LOAD_CELL, RunDir, read_manifest

#: the profile and size class of every grain ``generate`` makes
PROFILE = "qiu2023-basalt"
SIZE = "9-12"
#: the files a rendered run directory needs to be crushed again elsewhere
INPUTS = (*store.INPUTS, store.MANIFEST)


# ---------------------------------------------------------------------------------------------
# work done in fresh processes


def _children_usage() -> tuple[float, int]:
    """CPU seconds (user + system) and peak resident memory (KiB) of this process's finished children.

    Returns
    -------
    tuple of (float, int)
        Both summed or maximised over every child waited for so far, which in a fresh worker is the
        one LAMMPS it ran.
    """
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime, ru.ru_maxrss


def grain_config(spheres: int, seed: int):
    """The configuration of a benchmark grain: ``PROFILE``, ``SIZE``, ``spheres`` spheres, ``seed``.

    Parameters
    ----------
    spheres : int
        ``packing.spheres``.
    seed : int
        The grain's seed.

    Returns
    -------
    crushgen.config.CrushConfig
    """
    return load_config(profile=PROFILE, overrides=[f'grain.size_class="{SIZE}"', f"seed={seed}",
                                                   f"packing.spheres={spheres}"])


def generate(spec: dict) -> dict:
    """Generate (geometry, packing, bonds) and render one grain; time each phase.

    Parameters
    ----------
    spec : dict
        ``spheres`` and ``seed`` of the grain, ``out`` the folder its run directory is made in, and
        optionally ``suffix`` appended to the run directory's name.

    Returns
    -------
    dict
        The run directory, its spheres and bonds, and the wall (``t_*``) and CPU (``cpu_*``) seconds
        of each phase: packing, bonding with the geometry, rendering.
    """
    import crushgen.generator.grain as G

    packing_time = []
    original = G.pack_spheres

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return original(*a, **k)
        finally:
            packing_time.append(time.perf_counter() - t)

    G.pack_spheres = timed
    cfg = grain_config(spec["spheres"], spec["seed"])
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


def edit_deck(run_dir: str, edits: list[list]) -> None:
    """Apply regular-expression edits to a run directory's deck and accept it as the deck to run.

    Parameters
    ----------
    run_dir : str
        A rendered run directory.
    edits : list of [pattern, replacement]
        Each applied once, multi-line, in order; a replacement may be a string or a function of the
        match, as for ``re.sub``.

    Raises
    ------
    RuntimeError
        When a pattern matches nothing: the deck is not the one the edit was written for.
    """
    deck = Path(run_dir) / "in.crush"
    text = deck.read_text()
    for pattern, repl in edits:
        new = re.sub(pattern, repl, text, count=1, flags=re.M)
        if new == text:
            raise RuntimeError(f"deck edit {pattern!r} matched nothing")
        text = new
    deck.write_text(text)
    RunDir(run_dir).accept_inputs()  # an edit made on purpose: the deck that runs is this one


def copy_inputs(src: str | Path, dst: str | Path) -> Path:
    """Copy the inputs of a rendered run directory (``INPUTS``) into a new one, replacing ``dst``.

    Parameters
    ----------
    src : str or Path
        A rendered run directory.
    dst : str or Path
        The copy; emptied first if it exists, its parents made.

    Returns
    -------
    Path
        ``dst``.
    """
    src, dst = Path(src), Path(dst)
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    for name in INPUTS:
        shutil.copy2(src / name, dst / name)
    return dst


def crush(spec: dict) -> dict:
    """crushgen end to end on one grain (or only the launch when ``spec['run_dir']`` exists).

    Parameters
    ----------
    spec : dict
        ``engine``, and either ``run_dir`` (a rendered run directory) or what ``generate`` takes;
        optionally ``edits`` (see ``edit_deck``), ``ranks`` (MPI ranks, 1 by default), ``label`` and
        ``seed`` copied into the row.

    Returns
    -------
    dict
        ``generate``'s row (when it generated), the crush's result (steps, peak) and its costs: wall
        seconds of launching, LAMMPS and parsing, LAMMPS's CPU seconds and peak memory, and the
        throughputs derived from them.
    """
    t_start = time.perf_counter()
    info = {} if spec.get("run_dir") else generate(spec)
    run_dir = spec.get("run_dir") or info["run_dir"]
    if spec.get("edits"):
        edit_deck(run_dir, spec["edits"])
    cpu0, _ = _children_usage()
    t0 = time.perf_counter()
    row = run_lammps(run_dir, engine=spec["engine"], ranks=spec.get("ranks", 1))
    t1 = time.perf_counter()
    cpu1, maxrss = _children_usage()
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
    """``lmp -in in.crush`` on a copy of a rendered deck, nothing else.

    Parameters
    ----------
    spec : dict
        ``run_dir`` (the rendered deck), ``dst`` (the copy, replaced) and ``engine``.

    Returns
    -------
    dict
        The wall and CPU seconds and peak memory of that one LAMMPS, whether it finished, and its
        peak force and steps (to check it ran the same crush as crushgen's launch).
    """
    dst = copy_inputs(spec["run_dir"], spec["dst"])
    engine = spec["engine"]
    t0 = time.perf_counter()
    with open(dst / "screen.txt", "w") as out:
        proc = subprocess.run([str(engine.path), "-in", "in.crush"], cwd=dst, env=engine.environment(),
                              stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    cpu, maxrss = _children_usage()
    log = (dst / "log.lammps").read_text(errors="replace")
    done = re.search(r"^CRUSHGEN_DONE ", log, flags=re.M) is not None
    table = force_displacement(dst)
    return {"run_dir": str(dst), "returncode": proc.returncode, "t_bare": wall, "cpu_bare": cpu,
            "maxrss_mb": maxrss / 1024, "done": done, "peak_force": float(table[LOAD_CELL].max()),
            "steps": int(table["step"].iloc[-1])}


def fresh_processes(workers: int) -> ProcessPoolExecutor:
    """A pool whose every task runs in a newly spawned process (one task per process).

    Parameters
    ----------
    workers : int
        Tasks run at once.

    Returns
    -------
    concurrent.futures.ProcessPoolExecutor
    """
    return ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), max_tasks_per_child=1)


def one(fn, spec: dict) -> dict:
    """``fn(spec)`` in a fresh process, waited for.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled by name), e.g. ``generate`` or ``crush``.
    spec : dict
        Its argument.

    Returns
    -------
    dict
        What ``fn`` returned.
    """
    with fresh_processes(1) as pool:
        return pool.submit(fn, spec).result()


# ---------------------------------------------------------------------------------------------
# crushes of the same grains under different settings


def crush_or_resume(args: tuple[list[str], str | None, str]) -> dict:
    """Render a configuration's run directory and crush it, or read its result if already finished.

    Parameters
    ----------
    args : tuple of (list of str, str or None, str)
        The configuration overrides, the profile (or None) and the folder the run directory is
        rendered in; one tuple, so that the function maps over a pool.

    Returns
    -------
    dict
        The crush's result row (``crushgen.runs.launch.run_lammps``).
    """
    overrides, profile, out = args
    run_dir = render(load_config(overrides=overrides, profile=profile), out)
    row = read_result(run_dir)
    return row if row is not None and row.get("complete") else run_lammps(run_dir)


def paired_ratio(fast: list[dict], slow: list[dict], key: str = "peak_force") -> dict:
    """Mean per-grain ratio of ``key`` fast/slow with a 95 % t interval (grains in the same order).

    Parameters
    ----------
    fast, slow : list of dict
        Result rows of the same grains, in the same order.
    key : str
        The value compared.

    Returns
    -------
    dict
        ``mean``, ``ci95`` (NaN bounds for a single grain) and ``per_grain``.
    """
    r = np.array([f[key] / s[key] for f, s in zip(fast, slow)])
    half = stats.t.ppf(0.975, len(r) - 1) * r.std(ddof=1) / np.sqrt(len(r)) if len(r) > 1 else np.nan
    return {"mean": float(r.mean()), "ci95": [float(r.mean() - half), float(r.mean() + half)], "per_grain": r.tolist()}


def mean_of(rows: list[dict], key: str) -> float | None:
    """Mean of ``key`` over the rows that have it (None when none has).

    Parameters
    ----------
    rows : list of dict
        Result rows.
    key : str
        The value averaged.

    Returns
    -------
    float or None
    """
    vals = [r[key] for r in rows if r.get(key) is not None]
    return float(np.mean(vals)) if vals else None


def early_breaks(run_dir: str) -> float:
    """Share of the bonds broken when the support first carries 10 % of its peak force.

    A time step too long for the bonds breaks them under almost no load, which shows here before
    it shows in the peak.

    Parameters
    ----------
    run_dir : str
        A crushed run directory.

    Returns
    -------
    float
    """
    table = force_displacement(run_dir)
    f = table[LOAD_CELL].to_numpy()
    first = int(np.argmax(f >= 0.1 * f.max()))
    n_bonds = read_manifest(run_dir)["grain"]["bonds"]
    return float(table["broken"].to_numpy()[first] / n_bonds)
