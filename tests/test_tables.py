"""Parsers survive halted and truncated runs and never return a silently wrong number."""

import shutil

import numpy as np
import pytest

from crushgen.store import LOG, PLATEN_TABLE
from crushgen.postproc.crush import summarise
from crushgen.postproc.tables import TruncatedOutput, read_breaks, read_log_thermo, read_platen_table

pytestmark = pytest.mark.lammps


def test_truncated_platen_table_keeps_complete_rows(small_crush, tmp_path):
    run_dir, _ = small_crush
    text = (run_dir / PLATEN_TABLE).read_text()
    cut = tmp_path / "platen.txt"
    cut.write_text(text[: len(text) // 2 - 7])  # stops mid-row
    full = read_platen_table(run_dir / PLATEN_TABLE)
    with pytest.warns(TruncatedOutput):
        part = read_platen_table(cut)
    assert 0 < len(part) < len(full)
    np.testing.assert_array_equal(part.F_top.to_numpy(), full.F_top.to_numpy()[: len(part)])


def test_halted_run_is_summarised_with_a_warning(small_crush, tmp_path):
    run_dir, row = small_crush
    copy = tmp_path / "halted"
    shutil.copytree(run_dir, copy)
    log = (copy / LOG).read_text()
    (copy / LOG).write_text(log[: log.index("CRUSHGEN_DONE") - 200])
    with pytest.warns(UserWarning, match="did not finish"):
        part = summarise(copy)
    assert part["complete"] is False
    assert part["peak_force"] == row["peak_force"]


def test_log_thermo_blocks(small_crush):
    run_dir, _ = small_crush
    blocks = read_log_thermo(run_dir / LOG)
    assert len(blocks) > 3
    assert list(blocks[0].columns)[:3] == ["Step", "Time", "v_gap"]
    steps = np.concatenate([b.Step.to_numpy() for b in blocks])
    assert (np.diff(steps) >= 0).all()


def test_empty_and_foreign_files(tmp_path):
    empty = tmp_path / "breaks.txt"
    empty.write_text("")
    assert read_breaks(empty).empty
    foreign = tmp_path / "platen.txt"
    foreign.write_text("a b c\n1 2 3\n")
    with pytest.raises(ValueError, match="not a crushgen platen table"):
        read_platen_table(foreign)
    with pytest.raises(FileNotFoundError):
        read_platen_table(tmp_path / "none.txt")
