"""Campaigns: many grains of many sieve classes, on a Dask cluster, resumable.

The sweep directory's files are :class:`crushgen.store.Sweep`'s (see there for the layout).
Only the process that drives the sweep writes the tables (Dask workers return rows), through the
store's atomic writer, so the tables are readable at every moment.  A sweep started again skips
every grain whose result is in the table or in its run directory: it reruns nothing that finished
and loses nothing.  It refuses a table that is not its own (rows of another definition, run
directories elsewhere, a grain twice) and re-summarises, explicitly, rows an older crushgen wrote.
"""

from __future__ import annotations

import copy
import json
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from ..config import GENERATION, SIZE_CLASSES, ConfigError, CrushConfig, load_config, merge, profile_path, read_toml
from ..errors import DataError, EngineError
from ..generator.deck import render, run_dir_name
from ..store import MANIFEST, SUMMARY_VERSION, RunDir, Sweep, SweepLocked
from .launch import finished_result, run_lammps, upgrade_run

__all__ = ["QUICK", "Progress", "SweepLocked", "SweepSpec", "make_client", "read_results", "run_sweep", "upgrade_sweep"]

#: A quick campaign that finishes in minutes on a laptop: what the README's main job runs.  Its
#: profile holds the penny cracks the diagnosis of the study found (a fixed count of spheres is
#: scale-free; cracks per volume give larger grains more flaws), with the strength calibrated on them.
QUICK = {"grains": 8, "overrides": ["packing.spheres=400"], "profile": "qiu2023-basalt-quick-flaws"}


@dataclass
class SweepSpec:
    sizes: list[str] = field(default_factory=lambda: list(SIZE_CLASSES))
    grains: int = 35
    seed: int = 1
    overrides: list[str] = field(default_factory=list)
    #: where the configuration file was read (provenance only: ``config`` holds what it said)
    config_file: str | None = None
    #: a calibrated profile's configuration (copied in, so the sweep stays the same if the profile changes)
    profile: str | None = None
    base: dict = field(default_factory=dict)
    #: the configuration file's content, read once when the sweep is defined: editing the file later
    #: makes another definition, which a resume refuses
    config: dict = field(default_factory=dict)
    #: grain generator that made (or makes) this campaign; a sweep.json without it is generation 1
    generation: int = GENERATION

    @classmethod
    def from_dict(cls, spec: dict, where: str = "sweep.json") -> "SweepSpec":
        """A spec as written to sweep.json.

        Older files lack ``generation`` (they are generation 1) and ``config`` (their configuration
        file is read again, so a resume still refuses rows the file no longer makes).
        """
        spec = {"generation": 1, **spec}
        unknown = sorted(set(spec) - set(cls.__dataclass_fields__))
        if unknown:
            raise DataError(f"{where}: damaged sweep definition: unknown key(s) {', '.join(unknown)}")
        if "config" not in spec and spec.get("config_file"):
            spec["config"] = read_toml(spec["config_file"])
        try:
            return cls(**spec)
        except TypeError as exc:
            raise DataError(f"{where}: damaged sweep definition ({exc})") from None

    @classmethod
    def with_profile(cls, profile: str | None, config_file: str | Path | None = None, **kw) -> "SweepSpec":
        """A spec whose profile and configuration file are copied in (their content, not their paths)."""
        if config_file is not None:
            kw.update(config_file=str(config_file), config=read_toml(config_file))
        if profile is None:
            return cls(**kw)
        return cls(profile=str(profile), base=read_toml(profile_path(profile)), **kw)

    def validate(self) -> None:
        if self.generation != GENERATION:
            raise ConfigError(
                f"this campaign's grains are of generator generation {self.generation}; this crushgen makes "
                f"generation {GENERATION} grains (other packings for the same seeds), so it cannot add to it: "
                "start a new sweep directory"
            )
        bad = [s for s in self.sizes if s not in SIZE_CLASSES]
        twice = [s for s, n in Counter(self.sizes).items() if n > 1]
        if twice:
            raise ConfigError(f"sizes: {', '.join(twice)} given more than once; give each sieve class once")
        if bad:
            raise ConfigError(f"sizes: unknown sieve class(es) {', '.join(bad)}; valid: {', '.join(SIZE_CLASSES)}")
        if not self.sizes:
            raise ConfigError("sizes: at least one sieve class is needed")
        if not 1 <= self.grains <= 100_000:
            raise ConfigError(f"grains = {self.grains}: valid range 1-100000")


    def grain_seed(self, size: str, index: int) -> int:
        """Seed of grain ``index`` of class ``size``: the same grain in every sweep with this seed."""
        klass = list(SIZE_CLASSES).index(size)
        state = np.random.SeedSequence([self.seed, klass, index]).generate_state(2, dtype=np.uint32)
        return int(state[0]) << 31 | int(state[1]) >> 1

    def base_tree(self) -> dict:
        """The profile and the configuration file's content, merged (the file wins)."""
        return merge(copy.deepcopy(self.base), self.config)

    def base_config(self) -> CrushConfig:
        """The configuration every grain shares (class and seed aside)."""
        return load_config(None, self.overrides, base=self.base_tree())

    def configs(self) -> list[tuple[str, int, CrushConfig]]:
        """Every grain's configuration (validated); a :class:`ConfigError` when two grains are one."""
        out = []
        base = self.base_tree()
        for size in self.sizes:
            for i in range(self.grains):
                extra = [f'grain.size_class="{size}"', f"seed={self.grain_seed(size, i)}", *self.overrides]
                out.append((size, i, load_config(None, extra, base=base)))
        digests = Counter(cfg.digest() for _, _, cfg in out)
        if len(digests) < len(out):
            raise ConfigError(
                f"{len(out) - len(digests)} grain(s) of this sweep would repeat another's configuration "
                "(an override such as --set seed=N gives every grain of a class the same seed); remove it"
            )
        return out


def _flatten(row: dict[str, Any]) -> dict[str, Any]:
    flat = {}
    for k, v in row.items():
        if isinstance(v, dict):
            for k2, v2 in v.items():
                flat[f"{k}_{k2}"] = v2 if not isinstance(v2, (list, dict)) else json.dumps(v2)
        else:
            flat[k] = v
    return flat


def read_results(root: str | Path) -> pd.DataFrame:
    """The results table of a sweep, as stored (empty if nothing finished yet)."""
    return Sweep(root).require().results()


def crush_task(config_json: str, runs_root: str) -> dict:
    """Render and crush one grain (runs on a Dask worker); returns its flat result row."""
    cfg = CrushConfig.model_validate_json(config_json)
    return _flatten(run_lammps(render(cfg, runs_root)))


def _finished_row(run: RunDir | None) -> dict | None:
    """The row of a grain that finished but is not in the table yet (upgraded when older); None to run it."""
    if run is None:
        return None
    try:
        done = finished_result(run)
    except DataError as exc:
        if exc.path is None or Path(exc.path).parent != (run / MANIFEST).parent:
            raise
        return None  # a damaged manifest: the grain is rendered and crushed again
    return _flatten(done) if done is not None else None


def _current_rows(sweep: Sweep, rows: list[dict]) -> tuple[list[dict], int]:
    """``rows`` in the current summary version (older ones re-summarised from their run directories),
    and how many were re-summarised."""
    fresh, changed = [], 0
    for row in rows:
        if row.get("summary_version") == SUMMARY_VERSION:
            fresh.append(row)
            continue
        run = sweep.run_dir(row["run_dir"])
        done = upgrade_run(run) if run is not None else None
        if done is None:
            raise DataError(
                f"{sweep.results_path}: the row of {Path(str(row['run_dir'])).name} was summarised by an older "
                f"crushgen (summary version {row.get('summary_version', 1)}, now {SUMMARY_VERSION}) and its run "
                "directory holds no result to re-summarise; re-run the sweep into another --out",
                sweep.results_path,
            )
        fresh.append({**_flatten(done), "grain_index": row["grain_index"]})
        changed += 1
    return fresh, changed


def upgrade_sweep(root: str | Path) -> int:
    """Re-summarise a sweep's rows written by an older crushgen from their run directories.

    Returns how many rows changed.  A table whose runs are gone (a published one) cannot be
    upgraded: that is a :class:`DataError`.
    """
    sweep = Sweep(root).require()
    with sweep.lock():
        rows, changed = _current_rows(sweep, sweep.results().to_dict("records"))
        if changed:
            sweep.write_results(rows)
    return changed


def largest_first(todo: list[tuple[str, int, CrushConfig]]) -> list[tuple[str, int, CrushConfig]]:
    """Crushes in the order they are submitted: the largest class first (then by grain index), so that
    the campaign does not end with one big grain running alone while the other workers idle; Dask runs
    earlier submissions first.  At a fixed sphere radius the cost grows about as d⁴."""
    return sorted(todo, key=lambda item: (-SIZE_CLASSES[item[0]][1], item[1]))


def make_client(workers: int, scheduler: str | None = None, slurm: dict | None = None, connect_timeout: float = 10.0):
    """A Dask client: an existing scheduler, a SLURM cluster, or a loopback-only LocalCluster."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=connect_timeout)
        except (OSError, TimeoutError) as exc:
            raise EngineError(f"--scheduler {scheduler}: no Dask scheduler answered within {connect_timeout:g} s "
                              f"({type(exc).__name__}: {exc})") from None
    if slurm is not None:
        try:
            from dask_jobqueue import SLURMCluster
        except ImportError:  # pragma: no cover - depends on the cluster
            raise EngineError("--slurm needs dask-jobqueue: pip install dask-jobqueue") from None
        jobs = int(slurm.pop("jobs", 1))
        cluster = SLURMCluster(**slurm)
        cluster.scale(jobs=jobs)
        return Client(cluster)
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        # the scheduler's HTTP server (dashboard, health) on loopback and a free port: never on a network interface
        dashboard_address="127.0.0.1:0",
        silence_logs=40,
    )
    return Client(cluster)


@dataclass
class Progress:
    """A sweep's progress: counts over all its crushes, and by size class the crushes this run has to
    do (``queued``) and has finished, done or failed (``finished``), for an estimate of the time left
    that weighs each class by its cost (:func:`~crushgen.runs.estimate.remaining_seconds`)."""

    total: int
    done: int = 0
    failed: int = 0
    skipped: int = 0
    running: int = 0
    queued: Counter = field(default_factory=Counter)
    finished: Counter = field(default_factory=Counter)


def _check_same_definition(sweep: Sweep, old: SweepSpec, new: SweepSpec) -> None:
    if old.generation != new.generation:
        raise ConfigError(
            f"{sweep.root} holds generation-{old.generation} grains; this crushgen makes generation "
            f"{new.generation} (other packings for the same seeds): use another --out"
        )
    if asdict(old) != asdict(new):
        differ = [k for k, v in asdict(old).items() if asdict(new)[k] != v]
        raise ConfigError(
            f"{sweep.root} holds a sweep with another definition (differs in {', '.join(differ)}; see "
            f"{sweep.root / 'sweep.json'}); use another --out, or the same sizes, grains, seed, overrides, "
            "profile and configuration file content"
            + (f" (it was made with --profile {old.profile or 'none'})" if old.profile != new.profile else "")
        )


def _read_stored(sweep: Sweep, spec: SweepSpec, expected: dict[str, str]) -> tuple[bool, list[dict], list[dict], int]:
    """What ``sweep`` holds, all read and checked before anything is written.

    Parameters
    ----------
    sweep : Sweep
        The sweep directory (locked by the caller).
    spec : SweepSpec
        The campaign to run: a stored definition must be the same.
    expected : dict
        Run directory name of each grain's configuration digest: the stored rows must be of these.

    Returns
    -------
    defined : bool
        Whether the directory holds the sweep's definition already.
    rows : list of dict
        The stored results, in the current summary version.
    failures : list of dict
        The stored failures.
    resummarised : int
        How many of ``rows`` were re-summarised from an older version.
    """
    old = sweep.spec()
    if old is not None:
        _check_same_definition(sweep, SweepSpec.from_dict(old, str(sweep.root / "sweep.json")), spec)
    table = sweep.results()
    failures: list[dict] = sweep.failures().to_dict("records")
    stored = table.to_dict("records") if len(table) else []
    sweep.check_rows(stored, expected)
    rows, resummarised = _current_rows(sweep, stored)
    return old is not None, rows, failures, resummarised


def _plan(sweep: Sweep, configs: list[tuple[str, int, CrushConfig]], expected: dict[str, str],
          rows: list[dict]) -> tuple[list[tuple[str, int, CrushConfig]], int]:
    """The grains still to crush, and how many are skipped.

    A grain is skipped when its row is in ``rows``, or when its run directory holds its result
    (a crush that finished after the table was last written): that row is appended to ``rows``.

    Returns
    -------
    todo : list of (size class, grain index, configuration)
        The grains to crush, in the order of ``configs``.
    skipped : int
        The grains not to crush.
    """
    have = {r["digest"] for r in rows}
    todo, skipped = [], 0
    for size, index, cfg in configs:
        digest = cfg.digest()
        if digest in have:
            skipped += 1
            continue
        row = _finished_row(sweep.find_run(expected[digest]))  # finished but not yet in the table
        if row is not None:
            rows.append({**row, "grain_index": index})
            have.add(digest)
            skipped += 1
            continue
        todo.append((size, index, cfg))
    return todo, skipped


def _sweep_client(sweep: Sweep, workers: int, scheduler: str | None, slurm: dict | None):
    """:func:`make_client` for ``sweep``: its SLURM jobs write their output files into the sweep."""
    if slurm is not None and "log_directory" not in slurm:
        # the jobs' output files in the sweep, not in whatever folder the sweep was started from
        slurm = {**slurm, "log_directory": str(sweep.root / "slurm-logs")}
    return make_client(workers, scheduler, slurm)


def _crush_all(client, sweep: Sweep, todo: list[tuple[str, int, CrushConfig]], rows: list[dict],
               failures: list[dict], progress: Progress, retries: int,
               on_progress: Callable[[Progress], None] | None) -> None:
    """Crush ``todo`` on ``client`` and store each result as it comes.

    A crush that fails is tried again up to ``retries`` times, then recorded in the failures table;
    one that succeeds is appended to ``rows``, the results table is written, and an earlier failure
    of that grain is dropped.  ``progress`` is updated (and ``on_progress`` called) after each.
    """
    from dask.distributed import as_completed

    submit = lambda cfg: client.submit(crush_task, cfg.model_dump_json(), str(sweep.runs), pure=False)  # noqa: E731
    futures = {}
    for size, index, cfg in todo:
        futures[submit(cfg)] = (size, index, cfg, 0)
    progress.running = len(futures)
    pending = as_completed(list(futures))
    for fut in pending:
        size, index, cfg, tries = futures.pop(fut)
        try:
            row = fut.result()
        except Exception as exc:  # a failed crush never stops the sweep
            if tries < retries:
                again = submit(cfg)
                futures[again] = (size, index, cfg, tries + 1)
                pending.add(again)
                continue
            failures.append(
                {"digest": cfg.digest(), "size_class": size, "grain_index": index,
                 "seed": cfg.seed, "error": str(exc)[-4000:], "time": time.time()}
            )
            sweep.write_failures(failures)
            progress.failed += 1
        else:
            rows.append({**row, "grain_index": index})
            sweep.write_results(rows)
            if any(f["digest"] == row["digest"] for f in failures):
                failures = [f for f in failures if f["digest"] != row["digest"]]
                sweep.write_failures(failures)
            progress.done += 1
        progress.finished[size] += 1
        progress.running = len(futures)
        if on_progress:
            on_progress(progress)


def run_sweep(
    root: str | Path,
    spec: SweepSpec,
    workers: int = 2,
    scheduler: str | None = None,
    slurm: dict | None = None,
    retries: int = 1,
    on_progress: Callable[[Progress], None] | None = None,
) -> pd.DataFrame:
    """Run (or resume) the campaign ``spec`` in ``root``; returns the results table.

    Parameters
    ----------
    root : str or Path
        The sweep directory (made if missing; resumed if it holds this campaign).
    spec : SweepSpec
        The campaign.
    workers : int
        Crushes at once on the local Dask cluster.
    scheduler : str or None
        Address of an existing Dask scheduler to run on instead.
    slurm : dict or None
        dask-jobqueue SLURMCluster arguments (and ``jobs``) to run on instead.
    retries : int
        Further tries of a crush that fails before it is recorded as failed.
    on_progress : callable or None
        Called with the :class:`Progress` once the tables are read and after every crush.
    """
    spec.validate()
    configs = spec.configs()  # validates every grain's configuration before anything runs
    expected = {cfg.digest(): run_dir_name(cfg) for _, _, cfg in configs}
    sweep = Sweep(root)
    if sweep.root.exists() and not sweep.root.is_dir():
        raise DataError(f"{sweep.root}: exists and is not a directory; give --out a folder", sweep.root)
    with sweep.lock():
        defined, rows, failures, resummarised = _read_stored(sweep, spec, expected)
        if not defined:
            sweep.write_spec(asdict(spec))
        sweep.runs.mkdir(exist_ok=True)
        todo, skipped = _plan(sweep, configs, expected, rows)
        if (skipped or resummarised) and rows:
            sweep.write_results(rows)
        progress = Progress(total=len(configs), done=skipped, skipped=skipped)
        progress.queued.update(size for size, _, _ in todo)
        if on_progress:
            on_progress(progress)
        if todo:
            client = _sweep_client(sweep, workers, scheduler, slurm)
            try:
                _crush_all(client, sweep, largest_first(todo), rows, failures, progress, retries, on_progress)
            finally:
                client.close()
                if client.cluster is not None:
                    client.cluster.close()
        return pd.DataFrame(rows)
