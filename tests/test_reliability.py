"""Faults crushgen must survive: damaged outputs, hung or starved LAMMPS, full disks, killed sweeps.

Each test names the guarantee it checks (docs/guarantees.md lists them all).  Real LAMMPS runs use
tiny grains (100-250 spheres) and fake engines are small shell scripts, so the file runs in a few
minutes on two shared cores; the kill test is the longest (~2-3 min, one Dask worker).
"""

from __future__ import annotations

import ctypes
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
import warnings
from dataclasses import asdict
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pandas as pd
import psutil
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crushgen.config import load_config
from crushgen.generator.deck import render
from crushgen.store import (BOND_TABLE, BREAKS, DECK, LOAD_CELL, LOG, MANIFEST, PLATEN_TABLE, RESULT, RESULTS, RunDir, Sweep,
                             read_manifest, read_parquet)
from crushgen.postproc.crush import summarise
from crushgen.postproc.tables import BREAK_COLUMNS, PLATEN_COLUMNS, TruncatedOutput, read_breaks, read_platen_table
from crushgen.runs.engine import Engine, find_engine
from crushgen.runs.launch import LammpsError, run_lammps
from crushgen.runs.sweep import SweepSpec, make_client, run_sweep

CI = settings(database=None, deadline=None, derandomize=True, max_examples=120,
              suppress_health_check=[HealthCheck.too_slow])

#: a tiny strong grain: ~100 spheres, a crush of a few seconds
TINY = ['grain.size_class="6-9"', "packing.spheres=100", "bonds.strength_scale=20"]


def tiny_config(*extra: str, seed: int = 21):
    return load_config(overrides=[f"seed={seed}", *TINY, *extra])


def damaged_copy(run_dir: Path, dest: Path) -> Path:
    shutil.copytree(run_dir, dest)
    return dest


def cut_mid_line(text: str, fraction: float = 0.5) -> str:
    """``text`` cut in the middle of a line (never right after a newline)."""
    i = int(len(text) * fraction)
    while text[i - 1] == "\n" or text[i] == "\n":
        i += 1
    return text[:i]


# ================================================================ corrupt post-processing inputs


def _complete_rows(prefix: str, skip_header: bool) -> np.ndarray:
    """Independent oracle: the numbers of every line of ``prefix`` that ends with a newline."""
    lines = prefix.split("\n")[:-1]  # the piece after the last newline is incomplete
    if skip_header:
        lines = lines[1:]
    rows = [[float(x) for x in line.split()] for line in lines if line.strip()]
    return np.array(rows, dtype=float).reshape(-1, len(PLATEN_COLUMNS) if skip_header else len(BREAK_COLUMNS))


@pytest.mark.lammps
@CI
@given(fraction=st.floats(0.0, 1.0))
def test_platen_table_cut_anywhere_gives_only_true_rows(small_crush, fraction):
    """Cut at any byte: the rows read are exactly the complete rows written, with a warning if a row was cut.

    Before the fix in tables.py a row cut inside its last number (ke) still had 8 fields and was
    read with a wrong value.
    """
    run_dir, _ = small_crush
    text = (run_dir / PLATEN_TABLE).read_text()
    prefix = text[: int(len(text) * fraction)]
    header_end = text.index("\n") + 1
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / PLATEN_TABLE
        path.write_text(prefix)
        if len(prefix) < header_end - 1:
            with pytest.raises(ValueError, match="not a crushgen platen table"):
                read_platen_table(path)
            return
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            table = read_platen_table(path)
    expected = pd.DataFrame(_complete_rows(prefix + ("\n" if len(prefix) == header_end - 1 else ""), True),
                            columns=PLATEN_COLUMNS).drop_duplicates("step", keep="last")
    np.testing.assert_array_equal(table.to_numpy(dtype=float), expected.to_numpy(dtype=float))
    cut_row = len(prefix) >= header_end and not prefix.endswith("\n")
    assert any(issubclass(w.category, TruncatedOutput) for w in caught) == cut_row


@pytest.mark.lammps
@CI
@given(fraction=st.floats(0.0, 1.0))
def test_break_file_cut_anywhere_gives_only_true_breaks(small_crush, fraction):
    run_dir, _ = small_crush
    text = (run_dir / BREAKS).read_text()
    prefix = text[: int(len(text) * fraction)]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / BREAKS
        path.write_text(prefix)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            breaks = read_breaks(path)
    expected = _complete_rows(prefix, False)
    got = breaks[BREAK_COLUMNS].to_numpy(dtype=float)
    expected[:, :2] = np.sort(expected[:, :2], axis=1)
    order = np.lexsort((expected[:, 1], expected[:, 0], expected[:, 2]))
    np.testing.assert_array_equal(got, expected[order])
    assert any(issubclass(w.category, TruncatedOutput) for w in caught) == (bool(prefix) and not prefix.endswith("\n"))


@pytest.mark.lammps
def test_truncated_platen_table_gives_the_peak_of_what_remains_with_a_warning(small_crush, tmp_path):
    run_dir, row = small_crush
    copy = damaged_copy(run_dir, tmp_path / "cut")
    text = (copy / PLATEN_TABLE).read_text()
    (copy / PLATEN_TABLE).write_text(cut_mid_line(text, 0.3))
    with pytest.warns(TruncatedOutput):
        part = summarise(copy)
    rows = np.loadtxt(io_lines(cut_mid_line(text, 0.3)), ndmin=2)
    assert part["peak_force"] == rows[:, PLATEN_COLUMNS.index(LOAD_CELL)].max() <= row["peak_force"]
    assert part["steps"] == int(rows[-1, 0]) < row["steps"]


def io_lines(text: str) -> list[str]:
    """The complete data lines of a table's text (header and the cut last line dropped)."""
    return text.split("\n")[1:-1]


@pytest.mark.lammps
def test_log_of_a_run_that_hit_an_error_is_a_partial_result_with_a_warning(small_crush, tmp_path):
    run_dir, row = small_crush
    copy = damaged_copy(run_dir, tmp_path / "error")
    log = (copy / LOG).read_text()
    (copy / LOG).write_text(log[: log.index("CRUSHGEN_DONE") - 300] + "\nERROR: Lost atoms: original 250 current 249 (src/thermo.cpp:494)\n")
    with pytest.warns(UserWarning, match="did not finish"):
        part = summarise(copy)
    assert part["complete"] is False


@pytest.mark.lammps
def test_empty_break_file_of_a_run_that_broke_bonds_is_not_silent(small_crush, tmp_path):
    run_dir, row = small_crush
    assert row["broken_end"] > 0
    copy = damaged_copy(run_dir, tmp_path / "nobreaks")
    (copy / BREAKS).write_text("")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        part = summarise(copy)
    assert caught or part["complete"] is False, f"broken_end = {part['broken_end']} reported silently"


@pytest.mark.lammps
def test_bonds_of_a_fragment_that_left_the_box_are_not_a_lost_break_file(small_crush, tmp_path):
    # Knocked-off fragments fly on until they leave the fixed box and LAMMPS deletes them ('lost
    # ignore'); a two-sphere fragment's bond drops out of the platen table's count without a break
    # record.  Simulate one: the record of a bond between two otherwise unbonded spheres removed,
    # the log's atom count two lower.  A cut tail of the break file must still be flagged.
    run_dir, row = small_crush
    assert row["broken_end"] > 20 and row["complete"] is True
    breaks = read_breaks(run_dir / BREAKS)
    bonds = pd.read_csv(run_dir / BOND_TABLE)
    intact = bonds[~bonds.set_index(["id1", "id2"]).index.isin(breaks.set_index(["id1", "id2"]).index)]
    bonded = set(intact["id1"]) | set(intact["id2"])
    pair = next(b for _, b in breaks.iterrows() if b["id1"] not in bonded and b["id2"] not in bonded)
    lines = (run_dir / BREAKS).read_text().splitlines(keepends=True)

    fragment = damaged_copy(run_dir, tmp_path / "fragment")
    (fragment / BREAKS).write_text("".join(ln for k, ln in enumerate(lines) if k != _line_of(lines, pair)))
    log = (fragment / LOG).read_text()
    last = list(re.finditer(r"with (\d+) atoms", log))[-1]
    (fragment / LOG).write_text(log[: last.start()] + f"with {int(last.group(1)) - 2} atoms" + log[last.end() :])
    part, flagged = _summarise_flagged(fragment)
    assert part["complete"] is True and part["lost_spheres"] == row["lost_spheres"] + 2 and not flagged

    cut = damaged_copy(run_dir, tmp_path / "cut")
    (cut / BREAKS).write_text("".join(lines[: len(lines) // 2]))
    part, flagged = _summarise_flagged(cut)
    assert part["complete"] is False and flagged, "a cut break file went unnoticed"


def _summarise_flagged(run_dir: Path) -> tuple[dict, list]:
    """The result row of ``run_dir`` and the TruncatedOutput warnings summarising it raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        part = summarise(run_dir)
    return part, [w for w in caught if issubclass(w.category, TruncatedOutput)]


def _line_of(lines: list[str], record: pd.Series) -> int:
    """Index of the break-file line holding ``record`` (either atom order)."""
    ids = {int(record["id1"]), int(record["id2"])}
    return next(k for k, ln in enumerate(lines) if {int(w) for w in ln.split()[:2]} == ids)


@pytest.mark.lammps
def test_empty_break_file_reads_as_no_breaks(tmp_path):
    (tmp_path / BREAKS).write_text("")
    assert read_breaks(tmp_path / BREAKS).empty  # a run that broke nothing (yet)


@pytest.mark.lammps
def test_manifest_from_a_newer_crushgen_is_refused_before_anything_runs(small_crush, tmp_path):
    run_dir, _ = small_crush
    copy = damaged_copy(run_dir, tmp_path / "newer")
    manifest = json.loads((copy / MANIFEST).read_text())
    manifest["schema"] = 99
    (copy / MANIFEST).write_text(json.dumps(manifest))
    (copy / RESULT).unlink()
    log_before = (copy / LOG).stat().st_mtime_ns
    for reader in (read_manifest, summarise, run_lammps):
        with pytest.raises(ValueError, match="schema 99 was written by a newer crushgen"):
            reader(copy)
    assert (copy / LOG).stat().st_mtime_ns == log_before and not (copy / RESULT).exists()  # LAMMPS never started


@pytest.mark.lammps
def test_corrupt_manifest_is_a_clear_error(small_crush, tmp_path):
    run_dir, _ = small_crush
    copy = damaged_copy(run_dir, tmp_path / "corrupt")
    text = (copy / MANIFEST).read_text()
    (copy / MANIFEST).write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match="damaged manifest, not valid JSON"):
        summarise(copy)


@pytest.mark.lammps
def test_cli_run_on_a_newer_manifest_is_a_clean_error(small_crush, tmp_path):
    from typer.testing import CliRunner

    from crushgen.cli import app

    copy = damaged_copy(small_crush[0], tmp_path / "newer")
    manifest = json.loads((copy / MANIFEST).read_text())
    manifest["schema"] = 99
    (copy / MANIFEST).write_text(json.dumps(manifest))
    (copy / RESULT).unlink()
    result = CliRunner().invoke(app, ["run", str(copy)])
    assert result.exit_code == 2 and "newer crushgen" in result.output


@pytest.mark.lammps
def test_damaged_result_json_is_crushed_again_not_trusted(small_crush, tmp_path, engine):
    """A result.json cut in half (a copy that stopped) is redone, with a warning, not returned or crashed on."""
    run_dir, row = small_crush
    copy = damaged_copy(run_dir, tmp_path / "halfresult")
    text = (copy / RESULT).read_text()
    (copy / RESULT).write_text(text[: len(text) // 2])
    with pytest.warns(UserWarning, match="damaged result, not valid JSON.*running the crush again"):
        again = run_lammps(copy, engine)
    assert again["sigma"] == row["sigma"] and json.loads((copy / RESULT).read_text())["sigma"] == row["sigma"]


def _sweep_root_with_results(tmp_path: Path, table: pd.DataFrame) -> tuple[Path, SweepSpec]:
    spec = SweepSpec(sizes=["6-9"], grains=1, seed=3, overrides=["packing.spheres=100", "bonds.strength_scale=20"])
    root = tmp_path / "sweep"
    root.mkdir()
    (root / "sweep.json").write_text(json.dumps(asdict(spec), indent=2))
    table.to_parquet(root / RESULTS, index=False)
    return root, spec


def test_resume_on_results_without_digest_column_is_a_clear_error(tmp_path):
    root, spec = _sweep_root_with_results(tmp_path, pd.DataFrame({"sigma": [1e7], "size_class": ["6-9"]}))
    with pytest.raises(ValueError, match="digest"):
        run_sweep(root, spec, workers=1)


def test_resume_on_a_corrupt_results_table_is_a_clear_error(tmp_path):
    root, spec = _sweep_root_with_results(tmp_path, pd.DataFrame({"digest": ["x"], "sigma": [1e7]}))
    data = (root / RESULTS).read_bytes()
    (root / RESULTS).write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=re.escape(str(root / RESULTS))):
        run_sweep(root, spec, workers=1)
    # the report reading a results table with a missing column: tests/test_report.py::test_missing_column_is_a_value_error_naming_it


def test_results_table_read_while_being_replaced_is_always_whole(tmp_path):
    """read_parquet pins one inode; a plain read_parquet(path) on the same race fails (checked here too)."""
    def write_table(rows, path):
        Sweep(path.parent).write_results(rows)

    path, stop, done = tmp_path / RESULTS, threading.Event(), []

    def replace_forever():
        n = 1
        while not stop.is_set():
            write_table([{"digest": f"d{i}", "sigma": float(i), "note": "x" * 40} for i in range(n)], path)
            n += 1
        done.append(n)

    writer = threading.Thread(target=replace_forever, daemon=True)
    write_table([{"digest": "d0", "sigma": 0.0, "note": ""}], path)
    writer.start()
    snapshot_errors, plain_errors, reads = [], 0, 0
    deadline = time.monotonic() + 4
    while time.monotonic() < deadline:
        try:
            table = read_parquet(path)
            assert table["digest"].is_unique and table["sigma"].tolist() == sorted(table["sigma"])
            reads += 1
        except Exception as exc:  # noqa: BLE001 - any failed read is the finding
            snapshot_errors.append(repr(exc))
        try:
            pd.read_parquet(path)
        except Exception:  # noqa: BLE001 - the race this reader exists for
            plain_errors += 1
    stop.set()
    writer.join()
    assert reads > 50 and done and done[0] > 50, (reads, done)
    assert not snapshot_errors, snapshot_errors[:3]
    if plain_errors == 0:
        warnings.warn("the plain-path race did not show in 4 s; the snapshot check above still holds")


# ======================================================================== launcher faults


@pytest.fixture(scope="module")
def help_text(tmp_path_factory, engine) -> Path:
    """The real engine's ``-h`` output, so a fake engine passes find_engine's style check."""
    out = subprocess.run([str(engine.path), "-h"], capture_output=True, text=True, env=engine.environment(), timeout=60)
    path = tmp_path_factory.mktemp("help") / "lmp-help.txt"
    path.write_text(out.stdout)
    return path


def fake_engine(folder: Path, body: str, help_text: Path, engine: Engine | None = None) -> Engine:
    """A shell script standing for LAMMPS: prints the saved help for ``-h``, else runs ``body``."""
    script = folder / "fake-lmp"
    env_line = ""
    if engine is not None:
        env_line = "".join(f"export {k}={v}\n" for k, v in engine.env.items())
    script.write_text(f"#!/bin/sh\nif [ \"$1\" = \"-h\" ]; then cat '{help_text}'; exit 0; fi\n{env_line}{textwrap.dedent(body)}")
    script.chmod(0o755)
    return find_engine(script)  # validated like any explicit engine


def _gone(pid: int, within: float = 5.0) -> bool:
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.lammps
def test_hung_lammps_is_killed_by_the_stall_watchdog(tmp_path, help_text):
    """A LAMMPS that stops writing (here: a fake that sleeps) is killed after run.stall_timeout s, with the log's tail."""
    run_dir = render(tiny_config("run.stall_timeout=1.5"), tmp_path / "runs")
    fake = fake_engine(tmp_path, """
        echo "LAMMPS (fake engine that hangs after reading its input)" > log.lammps
        echo "Reading data file ..." >> log.lammps
        sleep 600 &
        echo $! > sleeper.pid
        wait
    """, help_text)
    start = time.monotonic()
    with pytest.raises(LammpsError, match=r"no output for 1.5 s") as info:
        run_lammps(run_dir, fake)  # stall_timeout from the manifest (run.stall_timeout)
    elapsed = time.monotonic() - start
    assert 1.5 <= elapsed < 8.0
    assert "Reading data file" in info.value.tail  # the log's tail is quoted
    assert _gone(int((run_dir / "sleeper.pid").read_text())), "the hung process group survived"
    assert not (run_dir / RESULT).exists()


@pytest.mark.lammps
def test_busy_silent_lammps_is_killed_by_the_stall_watchdog(tmp_path, engine):
    """A real LAMMPS spinning without output (an endless jump loop after the first chunk, as a deadlock would)."""
    run_dir = render(tiny_config(seed=22), tmp_path)
    deck = (run_dir / DECK).read_text()
    first_run = re.search(r"^run\s+\d+\s*$", deck, flags=re.M)
    (run_dir / DECK).write_text(deck[: first_run.end()] + "\necho none\nlabel spin\njump SELF spin\n" + deck[first_run.end():])
    RunDir(run_dir).accept_inputs()  # edited on purpose
    start = time.monotonic()
    with pytest.raises(LammpsError, match=r"no output for 2 s"):
        run_lammps(run_dir, engine, stall_timeout=2.0)
    assert time.monotonic() - start < 30
    assert read_platen_table(run_dir / PLATEN_TABLE).shape[0] > 0  # it had run, then went silent
    assert not any(p.info["cwd"] == str(run_dir) for p in psutil.process_iter(["cwd"]))
    assert not (run_dir / RESULT).exists()


@pytest.mark.lammps
def test_slow_but_writing_lammps_is_not_killed(tmp_path, help_text, engine):
    """Output keeps the watchdog quiet: 4 s of slow start-up (a line every 0.5 s) under a 2.5 s stall limit, then a real crush."""
    run_dir = render(tiny_config(seed=23), tmp_path / "runs")
    slow = fake_engine(tmp_path, f"""
        i=0
        while [ $i -lt 8 ]; do echo "starting $i" >> log.lammps; sleep 0.5; i=$((i+1)); done
        exec '{engine.path}' "$@"
    """, help_text, engine)
    row = run_lammps(run_dir, slow, stall_timeout=2.5)
    assert row["complete"] and row["wall_time"] > 4.0 and row["peak_force"] > 0


@pytest.mark.lammps
@pytest.mark.parametrize("damage", ["log without CRUSHGEN_DONE", "platen table cut mid-row"])
def test_exit_0_with_incomplete_output_is_an_error_not_a_result(small_crush, tmp_path, help_text, damage):
    """LAMMPS that ignored failed writes and exited 0 (a fake replaying a real run's damaged output)."""
    src, _ = small_crush
    saved = tmp_path / "saved"
    saved.mkdir()
    log, platen = (src / LOG).read_text(), (src / PLATEN_TABLE).read_text()
    if damage.startswith("log"):
        log = log[: log.index("CRUSHGEN_DONE") - 100]
    else:
        platen = cut_mid_line(platen, 0.7)
    (saved / LOG).write_text(log)
    (saved / PLATEN_TABLE).write_text(platen)
    shutil.copy(src / BREAKS, saved / BREAKS)
    run_dir = damaged_copy(src, tmp_path / "run")
    (run_dir / RESULT).unlink()
    fake = fake_engine(tmp_path, f"cp '{saved}'/* .\nexit 0\n", help_text)
    with pytest.raises(LammpsError, match="exited normally but its output is incomplete") as info:
        run_lammps(run_dir, fake)
    assert ("CRUSHGEN_DONE" if damage.startswith("log") else "incomplete or malformed row") in str(info.value)
    assert not (run_dir / RESULT).exists()


def test_stall_timeout_is_a_validated_run_setting():
    assert load_config().run.stall_timeout == 600.0
    assert load_config(overrides=['run.stall_timeout="10 min"']).run.stall_timeout == 600.0
    assert load_config(overrides=["run.stall_timeout=5"]).digest() == load_config().digest()  # not physics


@pytest.mark.lammps
def test_lammps_error_in_mid_run_is_reported_not_summarised(tmp_path, engine):
    """An ERROR after rows were written: LammpsError quoting it, no result.json; the partial tables remain readable."""
    run_dir = render(tiny_config(seed=24), tmp_path)
    deck = (run_dir / DECK).read_text()
    first_run = re.search(r"^run\s+\d+\s*$", deck, flags=re.M)
    (run_dir / DECK).write_text(deck[: first_run.end()] + '\nprint "${no_such_variable}"\n' + deck[first_run.end():])
    RunDir(run_dir).accept_inputs()  # edited on purpose
    with pytest.raises(LammpsError, match="ERROR.*no_such_variable") as info:
        run_lammps(run_dir, engine)
    assert "last lines of the log" in str(info.value)
    assert not (run_dir / RESULT).exists()
    assert len(read_platen_table(run_dir / PLATEN_TABLE)) > 0
    with pytest.warns(UserWarning, match="did not finish"):
        assert summarise(run_dir)["complete"] is False  # post-processing a log with an ERROR: partial, flagged


# ============================================================= full disk, unwritable output


def _drop_write_privileges() -> None:
    """In a child running as root: drop the capabilities that bypass file permissions (DAC), so 0555 means read-only."""
    if os.geteuid() != 0:
        return
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    for cap in (1, 2, 3):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, CAP_FOWNER
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "PR_CAPBSET_DROP")


RENDER_CHILD = """
import sys, resource
limit = int(sys.argv[2])
if limit:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
from crushgen.config import load_config
from crushgen.generator.deck import render
try:
    render(load_config(overrides={overrides!r}), sys.argv[1])
except OSError as exc:
    print("OSError", exc)
    sys.exit(3)
"""


def render_in_child(out: Path, limit: int = 0) -> subprocess.CompletedProcess:
    code = RENDER_CHILD.format(overrides=["seed=25", *TINY])
    return subprocess.run([sys.executable, "-c", code, str(out), str(limit)], capture_output=True, text=True,
                          timeout=120, preexec_fn=_drop_write_privileges)


@pytest.mark.parametrize("into", ["root", "subfolder"])
def test_render_into_read_only_directory_is_a_clear_error_leaving_nothing(tmp_path, into):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        out = ro if into == "root" else ro / "runs"
        proc = render_in_child(out)
        assert proc.returncode == 3, proc.stderr[-2000:]
        assert "Permission denied" in proc.stdout and str(ro) in proc.stdout
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


def test_cli_render_into_read_only_directory_is_a_clean_error(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        proc = subprocess.run([sys.executable, "-c", "from crushgen.cli import app; app()", "render", "--out", str(ro / "runs"),
                               *[x for o in TINY for x in ("--set", o)]], capture_output=True, text=True, timeout=120,
                              preexec_fn=_drop_write_privileges)
        assert proc.returncode == 2 and "error:" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-1500:]
    finally:
        ro.chmod(0o755)


@pytest.fixture(scope="module")
def render_at_file_size_limit(tmp_path_factory):
    out = tmp_path_factory.mktemp("efbig") / "runs"
    return out, render_in_child(out, limit=4096)  # the deck alone is larger


def test_render_hitting_the_file_size_limit_leaves_no_run_directory(render_at_file_size_limit):
    out, proc = render_at_file_size_limit
    assert proc.returncode == 3 and "File too large" in proc.stdout, proc.stderr[-2000:]
    assert [p for p in out.iterdir() if not p.name.startswith(".")] == []  # no (partial) run directory


def test_render_hitting_the_file_size_limit_leaves_no_temporary(render_at_file_size_limit):
    out, _ = render_at_file_size_limit
    assert list(out.iterdir()) == []


RUN_CHILD = """
import json, resource, sys, warnings
warnings.simplefilter("ignore")
limit = int(sys.argv[3])
if limit:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
from crushgen.runs.engine import find_engine
from crushgen.runs.launch import LammpsError, run_lammps
engine = find_engine()
print("FINISHED", json.dumps(run_lammps(sys.argv[2], engine)["sigma"]))  # already finished: read, not rerun
try:
    run_lammps(sys.argv[1], engine)
    print("RESULT")
except LammpsError as exc:
    print("LAMMPSERROR", exc)
except OSError as exc:
    print("OSERROR", exc)
"""


@pytest.mark.lammps
def test_run_beyond_the_file_size_limit_is_an_error_and_spares_finished_results(small_crush, tmp_path, engine):
    """RLIMIT_FSIZE (set in a child process) stands for a quota: LAMMPS's dump outgrows it and SIGXFSZ kills it.

    The limit is 5 MB because MPICH itself needs a 4.1 MB shared-memory file to start; the dump of
    atoms every 0.1 µm of travel outgrows that within the crush.
    """
    done = damaged_copy(small_crush[0], tmp_path / "runs" / "finished")
    before = (done / RESULT).read_bytes()
    run_dir = render(tiny_config("loading.dump_interval=1e-7", seed=26), tmp_path / "runs")
    proc = subprocess.run([sys.executable, "-c", RUN_CHILD, str(run_dir), str(done), str(5 * 2**20)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"FINISHED {json.dumps(small_crush[1]['sigma'])}" in proc.stdout
    assert "LAMMPSERROR LAMMPS was killed by signal 25" in proc.stdout, proc.stdout[-2000:]  # SIGXFSZ
    assert not (run_dir / RESULT).exists()
    assert (done / RESULT).read_bytes() == before  # the finished result is intact


def _tmpfs_bytes(*folders: Path, free: int) -> int:
    pages = sum(-(-p.stat().st_size // 4096) for f in folders for p in f.rglob("*") if p.is_file())
    return (pages + len(folders) + 8) * 4096 + free


@pytest.mark.lammps
def test_run_on_a_full_disk_is_an_error_not_a_result(small_crush, tmp_path, engine):
    """A real ENOSPC: the run directory on a tmpfs (private mount namespace) with room for ~32 KB of output.

    A tiny crush writes about 130 KB; at 100 KB of room a crush at time-step factor 0.2 still fitted.

    LAMMPS ignores its failed writes and exits 0; crushgen sees the log without CRUSHGEN_DONE and
    raises instead of summarising the truncated tables.  The finished run on the same disk is intact.
    """
    if not shutil.which("unshare"):
        pytest.skip("needs unshare(1)")
    done = damaged_copy(small_crush[0], tmp_path / "finished")
    run_dir = render(tiny_config(seed=27), tmp_path / "runs")
    disk, after = tmp_path / "disk", tmp_path / "after"
    disk.mkdir()
    size = _tmpfs_bytes(done, run_dir, free=32 * 1024)
    child = tmp_path / "child.py"
    child.write_text(RUN_CHILD)
    script = (
        f"mount -t tmpfs -o size={size} crushgen-full '{disk}' || exit 77\n"
        f"cp -r '{done}' '{disk}/finished' && cp -r '{run_dir}' '{disk}/run' || exit 78\n"
        f"'{sys.executable}' '{child}' '{disk}/run' '{disk}/finished' 0\n"
        f"df -k '{disk}' | tail -1\n"
        f"cp -r '{disk}' '{after}'\n"
    )
    proc = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=600)
    if proc.returncode in (77, 1) and not after.exists():
        pytest.skip(f"cannot mount a private tmpfs here: {proc.stderr.strip()[-300:]}")
    assert proc.returncode == 0 and after.exists(), proc.stderr[-2000:]
    assert f"FINISHED {json.dumps(small_crush[1]['sigma'])}" in proc.stdout
    # LAMMPS either notices a failed write and aborts (MPI_Abort, exit 1) or ignores it and exits 0
    assert "LAMMPSERROR" in proc.stdout, proc.stdout[-2000:]
    assert "output is incomplete" in proc.stdout or "LAMMPS exited with code" in proc.stdout
    assert "disk full?" in proc.stdout
    assert not (after / "run" / RESULT).exists()
    assert (after / "finished" / RESULT).read_bytes() == (done / RESULT).read_bytes()
    assert (after / "run" / PLATEN_TABLE).stat().st_size > 0  # LAMMPS did write, until the disk was full


# ========================================================================== kill -9 of sweeps


def _sweep_command(root: Path) -> list[str]:
    sets = [x for o in ("packing.spheres=100", "bonds.strength_scale=20") for x in ("--set", o)]
    return [sys.executable, "-c", "from crushgen.cli import app; app()", "sweep", "--sizes", "6-9,9-12", "--grains", "2",
            "--seed", "5", "--out", str(root), "--workers", "1", *sets]


def _finished(root: Path) -> dict[str, int]:
    """digest -> mtime of result.json of every finished run directory (a rerun would change it)."""
    out = {}
    for path in (root / "runs").glob("*/result.json") if (root / "runs").exists() else ():
        out[json.loads(path.read_text())["digest"]] = path.stat().st_mtime_ns
    return out


def _table_digests(root: Path) -> list[str]:
    path = root / RESULTS
    return read_parquet(path)["digest"].tolist() if path.exists() else []


class TablePoller(threading.Thread):
    """Reads the results table every 50 ms while a sweep runs; every read must succeed (or find no file yet)."""

    def __init__(self, path: Path):
        super().__init__(daemon=True)
        self.path, self.stop, self.reads, self.errors = path, threading.Event(), 0, []

    def run(self) -> None:
        while not self.stop.is_set():
            if self.path.exists():
                try:
                    table = read_parquet(self.path)
                    assert table["digest"].is_unique
                    self.reads += 1
                except FileNotFoundError:
                    pass
                except Exception as exc:  # noqa: BLE001 - any failed read is the finding
                    self.errors.append(f"{type(exc).__name__}: {exc}")
            time.sleep(0.05)


def _session_members(sid: int) -> list[int]:
    members = []
    for p in psutil.process_iter(["pid"]):
        try:
            if os.getsid(p.pid) == sid:
                members.append(p.pid)
        except OSError:
            pass
    return members


def _lammps_in(root: Path) -> list[int]:
    out = []
    for p in psutil.process_iter(["pid", "cwd"]):
        if p.info["cwd"] and p.info["cwd"].startswith(str(root)):
            out.append(p.pid)
    return out


KILLS = 10  # sweeps killed; a seed whose sweep finishes before its delay does not count, the next seed is drawn


@pytest.mark.lammps
def test_sweep_killed_at_random_moments_loses_and_duplicates_nothing(tmp_path):
    """Ten real sweep processes (driver, Dask worker, LAMMPS) killed -9 at random delays, each then resumed.

    Seed 1, 2, ... draws its delay from random.Random(seed) until ten sweeps were killed (a sweep
    that finishes first does not count).  A sweep directory is reused until it is complete, so kills
    land in every phase (start-up, cluster start, render, LAMMPS, between LAMMPS and the table write).
    After every kill: no process of the sweep survives, the table has no duplicate digest, and every
    crush finished before the kill is still there at the end, never crushed again.  The table is
    read every 50 ms throughout.
    """
    figures, rounds, root, started, seed = [], [], None, time.monotonic(), 0
    while sum(f["killed"] for f in figures) < KILLS:
        seed += 1
        assert seed <= 3 * KILLS, "the sweeps keep finishing before they can be killed"
        if root is None or len(_table_digests(root)) == 4:
            root = tmp_path / f"round{len(rounds) + 1}"
            rounds.append(root)
        delay = random.Random(seed).uniform(0.5, 15.0)
        poller = TablePoller(root / RESULTS)
        poller.start()
        err_log = open(tmp_path / f"sweep-{seed}.err", "w+")  # a file, not a pipe nobody drains
        proc = subprocess.Popen(_sweep_command(root), stdout=subprocess.DEVNULL, stderr=err_log, start_new_session=True)
        try:
            proc.wait(timeout=delay)
            killed = False
        except subprocess.TimeoutExpired:
            lammps_running = bool(_lammps_in(root))
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            killed = True
        poller.stop.set()
        poller.join()
        if not killed:
            err_log.seek(0)
            assert proc.returncode == 0, err_log.read()[-3000:]
            lammps_running = False
        err_log.close()
        # nothing of the killed sweep lives on: its session (driver, nanny, worker) and LAMMPS (own session, PDEATHSIG)
        deadline = time.monotonic() + 10
        while (_session_members(proc.pid) or _lammps_in(root)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _session_members(proc.pid) and not _lammps_in(root), "orphans after kill -9"
        assert not poller.errors, poller.errors[:3]
        table = _table_digests(root)
        assert len(table) == len(set(table)), "duplicate rows"
        figures.append({"seed": seed, "delay_s": round(delay, 2), "killed": killed, "round": root.name,
                        "rows_in_table": len(table), "finished_runs": len(_finished(root)),
                        "lammps_running_at_kill": lammps_running, "reads": poller.reads,
                        "finished": _finished(root), "table": set(table)})

    # resume every sweep directory to the end
    for root in rounds:
        done = subprocess.run(_sweep_command(root), capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
    lost = rerun = 0
    for f in figures:
        root = tmp_path / f["round"]
        final_table, final_runs = set(_table_digests(root)), _finished(root)
        lost += len((set(f["finished"]) | f["table"]) - final_table)
        rerun += sum(final_runs.get(d) != m for d, m in f["finished"].items())
    for root in rounds:
        table = _table_digests(root)
        assert len(table) == 4 and len(set(table)) == 4, f"{root.name}: {len(table)} rows"
    print("\nkill -9 of sweeps (seed, delay, killed, rows in table, finished runs, LAMMPS running, table reads):")
    for f in figures:
        print(f"  seed {f['seed']:2d}  {f['delay_s']:5.2f} s  killed={f['killed']!s:5}  {f['round']}  rows {f['rows_in_table']}"
              f"  runs {f['finished_runs']}  lammps={f['lammps_running_at_kill']!s:5}  reads {f['reads']}")
    print(f"  rows lost {lost}, crushes rerun {rerun}, total {time.monotonic() - started:.0f} s")
    assert lost == 0 and rerun == 0

    # the table is a cache of the run directories: removed, it is rebuilt without crushing again
    root = rounds[0]
    before, finished = sorted(_table_digests(root)), _finished(root)
    (root / RESULTS).unlink()
    again = subprocess.run(_sweep_command(root), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert sorted(_table_digests(root)) == before and _finished(root) == finished


# ======================================================================================== Dask


def _listening(pids: set[int]) -> set[tuple[int, str, int]]:
    out = set()
    for pid in pids:
        try:
            for c in psutil.Process(pid).net_connections(kind="inet"):
                if c.status == psutil.CONN_LISTEN:
                    out.add((pid, c.laddr.ip, c.laddr.port))
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.mark.lammps
def test_local_cluster_listens_on_loopback_only():
    """Scheduler, its HTTP server (dashboard), nanny and worker: every listening socket is on 127.0.0.1."""
    me = psutil.Process()
    before = _listening({me.pid, *(c.pid for c in me.children(recursive=True))})
    client = make_client(1)
    try:
        assert client.scheduler.address.startswith("tcp://127.0.0.1:")
        assert urlparse(client.dashboard_link).hostname == "127.0.0.1"
        http = client.cluster.scheduler.http_server
        assert {s.getsockname()[0] for s in http._sockets.values()} == {"127.0.0.1"}
        workers = client.scheduler_info()["workers"]
        assert workers and all(w.startswith("tcp://127.0.0.1:") for w in workers)
        new = _listening({me.pid, *(c.pid for c in me.children(recursive=True))}) - before
        assert new and {ip for _, ip, _ in new} <= {"127.0.0.1", "::1"}, new
        assert any(port == urlparse(client.dashboard_link).port for _, _, port in new)
    finally:
        client.close()
        client.cluster.close()
