"""The storage floor: run directories and sweeps cannot lose, mix or mislabel data.

Each test reproduces one way the tables or a run directory used to go wrong (a cut table read as
complete, a grain twice, an edited definition, a foreign table, damaged JSON, a tampered deck)
and checks the refusal or the redo that replaces it.
"""

from __future__ import annotations

import json
import shutil
import warnings
from dataclasses import asdict
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from crushgen.cli import app
from crushgen.config import ConfigError, load_config
from crushgen.errors import DataError
from crushgen.generator.deck import render, run_dir_name
from crushgen.postproc.crush import summarise
from crushgen.postproc.tables import TruncatedOutput
from crushgen.runs.launch import run_lammps
from crushgen.runs.sweep import SweepSpec, run_sweep
from crushgen.store import (DATA, DECK, MANIFEST, MANIFEST_KEYS, PLATEN_TABLE, RESULT, RESULTS, SPEC, SUMMARY_VERSION, RunDir,
                            Sweep, read_parquet)

from .data import CAMPAIGNS

#: a tiny strong grain (a few seconds of LAMMPS)
TINY = ["packing.spheres=100", "bonds.strength_scale=20"]


def copy_run(small_crush, tmp_path: Path) -> Path:
    run_dir = tmp_path / Path(small_crush[0]).name
    shutil.copytree(small_crush[0], run_dir)
    return run_dir


def as_version_1(run_dir: Path) -> None:
    """The result as an older crushgen wrote it (moving platen's force, no summary_version)."""
    path = run_dir / RESULT
    row = json.loads(path.read_text())
    row.pop("summary_version")
    row["peak_force"] = row.pop("peak_force_top")
    path.write_text(json.dumps(row))


def cut(path: Path, fraction: float) -> None:
    text = path.read_text()
    path.write_text(text[: int(len(text) * fraction)])  # mid-row: no final newline


# ----------------------------------------------------------- 1. a cut platen table


@pytest.mark.lammps
def test_a_cut_platen_table_is_never_a_complete_result(small_crush, tmp_path):
    run_dir = copy_run(small_crush, tmp_path)
    cut(run_dir / PLATEN_TABLE, 0.25)
    with pytest.warns(TruncatedOutput):
        row = summarise(run_dir)
    assert row["complete"] is False
    # an old result whose table is now cut: re-summarising would give a wrong sigma, so it is refused
    as_version_1(run_dir)
    before = (run_dir / RESULT).read_text()
    res = CliRunner().invoke(app, ["run", str(run_dir)])
    assert res.exit_code == 2 and "cannot be re-summarised" in res.output and "Traceback" not in res.output, res.output
    assert (run_dir / RESULT).read_text() == before
    with pytest.raises(DataError, match="outputs are incomplete"):
        RunDir(run_dir).upgrade(summarise)
    # and a result that is not complete is never stored
    with pytest.raises(DataError, match="incomplete summary"):
        RunDir(run_dir).write_result(row)


@pytest.mark.lammps
def test_a_sweep_does_not_resume_onto_a_cut_table(tmp_path):
    spec = SweepSpec(sizes=["6-9"], grains=1, seed=5, overrides=TINY)
    root = tmp_path / "sweep"
    table = run_sweep(root, spec, workers=1)
    good_sigma = float(table["sigma"].iloc[0])
    run_dir = next((root / "runs").iterdir())
    as_version_1(run_dir)
    old = read_parquet(root / RESULTS)
    old = old.drop(columns=["summary_version"])
    old.to_parquet(root / RESULTS, index=False)
    cut(run_dir / PLATEN_TABLE, 0.25)
    with pytest.raises(DataError, match="cannot be re-summarised"):
        run_sweep(root, spec, workers=1)
    assert "summary_version" not in read_parquet(root / RESULTS)  # the table is as it was
    assert good_sigma > 1e6


# ------------------------------------------------------------ 2. a grain twice


def test_a_repeated_class_is_refused_before_anything_is_written(tmp_path):
    out = tmp_path / "sweep"
    res = CliRunner().invoke(app, ["sweep", "--sizes", "6-9,6-9", "--grains", "1", "--out", str(out)])
    assert res.exit_code == 2 and "6-9 given more than once" in res.output, res.output
    assert not out.exists()


def test_grains_sharing_one_configuration_are_refused(tmp_path):
    """--set seed=N overrides every grain's seed: two LAMMPS would share one run directory."""
    spec = SweepSpec(sizes=["6-9"], grains=2, seed=1, overrides=[*TINY, "seed=5"])
    with pytest.raises(ConfigError, match="1 grain.*repeat another's configuration"):
        run_sweep(tmp_path / "sweep", spec, workers=1)
    assert not (tmp_path / "sweep").exists()


# --------------------------------------------------- 3. a changed definition


def test_an_edited_configuration_file_is_another_definition(tmp_path):
    config = tmp_path / "basalt.toml"
    config.write_text("[bonds]\nstrength_scale = 14.542\n")
    spec = SweepSpec.with_profile(None, config_file=config, sizes=["6-9"], grains=1, overrides=TINY[:1])
    assert spec.config == {"bonds": {"strength_scale": 14.542}}  # the content, not only the path
    root = tmp_path / "sweep"
    Sweep(root).write_spec(asdict(spec))
    config.write_text("[bonds]\nstrength_scale = 30\n")
    edited = SweepSpec.with_profile(None, config_file=config, sizes=["6-9"], grains=1, overrides=TINY[:1])
    with pytest.raises(ConfigError, match="another definition .*differs in config"):
        run_sweep(root, edited, workers=1)
    # the recorded content is what the grains are made of, whatever the file says now
    assert spec.base_config().bonds.strength_scale == 14.542


def test_rows_of_another_definition_are_refused_even_by_an_older_sweep_json(tmp_path):
    """A sweep.json written before it recorded the file's content: the rows' digests still tell."""
    config = tmp_path / "basalt.toml"
    config.write_text("[bonds]\nstrength_scale = 14.542\n")
    spec = SweepSpec.with_profile(None, config_file=config, sizes=["6-9"], grains=1, overrides=TINY[:1])
    root = tmp_path / "sweep"
    legacy = {k: v for k, v in asdict(spec).items() if k != "config"}
    Sweep(root).write_spec(legacy)
    _fake_rows(root, [cfg for _, _, cfg in spec.configs()])
    config.write_text("[bonds]\nstrength_scale = 30\n")
    with pytest.raises(DataError, match="1 of 1 rows are not grains of this sweep's definition"):
        run_sweep(root, SweepSpec.from_dict(json.loads((root / SPEC).read_text())), workers=1)


def _fake_rows(root: Path, configs, runs_too: bool = True, recorded_in: Path | None = None) -> None:
    """A results table of ``configs`` with their run directories (as folders) in ``root/runs``; the rows
    record them in ``recorded_in`` (default: the same ``root/runs``)."""
    rows = []
    for cfg in configs:
        run = (recorded_in or root / "runs") / run_dir_name(cfg)
        if runs_too:
            (root / "runs" / run_dir_name(cfg)).mkdir(parents=True, exist_ok=True)
        rows.append({"digest": cfg.digest(), "run_dir": str(run), "size_class": cfg.grain.size_class.value,
                     "summary_version": SUMMARY_VERSION, "sigma": 2e7, "grain_index": 0})
    Sweep(root).write_results(rows)


# --------------------------------------------------------- 4. a foreign table


def test_a_foreign_results_table_is_refused(tmp_path):
    spec = SweepSpec(sizes=["6-9"], grains=3, seed=1, overrides=TINY)
    other = SweepSpec(sizes=["6-9"], grains=5, seed=2, overrides=TINY)
    root = tmp_path / "sweep"
    Sweep(root).write_spec(asdict(spec))
    _fake_rows(root, [cfg for _, _, cfg in other.configs()])
    with pytest.raises(DataError, match="5 of 5 rows are not grains of this sweep's definition"):
        run_sweep(root, spec, workers=1)
    # the same grains, but their run directories are another sweep's, still on disk: refused too
    shutil.rmtree(root)
    Sweep(root).write_spec(asdict(spec))
    other_runs = tmp_path / "other" / "runs"
    for cfg in [cfg for _, _, cfg in spec.configs()]:
        (other_runs / run_dir_name(cfg)).mkdir(parents=True)
    _fake_rows(root, [cfg for _, _, cfg in spec.configs()], runs_too=False, recorded_in=other_runs)
    with pytest.raises(DataError, match="3 row.*not in .*runs.*still there.*copy its run directories too"):
        run_sweep(root, spec, workers=1)
    # a committed table cloned to another machine: recorded elsewhere, gone from everywhere; it stands
    shutil.rmtree(other_runs)
    table = run_sweep(root, spec, workers=1)  # nothing left to crush
    assert len(table) == 3 and (table["sigma"] == 2e7).all()
    assert not any((root / "runs").iterdir())
    # this sweep's own rows whose run directories were deleted to save space: their results stand
    shutil.rmtree(root)
    Sweep(root).write_spec(asdict(spec))
    _fake_rows(root, [cfg for _, _, cfg in spec.configs()], runs_too=False)
    table = run_sweep(root, spec, workers=1)  # nothing left to crush
    assert len(table) == 3 and (table["sigma"] == 2e7).all()
    # and a grain twice
    shutil.rmtree(root)
    Sweep(root).write_spec(asdict(spec))
    cfgs = [cfg for _, _, cfg in spec.configs()]
    _fake_rows(root, [cfgs[0], cfgs[0]])
    with pytest.raises(DataError, match="1 grain.*several rows"):
        run_sweep(root, spec, workers=1)


# ------------------------------------------------- 5. damaged but valid JSON

DAMAGED_RESULTS = ["[]", "null", '"x"', f'{{"summary_version": {SUMMARY_VERSION}, "sigma": 1}}', '{"summary_version": "2"}']


@pytest.mark.parametrize("text", DAMAGED_RESULTS)
def test_a_damaged_result_is_refused_by_readers_naming_the_file(small_crush, tmp_path, text):
    run_dir = copy_run(small_crush, tmp_path)
    (run_dir / RESULT).write_text(text)
    with pytest.raises(DataError, match=f"{RESULT}: damaged result"):
        RunDir(run_dir).result()


@pytest.mark.lammps
def test_a_damaged_result_is_redone_by_a_run_and_by_a_sweep(tmp_path):
    spec = SweepSpec(sizes=["6-9"], grains=2, seed=8, overrides=TINY)
    root = tmp_path / "sweep"
    first = run_sweep(root, spec, workers=1)
    runs = sorted((root / "runs").iterdir())
    (root / RESULTS).unlink()  # as if the sweep was killed before writing its table
    (runs[0] / RESULT).write_text("[]")
    (runs[1] / RESULT).write_text(f'{{"summary_version": {SUMMARY_VERSION}, "sigma": 1}}')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = run_sweep(root, spec, workers=1)
    assert sorted(again["sigma"]) == pytest.approx(sorted(first["sigma"]), rel=1e-12)  # the same crushes, redone
    for run in runs:
        assert RunDir(run).result()["complete"] is True
    # a single run directory: crushgen run redoes it too
    (runs[0] / RESULT).write_text("null")
    with pytest.warns(UserWarning, match="damaged result.*running the crush again"):
        row = run_lammps(runs[0])
    assert row["sigma"] == pytest.approx(first.set_index("run_dir").loc[str(runs[0]), "sigma"], rel=1e-12)


@pytest.mark.parametrize("text", ["[]", "null", "7", '{"schema": 2}', b"\x89PNG\r\n\x1a\n\x00\xff"])
def test_a_damaged_manifest_is_an_error_line_naming_the_file(small_crush, tmp_path, text):
    run_dir = copy_run(small_crush, tmp_path)
    path = run_dir / MANIFEST
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    for command in (["run", str(run_dir)], ["export", str(run_dir)], ["inspect", str(run_dir)]):
        res = CliRunner().invoke(app, command)
        assert res.exit_code == 2, (command, res.output)
        assert str(path) in res.output and "Traceback" not in res.output, (command, res.output)
    with pytest.raises(DataError, match=str(path)):
        RunDir(run_dir).manifest(*MANIFEST_KEYS)


# ------------------------------------------------------------ 6. a tampered deck


@pytest.mark.parametrize("name", [DECK, DATA])
def test_a_changed_deck_or_data_file_is_refused_before_lammps_starts(tmp_path, name):
    cfg = load_config(overrides=['grain.size_class="6-9"', *TINY, "seed=3"])
    run_dir = render(cfg, tmp_path / "runs")
    witness = tmp_path / "shell-ran"
    with open(run_dir / name, "a") as fh:
        fh.write(f"\nshell touch {witness}\n")
    with pytest.raises(DataError, match=f"{name}: changed since it was rendered"):
        run_lammps(run_dir)
    with pytest.raises(DataError, match=f"{name}: changed since it was rendered"):
        render(cfg, tmp_path / "runs")  # not reused as it is, not silently rewritten
    res = CliRunner().invoke(app, ["crush", "--size", "6-9", "--seed", "3", "--out", str(tmp_path / "runs"),
                                   *sum((["--set", s] for s in TINY), [])])
    assert res.exit_code == 2 and "changed since it was rendered" in res.output, res.output
    assert not witness.exists()
    assert not (run_dir / "log.lammps").exists()


def test_a_run_directory_without_digests_is_refused_before_lammps_starts(tmp_path):
    cfg = load_config(overrides=['grain.size_class="6-9"', *TINY, "seed=3"])
    run_dir = render(cfg, tmp_path / "runs")
    manifest = json.loads((run_dir / MANIFEST).read_text())
    manifest.pop("files")
    manifest["schema"] = 1
    (run_dir / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(DataError, match="records no digests"):
        run_lammps(run_dir)
    # render() makes such a directory anew (it holds no finished crush), with digests
    assert RunDir(render(cfg, tmp_path / "runs")).has_digests()


def test_readers_do_not_write(small_crush, tmp_path):
    """Reading a run directory or a sweep changes no file, whatever its state."""
    run_dir = copy_run(small_crush, tmp_path)
    as_version_1(run_dir)
    Sweep(tmp_path / "sweep").write_results([{"digest": "x", "run_dir": str(run_dir), "size_class": "6-9"}])
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert RunDir(run_dir).stored_result()["peak_force"] > 0
    with pytest.raises(DataError, match="older crushgen.*crushgen upgrade"):
        RunDir(run_dir).result()
    assert Sweep(tmp_path / "sweep").run_dir(str(run_dir)).path == run_dir
    assert len(Sweep(tmp_path / "sweep").results()) == 1
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


def test_a_table_without_its_key_columns_is_refused_naming_it(tmp_path):
    root = tmp_path / "sweep"
    root.mkdir()
    pd.DataFrame({"digest": ["a"], "sigma": [1.0]}).to_parquet(root / RESULTS)
    with pytest.raises(DataError, match=r"results.parquet: no column 'run_dir', 'size_class'"):
        Sweep(root).results()


def test_the_deck_prints_the_store_s_end_of_run_sentinel(tmp_path):
    """The template's last line and the store's DONE are one string: a finished run is recognised."""
    from crushgen.store import DONE

    cfg = load_config(overrides=['grain.size_class="6-9"', *TINY, "seed=3"])
    deck = (render(cfg, tmp_path) / DECK).read_text()
    last_print = [line for line in deck.splitlines() if line.startswith("print")][-1]
    assert f'"{DONE} ' in last_print


def test_a_result_of_another_configuration_is_not_this_run_s(small_crush, tmp_path):
    run_dir = copy_run(small_crush, tmp_path)
    row = json.loads((run_dir / RESULT).read_text())
    row["digest"] = "0" * 16
    (run_dir / RESULT).write_text(json.dumps(row))
    with pytest.raises(DataError, match="damaged result: digest '0{16}' is not the run's"):
        RunDir(run_dir).result()


def test_a_moved_sweep_finds_its_own_run_directories_first(tmp_path):
    elsewhere, root = tmp_path / "old" / "runs" / "crush-x", tmp_path / "moved"
    elsewhere.mkdir(parents=True)
    (root / "runs" / "crush-x").mkdir(parents=True)
    assert Sweep(root).run_dir(str(elsewhere)).path == root / "runs" / "crush-x"
    shutil.rmtree(root / "runs" / "crush-x")
    assert Sweep(root).run_dir(str(elsewhere)).path == elsewhere  # as recorded, when it has no copy
    assert Sweep(root).run_dir("/no/such/crush-y") is None


@pytest.mark.lammps
def test_a_lammps_failure_is_exit_code_3_with_the_log(tmp_path):
    cfg = load_config(overrides=['grain.size_class="6-9"', *TINY, "seed=4"])
    run_dir = render(cfg, tmp_path / "runs")
    deck = (run_dir / DECK).read_text().replace("pair_style      granular", "pair_style      no_such_style")
    (run_dir / DECK).write_text(deck)
    RunDir(run_dir).accept_inputs()  # edited on purpose
    res = CliRunner().invoke(app, ["run", str(run_dir)])
    assert res.exit_code == 3 and "error: LAMMPS exited" in res.output and "no_such_style" in res.output, res.output
    assert "last lines of the log" in res.output and "Traceback" not in res.output


def test_an_older_result_is_upgraded_to_the_porosity_after_the_shrink(small_crush, tmp_path):
    """A run made before porosity meant the grain's after the shrink: the upgrade computes it from
    the run's own sphere table and keeps the packing's value under packing_porosity."""
    run_dir = copy_run(small_crush, tmp_path)
    manifest = json.loads((run_dir / MANIFEST).read_text())
    grain = manifest["grain"]
    after, packed = grain["porosity"], grain.pop("packing_porosity")
    grain["porosity"] = packed  # what an older crushgen wrote
    (run_dir / MANIFEST).write_text(json.dumps(manifest))
    RunDir(run_dir).accept_inputs()
    row = json.loads((run_dir / RESULT).read_text())
    row.update(summary_version=2, porosity=packed)
    for key in ("packing_porosity", "bond_gap_mean"):
        row.pop(key)
    (run_dir / RESULT).write_text(json.dumps(row))
    with pytest.raises(DataError, match="summary version 2"):
        RunDir(run_dir).result()
    new = RunDir(run_dir).upgrade(summarise)
    assert new["summary_version"] == SUMMARY_VERSION
    assert new["porosity"] == pytest.approx(after, rel=1e-7) and new["packing_porosity"] == packed
    assert new["sigma"] == row["sigma"] and new["wall_time"] == row["wall_time"]


def test_an_archive_copies_each_directorys_tables_before_its_run_directories():
    """What makes a snapshot of a running sweep consistent: its table is read before any run's result
    (a row is written after its result, so every row copied has its result copied too)."""
    from crushgen.store.archive import copy_order

    paths = ["runs/b/result.json", "sweep.json", "results.parquet", "runs/a/crushgen.json",
             "campaigns/c1/runs/x/result.json", "campaigns/c1/results.parquet", "calibration.json"]
    order = [str(p) for p in sorted(map(Path, paths), key=copy_order)]
    assert order.index("results.parquet") < order.index("runs/a/crushgen.json")
    assert order.index("campaigns/c1/results.parquet") < order.index("campaigns/c1/runs/x/result.json")
    assert order[:3] == ["calibration.json", "results.parquet", "sweep.json"]


# ------------------------------------------------------------------ a packed campaign, as shipped

PACKED = CAMPAIGNS / "campaign-2500-912-seed2-reference"


def test_a_shipped_packed_campaign_is_read_reported_diagnosed_and_resumed_from_its_tables(tmp_path):
    """A campaign converted to a light copy (35 crushes of 9-12 mm at 2,500 spheres, one runs table):
    every row's run is found in the runs table with the row's own result, the failure modes come from
    the records, the report and the gap map are written from it, and a sweep resumed on it with its
    own definition crushes nothing (no run directory appears)."""
    from crushgen.analysis.report import write_report
    from crushgen.analysis.sweep_stats import classify_modes, load_sweep
    from crushgen.analysis.strength_data import from_sweep
    from crushgen.store import RUNS_TABLE, PackedRun, Sweep

    campaign = tmp_path / "campaign"
    shutil.copytree(PACKED, campaign)
    assert sorted(p.name for p in campaign.iterdir()) == ["results.parquet", RUNS_TABLE, "sweep.json"]
    sweep = Sweep(campaign)
    table = sweep.results()
    assert len(table) == 35 and set(table["size_class"]) == {"9-12"}
    for row in table.to_dict("records"):
        run = sweep.run_dir(row["run_dir"])
        assert isinstance(run, PackedRun)
        result = run.result()
        assert result["digest"] == row["digest"] == run.manifest()["digest"]
        assert result["sigma"] == row["sigma"] and 2400 <= result["spheres"] <= 2500
    modes = classify_modes(load_sweep(campaign))
    assert modes["mode"].isin(["I", "II", "III"]).all() and set(modes["mode_source"]) == {"record"}
    assert from_sweep(campaign, modes=True).grains["mode"].tolist() == modes["mode"].tolist()
    index = write_report(campaign, tmp_path / "report", n_boot=200)
    text = index.with_name("report.md").read_text()
    assert "9-12" in text and "35 / 35" in text  # every row's run found
    out = CliRunner().invoke(app, ["diagnose", "gap", str(campaign), "qiu2023", "--sizes", "9-12",
                                   "--out", str(tmp_path / "gap"), "--boot", "200"])
    assert out.exit_code == 0, out.output
    assert (tmp_path / "gap" / "gap.csv").is_file()
    spec = SweepSpec.from_dict(json.loads((campaign / "sweep.json").read_text()))
    again = run_sweep(campaign, spec, workers=1)
    assert not any((campaign / "runs").iterdir())  # nothing crushed again
    pd.testing.assert_frame_equal(Sweep(campaign).results(), table)
