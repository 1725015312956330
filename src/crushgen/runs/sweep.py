"""Campaigns: many grains of many sieve classes, on a Dask cluster, resumable.

Layout of a sweep directory::

    SWEEP/sweep.json          the campaign's definition (classes, grains, seed, overrides)
    SWEEP/runs/<run dir>/     one hash-named run directory per grain (see crushgen.layout)
    SWEEP/results.parquet     one row per finished crush (rewritten atomically after each)
    SWEEP/failures.parquet    crushes that failed twice, with their error
    SWEEP/.lock               held while a sweep runs on the directory

Only the process that drives the sweep writes the tables (Dask workers return
rows), and every write goes to a temporary file renamed over the old one, so
the tables are readable at every moment.  A sweep started again skips every
grain whose result is in the table or in its run directory: it reruns nothing
that finished and loses nothing.
"""

from __future__ import annotations

import fcntl
import json
import os
import time
import warnings
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import pandas as pd

from ..config import GENERATION, SIZE_CLASSES, ConfigError, CrushConfig, load_config
from ..layout import read_table
from ..postproc.crush import SUMMARY_VERSION
from .launch import read_result

RESULTS = "results.parquet"
FAILURES = "failures.parquet"
SPEC = "sweep.json"
LOCK = ".lock"

#: A quick campaign that finishes in minutes on a laptop: what the README's main job runs.
QUICK = {"grains": 8, "overrides": ["packing.spheres=400"], "profile": "qiu2023-basalt-quick"}


class SweepLocked(RuntimeError):
    """Another sweep holds this directory."""


@dataclass
class SweepSpec:
    sizes: list[str] = field(default_factory=lambda: list(SIZE_CLASSES))
    grains: int = 35
    seed: int = 1
    overrides: list[str] = field(default_factory=list)
    config_file: str | None = None
    #: a calibrated profile's configuration (copied in, so the sweep stays the same if the profile changes)
    profile: str | None = None
    base: dict = field(default_factory=dict)
    #: grain generator that made (or makes) this campaign; a sweep.json without it is generation 1
    generation: int = GENERATION

    @classmethod
    def from_json(cls, text: str) -> "SweepSpec":
        """A spec as written to sweep.json (older files lack ``generation``: they are generation 1)."""
        return cls(**{"generation": 1, **json.loads(text)})

    @classmethod
    def with_profile(cls, profile: str | None, **kw) -> "SweepSpec":
        from ..config import _read_toml, profile_path

        if profile is None:
            return cls(**kw)
        path = profile_path(profile)
        return cls(profile=str(profile), base=_read_toml(path), **kw)

    def validate(self) -> None:
        if self.generation != GENERATION:
            raise ConfigError(
                f"this campaign's grains are of generator generation {self.generation}; this crushgen makes "
                f"generation {GENERATION} grains (other packings for the same seeds), so it cannot add to it: "
                "start a new sweep directory"
            )
        bad = [s for s in self.sizes if s not in SIZE_CLASSES]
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

    def configs(self) -> list[tuple[str, int, CrushConfig]]:
        out = []
        for size in self.sizes:
            for i in range(self.grains):
                extra = [f'grain.size_class="{size}"', f"seed={self.grain_seed(size, i)}", *self.overrides]
                out.append((size, i, load_config(self.config_file, extra, base=self.base)))
        return out


@contextmanager
def sweep_lock(root: Path) -> Iterator[None]:
    root.mkdir(parents=True, exist_ok=True)
    fh = open(root / LOCK, "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        owner = fh.read().strip() or "?"
        fh.close()
        raise SweepLocked(f"{root}: another sweep is running on this directory (pid {owner}); wait for it or use another --out")
    fh.seek(0)
    fh.truncate()
    fh.write(str(os.getpid()))
    fh.flush()
    try:
        yield
    finally:
        fcntl.flock(fh, fcntl.LOCK_UN)
        fh.close()


def _flatten(row: dict[str, Any]) -> dict[str, Any]:
    flat = {}
    for k, v in row.items():
        if isinstance(v, dict):
            for k2, v2 in v.items():
                flat[f"{k}_{k2}"] = v2 if not isinstance(v2, (list, dict)) else json.dumps(v2)
        else:
            flat[k] = v
    return flat


def write_table(rows: list[dict], path: Path) -> None:
    """Write ``rows`` to Parquet atomically (temporary file, then rename)."""
    df = pd.DataFrame(rows)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    df.to_parquet(tmp, index=False)
    os.replace(tmp, path)


def read_results(root: str | Path) -> pd.DataFrame:
    """The results table of a sweep (empty if nothing finished yet)."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such sweep directory")
    path = root / RESULTS
    return read_table(path) if path.exists() else pd.DataFrame()


def current_results(root: str | Path) -> pd.DataFrame:
    """The results table of a finished sweep, its rows re-summarised first where an older crushgen
    summarised them and their run directories are at hand (a table whose runs are gone, such as a
    published one, is returned as it is: check its ``summary_version``)."""
    root = Path(root)
    table = read_results(root)
    if not len(table) or ("summary_version" in table and (table["summary_version"] == SUMMARY_VERSION).all()):
        return table
    if not (root / "runs").is_dir():  # a published table: nothing to re-summarise, and nothing to write
        return table
    try:
        with sweep_lock(root):
            rows, changed = _current_rows(root, read_results(root).to_dict("records"), strict=False)
            if changed:
                write_table(rows, root / RESULTS)
    except SweepLocked:  # a sweep is running here and will re-summarise them itself
        return table
    return read_results(root)


def crush_task(config_json: str, runs_root: str) -> dict:
    """Render and crush one grain (runs on a Dask worker); returns its flat result row."""
    from ..generator.deck import render
    from .launch import run_lammps

    cfg = CrushConfig.model_validate_json(config_json)
    run_dir = render(cfg, runs_root)
    return _flatten(run_lammps(run_dir))


def _finished_row(runs_root: Path, cfg: CrushConfig) -> dict | None:
    from ..generator.deck import run_dir_name

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a damaged result.json: the crush is simply run again
        done = read_result(runs_root / run_dir_name(cfg))
    return _flatten(done) if done is not None else None


def _current_rows(root: Path, rows: list[dict], strict: bool = True) -> tuple[list[dict], bool]:
    """``rows`` in the current summary version, re-summarised from their run directories where older.

    A stale row whose run directory holds no result is an error when ``strict``, else kept as it is.
    """
    fresh, changed = [], False
    for row in rows:
        if row.get("summary_version") == SUMMARY_VERSION:
            fresh.append(row)
            continue
        run_dir = root / "runs" / Path(row["run_dir"]).name  # the sweep may have been moved
        done = read_result(run_dir)
        if done is None and not strict:
            fresh.append(row)
            continue
        if done is None:
            raise ConfigError(
                f"{root / RESULTS}: the row of {run_dir.name} was summarised by an older crushgen (summary "
                f"version {row.get('summary_version', 1)}, now {SUMMARY_VERSION}) and {run_dir} holds no "
                "result to re-summarise; re-run the sweep into another --out"
            )
        fresh.append({**_flatten(done), "grain_index": row["grain_index"]})
        changed = True
    return fresh, changed


def make_client(workers: int, scheduler: str | None = None, slurm: dict | None = None):
    """A Dask client: an existing scheduler, a SLURM cluster, or a loopback-only LocalCluster."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler)
    if slurm is not None:
        try:
            from dask_jobqueue import SLURMCluster
        except ImportError:  # pragma: no cover - depends on the cluster
            raise RuntimeError("--slurm needs dask-jobqueue: pip install dask-jobqueue") from None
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
    total: int
    done: int = 0
    failed: int = 0
    skipped: int = 0
    running: int = 0


def run_sweep(
    root: str | Path,
    spec: SweepSpec,
    workers: int = 2,
    scheduler: str | None = None,
    slurm: dict | None = None,
    retries: int = 1,
    on_progress: Callable[[Progress], None] | None = None,
) -> pd.DataFrame:
    """Run (or resume) the campaign ``spec`` in ``root``; returns the results table."""
    from dask.distributed import as_completed

    spec.validate()
    configs = spec.configs()  # validates every grain's configuration before anything runs
    root = Path(root)
    with sweep_lock(root):
        spec_path = root / SPEC
        if spec_path.exists():
            old = asdict(SweepSpec.from_json(spec_path.read_text()))
            if old["generation"] != spec.generation:
                raise ConfigError(
                    f"{root} holds generation-{old['generation']} grains; this crushgen makes generation "
                    f"{spec.generation} (other packings for the same seeds): use another --out"
                )
            if old != asdict(spec):
                raise ConfigError(
                    f"{root} holds a sweep with another definition ({spec_path}); use another --out "
                    "or the same sizes, grains, seed and overrides"
                )
        else:
            spec_path.write_text(json.dumps(asdict(spec), indent=2))
        runs_root = root / "runs"
        runs_root.mkdir(exist_ok=True)
        table = read_results(root)
        if len(table) and "digest" not in table.columns:
            raise ConfigError(f"{root / RESULTS}: no 'digest' column; not a crushgen results table")
        rows, resummarised = _current_rows(root, table.to_dict("records") if len(table) else [])
        have = {r["digest"] for r in rows}
        old_failures = root / FAILURES
        failures: list[dict] = read_table(old_failures).to_dict("records") if old_failures.exists() else []
        todo = []
        progress = Progress(total=len(configs))
        for size, index, cfg in configs:
            digest = cfg.digest()
            if digest in have:
                progress.skipped += 1
                continue
            row = _finished_row(runs_root, cfg)  # finished but not yet in the table
            if row is not None:
                rows.append({**row, "grain_index": index})
                have.add(digest)
                progress.skipped += 1
                continue
            todo.append((size, index, cfg))
        if (progress.skipped or resummarised) and rows:
            write_table(rows, root / RESULTS)
        progress.done = progress.skipped
        if on_progress:
            on_progress(progress)
        if todo:
            client = make_client(workers, scheduler, slurm)
            try:
                submit = lambda cfg: client.submit(  # noqa: E731
                    crush_task, cfg.model_dump_json(), str(runs_root), pure=False
                )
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
                        write_table(failures, root / FAILURES)
                        progress.failed += 1
                    else:
                        rows.append({**row, "grain_index": index})
                        write_table(rows, root / RESULTS)
                        if any(f["digest"] == row["digest"] for f in failures):
                            failures = [f for f in failures if f["digest"] != row["digest"]]
                            write_table(failures, root / FAILURES)
                        progress.done += 1
                    progress.running = len(futures)
                    if on_progress:
                        on_progress(progress)
            finally:
                client.close()
                if client.cluster is not None:
                    client.cluster.close()
        return pd.DataFrame(rows)
