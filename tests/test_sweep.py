"""Campaigns on Dask: two local workers, resume after a kill -9, lock, retry, refusal of a changed definition."""

from __future__ import annotations

import json
import shutil
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from crushgen.config import ConfigError
from crushgen.errors import DataError
from crushgen.runs.sweep import SweepSpec, read_results, run_sweep
from crushgen.store import LOCK, RESULTS, Sweep, SweepLocked, read_parquet

pytestmark = pytest.mark.lammps

#: tiny, strong grains: a few seconds of LAMMPS each
TINY = ["packing.spheres=150", "bonds.strength_scale=20"]


def tiny_spec(grains: int = 2, sizes=("6-9", "9-12"), extra=()) -> SweepSpec:
    return SweepSpec(sizes=list(sizes), grains=grains, seed=3, overrides=[*TINY, *extra])


def result_times(root: Path) -> dict[str, float]:
    """Modification time of each finished run's result.json (a rerun would change it)."""
    return {p.parent.name: p.stat().st_mtime_ns for p in (root / "runs").glob("*/result.json")}


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    seen = []
    table = run_sweep(root, tiny_spec(), workers=2, on_progress=lambda p: seen.append((p.done, p.failed)))
    return root, table, seen


def test_two_workers_crush_every_grain(finished_sweep):
    root, table, seen = finished_sweep
    assert len(table) == 4
    assert table["digest"].is_unique
    assert sorted(table["size_class"]) == ["6-9", "6-9", "9-12", "9-12"]
    assert (table["sigma"] > 1e6).all()  # every grain reached a real peak (> 1 MPa at strength x20)
    assert (table["broken_end"] > 0).all()
    assert seen[-1] == (4, 0)
    on_disk = read_results(root)
    assert on_disk["digest"].tolist() == table["digest"].tolist()
    # different grains: the seeds of a class differ and so do their strengths
    assert table.groupby("size_class")["seed"].nunique().tolist() == [2, 2]
    assert table["sigma"].nunique() == 4


def test_rerun_resumes_without_crushing_again(finished_sweep):
    root, table, _ = finished_sweep
    before = result_times(root)
    again = run_sweep(root, tiny_spec(), workers=2)
    assert result_times(root) == before
    assert sorted(again["digest"]) == sorted(table["digest"])


def test_changed_definition_is_refused(finished_sweep):
    root, _, _ = finished_sweep
    with pytest.raises(ConfigError, match="another definition"):
        run_sweep(root, tiny_spec(grains=3), workers=1)


def _as_summary_version_1(root: Path) -> None:
    """Make a sweep look as crushgen wrote it before the support became the load cell."""
    _as_summary_version_1_table(root)
    for path in (root / "runs").glob("*/result.json"):
        row = json.loads(path.read_text())
        row.pop("summary_version")
        row["peak_force"] = row.pop("peak_force_top")
        path.write_text(json.dumps(row))


def test_rows_of_an_older_summary_are_remade_from_their_runs_not_mixed(finished_sweep, tmp_path):
    import shutil

    from crushgen.postproc.crush import force_displacement
    from crushgen.store import SUMMARY_VERSION
    from crushgen.store import LOAD_CELL

    root = tmp_path / "moved"  # a copied sweep: its rows still name the old run directories
    shutil.copytree(finished_sweep[0], root)
    _as_summary_version_1(root)
    logs = {p: p.stat().st_mtime_ns for p in (root / "runs").glob("*/log.lammps")}
    table = run_sweep(root, tiny_spec(), workers=1)
    assert {p: p.stat().st_mtime_ns for p in logs} == logs  # re-summarised, not crushed again
    assert (table["summary_version"] == SUMMARY_VERSION).all()
    for row in table.itertuples():
        support = force_displacement(root / "runs" / Path(row.run_dir).name)[LOAD_CELL]
        assert row.peak_force == support.max() < row.peak_force_top
    assert read_results(root)["peak_force"].tolist() == table["peak_force"].tolist()
    # an old row whose run directory holds nothing to re-summarise is refused, not kept
    _as_summary_version_1(root)
    next((root / "runs").glob("*/result.json")).unlink()
    with pytest.raises(DataError, match=f"summary version 1, now {SUMMARY_VERSION}.*no result to re-summarise"):
        run_sweep(root, tiny_spec(), workers=1)


def test_a_sweep_says_which_crushes_did_not_crush_their_grain(tmp_path):
    """The platen stopped at 0.4 % of the gap, before any grain could fail: every run is complete, none
    crushed its grain, and the sweep's summary says so instead of printing their forces as strengths."""
    from typer.testing import CliRunner

    from crushgen.cli import app

    out = CliRunner().invoke(app, ["sweep", "--sizes", "6-9", "--grains", "2", "--seed", "3", "--workers", "1",
                                   "--profile", "none", *[a for o in TINY for a in ("--set", o)],
                                   "--set", "loading.max_travel=0.004", "--out", str(tmp_path / "s")])
    assert out.exit_code == 0, out.output
    assert "2 crushes in" in out.output
    assert "2 of them did not crush their grain" in out.output and "[yellow]" not in out.output
    kept, left_out = Sweep(tmp_path / "s").strength_results()
    assert len(kept) == 0 and len(left_out) == 2 and not left_out["crushed"].any()


def test_second_sweep_on_the_same_directory_is_refused(tmp_path):
    with Sweep(tmp_path).lock():
        with pytest.raises(SweepLocked, match="another sweep is running"):
            run_sweep(tmp_path, tiny_spec(grains=1), workers=1)
    assert not (tmp_path / RESULTS).exists()


def test_failed_crush_is_recorded_and_the_sweep_goes_on(tmp_path):
    # a wall-clock limit no crush can meet: every crush times out, twice
    table = run_sweep(tmp_path, tiny_spec(grains=1, sizes=("6-9",), extra=["run.timeout=0.05"]), workers=1)
    assert table.empty
    failures = pd.read_parquet(tmp_path / "failures.parquet")
    assert len(failures) == 1
    assert "timeout" in failures["error"].iloc[0].lower() or "wall" in failures["error"].iloc[0].lower()


def test_bad_class_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(ConfigError, match="unknown sieve class.*valid: 6-9"):
        run_sweep(tmp_path / "s", SweepSpec(sizes=["5-7"], grains=1))
    assert not (tmp_path / "s").exists()


def _sweep_command(root: Path, grains: int) -> list[str]:
    sets = [x for o in TINY for x in ("--set", o)]
    return [sys.executable, "-c", "from crushgen.cli import app; app()", "sweep", "--sizes", "6-9,9-12",
            "--grains", str(grains), "--seed", "5", "--out", str(root), "--workers", "2", *sets]


def _rows(root: Path) -> int:
    try:
        return len(read_parquet(root / RESULTS))
    except (FileNotFoundError, OSError):
        return 0


@pytest.mark.parametrize("kill_after_rows", [0, 2])
def test_sweep_killed_with_sigkill_resumes_without_loss(tmp_path, kill_after_rows):
    """A real sweep process (and its Dask workers and LAMMPS runs) is killed -9, then started again."""
    root = tmp_path / "sweep"
    grains = 3
    proc = subprocess.Popen(_sweep_command(root, grains), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.monotonic() + 300
    # kill_after_rows = 0: kill as soon as a crush is running (no row yet); else after that many rows
    while time.monotonic() < deadline and proc.poll() is None:
        if kill_after_rows == 0 and list((root / "runs").glob("*/log.lammps")):
            break
        if kill_after_rows and _rows(root) >= kill_after_rows:
            break
        time.sleep(0.1)
    assert proc.poll() is None, f"the sweep ended before the kill: {proc.stderr.read().decode()[-2000:]}"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(0.5)
    rows_at_kill = _rows(root)  # the table is readable right after the kill
    assert rows_at_kill >= kill_after_rows
    finished = result_times(root)
    assert len(finished) < 2 * grains, "the kill came too late to test anything"

    done = subprocess.run(_sweep_command(root, grains), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    table = pd.read_parquet(root / RESULTS)
    assert len(table) == 2 * grains
    assert table["digest"].is_unique
    after = result_times(root)
    # nothing that had finished before the kill was crushed again
    assert {k: after[k] for k in finished} == finished
    assert json.loads((root / "sweep.json").read_text())["grains"] == grains


def test_sweep_of_an_older_grain_generator_is_not_extended(tmp_path):
    """A sweep.json from before the generation marker holds other packings for the same seeds: refused."""
    from dataclasses import asdict

    spec = tiny_spec()
    old = {k: v for k, v in asdict(spec).items() if k != "generation"}
    (tmp_path / "sweep.json").write_text(json.dumps(old))
    with pytest.raises(ConfigError, match="generation-1 grains; this crushgen makes generation"):
        run_sweep(tmp_path, spec, workers=1)
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())
    with pytest.raises(ConfigError, match="grains are of generator generation 1"):
        SweepSpec.from_dict(old).validate()


def test_readers_never_write_and_an_explicit_upgrade_resummarises(finished_sweep, tmp_path):
    """Reading an old sweep (report, diagnose) labels its rows' summary version and writes nothing;
    `crushgen upgrade` re-summarises them from their runs; a table without its runs cannot be."""
    import shutil

    from crushgen.analysis.sweep_stats import load_sweep
    from crushgen.cli import app
    from crushgen.analysis.strength_data import from_sweep
    from crushgen.runs.sweep import upgrade_sweep
    from crushgen.store import SUMMARY_VERSION, check_same_measure, summary_version
    from typer.testing import CliRunner

    root = tmp_path / "old"
    shutil.copytree(finished_sweep[0], root)
    (root / LOCK).unlink(missing_ok=True)
    _as_summary_version_1(root)
    stale = read_parquet(root / RESULTS)
    with pytest.raises(ValueError, match=f"summary version 1 .*moving.*version {SUMMARY_VERSION} .*support"):
        check_same_measure(summary_version(stale), summary_version(finished_sweep[1]), "old", "new")
    files = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in root.rglob("*") if p.is_file()}
    assert from_sweep(root).summary_version == 1  # as stored
    assert summary_version(load_sweep(root).results) == 1
    assert {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in root.rglob("*") if p.is_file()} == files
    assert not (root / LOCK).exists()
    # the explicit step: the command line, then the same through the library (nothing left to do)
    res = CliRunner().invoke(app, ["upgrade", str(root)])
    assert res.exit_code == 0 and "4 row(s) re-summarised" in res.output.replace("\n", ""), res.output
    assert upgrade_sweep(root) == 0
    assert from_sweep(root).summary_version == SUMMARY_VERSION
    # a published table without its runs stays as it is and cannot be upgraded
    (root / "runs").rename(tmp_path / "runs-elsewhere")
    _as_summary_version_1_table(root)
    assert from_sweep(root).summary_version == 1
    with pytest.raises(DataError, match="no result to re-summarise"):
        upgrade_sweep(root)


def _as_summary_version_1_table(root: Path) -> None:
    table = read_parquet(root / RESULTS).drop(columns=["summary_version"])
    table["peak_force"] = table.pop("peak_force_top")
    table.to_parquet(root / RESULTS, index=False)


def test_an_archived_sweep_is_a_few_tables_that_read_and_resume_as_the_original(finished_sweep, tmp_path):
    """`crushgen archive` copies the tables whole and packs the run directories into one table of their
    manifests and results: the copy reads as the original (each packed run's manifest and result are
    the original's), a sweep on it crushes nothing, a resumed copy with more grains crushes only those and
    packs again into one table, and a busy sweep or a used destination is refused."""
    from typer.testing import CliRunner

    from crushgen.cli import app
    from crushgen.postproc.crush import force_displacement
    from crushgen.store import CURVES_TABLE, RUNS_TABLE, PackedRun, RunDir, archive

    root, table, _ = finished_sweep
    copy = tmp_path / "copy"
    out = CliRunner().invoke(app, ["archive", str(root), str(copy)])
    assert out.exit_code == 0, out.output
    assert "4 run directories packed" in " ".join(out.output.split())
    assert "failure modes kept: 4" in " ".join(out.output.split())
    assert sorted(p.name for p in copy.iterdir()) == sorted([RESULTS, RUNS_TABLE, "sweep.json"])
    assert (copy / RESULTS).read_bytes() == (root / RESULTS).read_bytes()
    sweep = Sweep(copy)
    assert sweep.results()["digest"].tolist() == table["digest"].tolist()
    for row in table.to_dict("records"):
        packed, original = sweep.run_dir(row["run_dir"]), RunDir(root / "runs" / Path(row["run_dir"]).name)
        assert isinstance(packed, PackedRun) and packed.path == copy / "runs" / original.name
        assert packed.manifest() == original.manifest()
        assert packed.result() == {**original.result(), "run_dir": str(packed.path)}
        assert packed.stored_failure_mode()["mode"] in ("I", "II", "III")
        with pytest.raises(DataError, match="packed run"):
            packed.write_result(original.result())
    again = run_sweep(copy, tiny_spec(), workers=1)
    assert sorted(again["digest"]) == sorted(table["digest"])
    assert not any((copy / "runs").iterdir())  # nothing crushed again
    # a grain lost from both tables: only it is crushed, into runs/, and packing again merges it in
    lost = Path(table["run_dir"].iloc[-1]).name
    sweep.write_results(read_parquet(copy / RESULTS).iloc[:-1].to_dict("records"))
    runs = read_parquet(copy / RUNS_TABLE)
    runs[runs["name"] != lost].to_parquet(copy / RUNS_TABLE)
    resumed = run_sweep(copy, tiny_spec(), workers=1)
    assert len(resumed) == 4 and [p.name for p in (copy / "runs").iterdir()] == [lost]
    repacked = archive(copy, tmp_path / "repacked")
    assert repacked["run_dirs"] == 4 and not (tmp_path / "repacked" / "runs").exists()
    assert sorted(r.name for r in Sweep(tmp_path / "repacked").packed_runs()) == sorted(
        Path(d).name for d in table["run_dir"])
    assert sorted(run_sweep(tmp_path / "repacked", tiny_spec(), workers=1)["digest"]) == sorted(table["digest"])
    # refused: a destination in use, one inside the campaign, a sweep that is running
    with pytest.raises(DataError, match="not empty"):
        archive(root, copy)
    with pytest.raises(DataError, match="inside"):
        archive(root, root / "copy")
    with Sweep(root).lock():
        with pytest.raises(SweepLocked, match="running"):
            archive(root, tmp_path / "busy")
        assert not (tmp_path / "busy").exists()
        # ... unless asked: a snapshot of a running campaign, its table copied before its run directories
        snapshot = archive(root, tmp_path / "snapshot", running=True)
    assert snapshot["run_dirs"] == 4 and not (tmp_path / "snapshot" / LOCK).exists()
    assert Sweep(tmp_path / "snapshot").results()["digest"].tolist() == table["digest"].tolist()
    # with --curves the platen tables are kept as one more table: each copy's curve is the original's
    out = CliRunner().invoke(app, ["archive", str(root), str(tmp_path / "curves"), "--curves"])
    assert out.exit_code == 0, out.output
    assert (tmp_path / "curves" / CURVES_TABLE).is_file()
    kept_runs = Sweep(tmp_path / "curves").packed_runs()
    assert len(kept_runs) == 4
    for kept in kept_runs:
        pd.testing.assert_frame_equal(force_displacement(kept), force_displacement(root / "runs" / kept.name))
    assert all(r.kept_curve() is None for r in Sweep(copy).packed_runs())  # not asked: not kept


def test_a_damaged_runs_table_is_refused_naming_the_table_and_the_run(finished_sweep, tmp_path):
    """A runs table is read as strictly as the files it replaces: a table without the record columns, a
    run with two rows, and a damaged record inside a row are each a DataError naming the table (and the
    run); the sweep rebuilds a grain whose packed result is damaged rather than trust it."""
    from crushgen.store import RUNS_TABLE, archive

    root, table, _ = finished_sweep
    copy = tmp_path / "copy"
    archive(root, copy)
    runs = pd.read_parquet(copy / RUNS_TABLE)
    name = runs["name"][0]
    runs.drop(columns=["manifest"]).to_parquet(copy / RUNS_TABLE)
    with pytest.raises(DataError, match=r"runs.parquet: no column 'manifest'"):
        Sweep(copy).find_run(name)
    pd.concat([runs, runs.iloc[:1]]).to_parquet(copy / RUNS_TABLE)
    with pytest.raises(DataError, match="several rows"):
        Sweep(copy).find_run(name)
    damaged = runs.copy()
    damaged.loc[0, "manifest"] = "{" * 10 + "not json"
    damaged.loc[0, "result"] = "[" * 100000
    damaged.to_parquet(copy / RUNS_TABLE)
    run = Sweep(copy).find_run(name)
    with pytest.raises(DataError, match=rf"runs.parquet\[{name}\]/crushgen.json: damaged manifest"):
        run.manifest()
    with pytest.raises(DataError, match="nested too deeply"):
        run.stored_result()


def test_a_light_copy_keeps_each_runs_failure_mode_for_report_and_diagnose(finished_sweep, tmp_path):
    """A failure mode is classified from the curve and the fragments, which a light copy leaves behind:
    `archive` classifies each run from the original and keeps the mode in its copy, so the report and
    `diagnose --modes` of the copy (and of a copy of the copy) give the original's modes and post-peak
    drops; without the record the copy names what is missing, and a record of other thresholds or of
    another run is refused rather than read as this run's."""
    from crushgen.analysis.modes import ModeCriteria, classify_for_record, classify_run, failure_mode
    from crushgen.analysis.sweep_stats import classify_modes, load_sweep
    from crushgen.analysis.strength_data import from_sweep
    from crushgen.errors import MissingData
    from crushgen.store import FAILURE_MODE, RunDir, archive

    root, table, _ = finished_sweep
    copy = tmp_path / "copy"
    counts = archive(root, copy, classify=classify_for_record)
    assert counts["classified"] == 4 and counts["not_classified"] == []
    original, light = classify_modes(load_sweep(root)), classify_modes(load_sweep(copy))
    assert original["mode"].isin(["I", "II", "III"]).all()
    assert light["mode"].tolist() == original["mode"].tolist()
    assert set(original["mode_source"]) == {"outputs"} and set(light["mode_source"]) == {"record"}
    a, b = from_sweep(root, modes=True).grains, from_sweep(copy, modes=True).grains
    assert b["mode"].tolist() == a["mode"].tolist()
    assert b["post_peak_drop"].tolist() == pytest.approx(a["post_peak_drop"].tolist())
    assert (a["post_peak_drop"] > 0).all()  # every grain lost force after its peak: a real drop was kept
    # a copy of the copy keeps the records it cannot make
    again = archive(copy, tmp_path / "copy2", classify=classify_for_record)
    assert again["classified"] == 4
    assert classify_modes(load_sweep(tmp_path / "copy2"))["mode"].tolist() == original["mode"].tolist()

    run = Sweep(copy).packed_runs()[0]
    mode, features = classify_run(root / "runs" / run.name)
    assert failure_mode(run)[:2] == (mode, pytest.approx(features, nan_ok=True))
    with pytest.raises(DataError, match="other thresholds.*sharp_drop"):
        failure_mode(run, ModeCriteria(sharp_drop=0.9))
    # a record of another run is refused; a run made again loses its old mode with its old outputs
    loose = tmp_path / "loose"
    shutil.copytree(root / "runs" / run.name, loose)
    original = RunDir(loose)
    record = json.loads(run.document_text(FAILURE_MODE))
    (original / FAILURE_MODE).write_text(json.dumps({**record, "digest": "0" * 64}))
    for name in ("platen.txt", "breaks.txt"):
        (original / name).unlink()
    with pytest.raises(DataError, match="another run"):
        failure_mode(original)
    original.clear_outputs()
    assert not (original / FAILURE_MODE).exists()

    # a copy made without modes says what is missing instead of guessing
    bare = tmp_path / "bare"
    assert archive(root, bare)["classified"] == 0
    notes = classify_modes(load_sweep(bare))
    assert notes["mode"].isna().all() and notes["mode_note"].str.contains(FAILURE_MODE).all()
    with pytest.raises(MissingData, match=FAILURE_MODE):
        from_sweep(bare, modes=True)
