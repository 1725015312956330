"""Real LAMMPS crushes of a small grain: the physics the pipeline must show."""

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from crushgen.generator.deck import render
from crushgen.store import BREAKS, DECK, LOAD_CELL, PLATEN_TABLE, RESULT, RunDir
from crushgen.postproc.crush import bond_breaks, force_displacement
from crushgen.postproc.tables import PLATEN_COLUMNS
from crushgen.runs.launch import LammpsError, run_lammps

from .conftest import small_config

pytestmark = pytest.mark.lammps


def test_force_rises_to_a_peak_then_drops(small_crush):
    run_dir, row = small_crush
    t = force_displacement(run_dir)
    force = t[LOAD_CELL]
    i = int(force.to_numpy().argmax())
    assert row["peak_force"] > 100.0  # newtons: a real load, not noise
    assert 0 < i < len(t) - 1
    # loading before the peak: the force at a quarter of the peak travel is well below the peak
    assert force.iloc[: max(1, i // 4)].max() < 0.8 * row["peak_force"]
    # and it has dropped well below the peak when the stop rule ended the run
    assert force.iloc[-5:].max() < 0.6 * row["peak_force"]
    assert row["complete"]
    # the support carries most of the load the moving platen applies (near quasi-static); the moving
    # platen's peak is the higher, as it also pushes the drag
    assert 0.6 * row["peak_force_top"] < row["peak_force"] <= row["peak_force_top"]
    # the deck's stop rule watches the moving platen and runs on for stop_travel past its peak: the
    # support's peak must fall inside that window, or a run could end before it
    stop_travel = json.loads((run_dir / "crushgen.json").read_text())["deck"]["stop_travel"]
    top_peak_travel = t.travel.iloc[int(t.F_top.to_numpy().argmax())]
    assert t.travel.iloc[i] < top_peak_travel + stop_travel


def test_parsed_peak_equals_raw_table_maximum(small_crush):
    run_dir, row = small_crush
    raw = np.loadtxt(run_dir / PLATEN_TABLE, skiprows=1)
    support, top = raw[:, PLATEN_COLUMNS.index(LOAD_CELL)], raw[:, PLATEN_COLUMNS.index("F_top")]
    assert row["peak_force"] == support.max()
    assert row["peak_force_top"] == top.max()
    assert row["sigma"] == pytest.approx(support.max() / raw[0, 3] ** 2, rel=1e-6)


def test_bonds_break_and_their_count_grows(small_crush):
    run_dir, row = small_crush
    t = force_displacement(run_dir)
    assert row["broken_end"] > 0 and row["broken_peak"] > 0
    assert (np.diff(t.broken.to_numpy()) >= 0).all()
    assert t.broken.iloc[-1] > t.broken.iloc[len(t) // 4]
    # every break recorded per bond, joined with its strength
    breaks = bond_breaks(run_dir)
    assert len(breaks) == t.broken.iloc[-1]
    assert breaks.tensile_strength.notna().all() and (breaks.tensile_strength > 0).all()
    # weak bonds break preferentially: broken bonds are weaker than the average bond
    bonds = pd.read_csv(run_dir / "bonds.csv")
    assert breaks.tensile_strength.mean() < bonds.tensile_strength.mean()
    # damage ratios add up as in the study's Eq. 19
    assert row["p_peak"] == pytest.approx(row["p_w_peak"] + row["p_h_peak"])
    assert row["psi_peak"] == pytest.approx(row["p_w_peak"] / row["p_h_peak"])


def test_same_seed_gives_the_same_strength(small_crush, tmp_path, engine):
    _, row = small_crush
    again = run_lammps(render(small_config(), tmp_path), engine)
    assert again["sigma"] == row["sigma"]
    assert again["broken_end"] == row["broken_end"]


def test_finished_run_is_not_rerun(small_crush, engine):
    run_dir, row = small_crush
    before = (run_dir / RESULT).stat().st_mtime_ns
    assert run_lammps(run_dir, engine)["sigma"] == row["sigma"]
    assert (run_dir / RESULT).stat().st_mtime_ns == before


def test_lammps_error_is_reported_with_the_log(tmp_path, engine):
    run_dir = render(small_config(seed=8), tmp_path)
    deck = (run_dir / DECK).read_text().replace("pair_style      granular", "pair_style      no_such_style")
    (run_dir / DECK).write_text(deck)
    RunDir(run_dir).accept_inputs()  # edited on purpose
    with pytest.raises(LammpsError) as info:
        run_lammps(run_dir, engine)
    msg = str(info.value)
    assert "ERROR" in msg and "no_such_style" in msg
    assert "last lines of the log" in msg
    assert not (run_dir / RESULT).exists()


def test_timeout_stops_lammps(tmp_path, engine):
    run_dir = render(small_config(seed=9), tmp_path)
    with pytest.raises(LammpsError, match="wall-clock limit"):
        run_lammps(run_dir, engine, timeout=1.0)
    assert not (run_dir / RESULT).exists()


def test_killed_lammps_is_reported_not_hidden(tmp_path, engine):
    run_dir = render(small_config(seed=10), tmp_path)

    def kill_when_started():
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            for pid in os.listdir("/proc"):
                if not pid.isdigit():
                    continue
                try:
                    cwd = os.readlink(f"/proc/{pid}/cwd")
                    cmd = open(f"/proc/{pid}/cmdline", "rb").read()
                except OSError:
                    continue
                if cwd == str(run_dir) and b"lmp" in cmd:
                    os.kill(int(pid), signal.SIGKILL)
                    return
            time.sleep(0.05)

    killer = threading.Thread(target=kill_when_started)
    killer.start()
    with pytest.raises(LammpsError, match="killed by signal 9"):
        run_lammps(run_dir, engine)
    killer.join()
    assert not (run_dir / RESULT).exists()


def test_result_json_is_complete(small_crush):
    run_dir, row = small_crush
    saved = json.loads((run_dir / RESULT).read_text())
    for key in ("sigma", "peak_force", "d_gap", "d_nominal", "spheres", "bonds", "p_peak", "psi_peak", "engine", "seed"):
        assert key in saved
    assert saved["engine"]["version"]
    assert (run_dir / BREAKS).exists()


def test_seating_transient_does_not_end_the_crush(tmp_path, engine):
    """A coarse grain whose first contact sphere is knocked away: the old stop rule ended it at 1 MPa
    with no bond broken (seed found by the diagnosis' benchmark); the crush must go on until it breaks."""
    from crushgen.config import load_config

    cfg = load_config(overrides=["seed=7685702204746748236", 'grain.size_class="6-9"', "packing.spheres=120",
                                 "bonds.strength_scale=20"])
    row = run_lammps(render(cfg, tmp_path), engine)
    assert row["broken_peak"] >= cfg.loading.stop_broken * row["bonds"]
    assert row["sigma"] > 5e6, row["sigma"]


def test_a_grain_that_reaches_the_travel_limit_intact_is_not_crushed(small_crush, tmp_path, engine):
    """The travel limit reached before loading.stop_broken of the bonds broke: the run is complete but the
    grain was not crushed, and the result says so (the small grain's real crush is)."""
    from crushgen.store import failure_bonds

    _, crushed = small_crush
    assert crushed["crushed"] is True and crushed["broken_end"] >= failure_bonds(0.02, crushed["bonds"])
    row = run_lammps(render(small_config("loading.max_travel=0.004"), tmp_path), engine)
    assert row["complete"] and row["final_travel"] > 0.004 * row["d_gap"]
    assert row["broken_end"] < failure_bonds(0.02, row["bonds"]) and row["crushed"] is False
    assert json.loads((Path(row["run_dir"]) / RESULT).read_text())["crushed"] is False


def test_post_peak_speedup_keeps_the_peak_and_saves_steps(small_crush, tmp_path, engine):
    """After the failure the platen may finish faster: up to the speed-up the crush is the constant-speed
    crush step for step, so the crushing force is the same; then the platen moves 4x faster (or at the
    quasi-static speed again while a second peak builds) and the crush ends in fewer steps."""
    run_dir, row = small_crush
    fast_dir = render(small_config("loading.post_peak_speedup=4"), tmp_path)
    fast = run_lammps(fast_dir, engine)
    assert row["speedup_step"] is None and row["slowdowns"] == 0
    assert fast["speedup_step"] is not None and fast["speedup_step"] > fast["step_at_peak"]
    assert (fast["peak_force"], fast["step_at_peak"]) == (row["peak_force"], row["step_at_peak"])
    assert fast["complete"] and fast["steps"] < row["steps"]
    # the platen's speed in every table interval: v, and 4 v from each speed-up to the next slow-down
    switches = [(int(line.split()[2]), line.startswith("CRUSHGEN_SPEEDUP"))
                for line in RunDir(fast_dir).log_text().splitlines()
                if line.startswith(("CRUSHGEN_SPEEDUP", "CRUSHGEN_SLOWDOWN"))]
    assert switches[0] == (fast["speedup_step"], True) and len(switches) == 1 + 2 * fast["slowdowns"]
    table = force_displacement(fast_dir)
    ends = table["step"].to_numpy()[1:]
    is_fast = np.zeros(len(ends), bool)
    for step, up in switches:
        is_fast[ends > step] = up
    v = RunDir(fast_dir).manifest()["deck"]["speed"]
    speed = np.diff(table["travel"]) / np.diff(table["time"])
    np.testing.assert_allclose(speed, np.where(is_fast, 4 * v, v), rtol=1e-6)


def test_a_fast_intact_phase_slows_down_at_the_first_damage(small_crush, tmp_path, engine):
    """With loading.intact_speedup the platen moves 4x faster until 0.5 % of the bonds are broken, then at
    the quasi-static speed: the switch comes once, before the peak, at the first table interval past
    that count; the platen's position is continuous; the crushing force stays within the spread one
    grain shows under other loading histories (0.88-1.11 over 10 grains with a mass floor) and the
    crush takes fewer steps."""
    run_dir, row = small_crush
    fast_dir = render(small_config("loading.intact_speedup=4"), tmp_path)
    fast = run_lammps(fast_dir, engine)
    ends = [int(line.split()[2]) for line in RunDir(fast_dir).log_text().splitlines()
            if line.startswith("CRUSHGEN_INTACT_END")]
    assert len(ends) == 1 and ends[0] < fast["step_at_peak"]
    table = force_displacement(fast_dir)
    threshold = np.ceil(0.005 * fast["bonds"])
    steps, broken = table["step"].to_numpy(), table["broken"].to_numpy()
    assert broken[steps == ends[0]][0] >= threshold
    v = RunDir(fast_dir).manifest()["deck"]["speed"]
    speed = np.diff(table["travel"]) / np.diff(table["time"])
    np.testing.assert_allclose(speed, np.where(steps[1:] <= ends[0], 4 * v, v), rtol=1e-6)
    assert fast["complete"] and fast["broken_peak"] > 0
    assert fast["peak_force"] == pytest.approx(row["peak_force"], rel=0.15)
    assert fast["steps"] < row["steps"]


def _early_breaks(run_dir, bonds):
    """Share of the bonds broken when the support first carries 10 % of its peak (a step too long
    for the bonds breaks them under almost no load)."""
    table = force_displacement(run_dir)
    f = table[LOAD_CELL].to_numpy()
    return table["broken"].to_numpy()[int(np.argmax(f >= 0.1 * f.max()))] / bonds


def test_a_mass_floor_lengthens_the_step_and_keeps_the_crush(small_crush, tmp_path, engine):
    """With no sphere lighter than one of the mean radius the step is longer by r_mean / r_min
    (dt ∝ √(m/k) ∝ r), the same grain still breaks under load rather than before it, and its crushing
    force stays within the spread that 10 grains of 400 spheres showed between the two (0.88-1.11)."""
    run_dir, row = small_crush
    heavy_dir = render(small_config("loading.mass_floor=1"), tmp_path)
    heavy = run_lammps(heavy_dir, engine)
    deck, heavy_deck = (RunDir(d).manifest()["deck"] for d in (run_dir, heavy_dir))
    spheres = RunDir(run_dir).manifest()["grain"]
    assert heavy_deck["floor_radius"] == pytest.approx(spheres["mean_radius"], rel=1e-9)
    assert heavy_deck["dt"] / deck["dt"] == pytest.approx(heavy_deck["floor_radius"] / deck["floor_radius"], rel=1e-9)
    assert heavy_deck["dt"] > 1.1 * deck["dt"]
    assert heavy["complete"] and heavy["broken_peak"] > 0
    assert heavy["peak_force"] == pytest.approx(row["peak_force"], rel=0.2)
    assert _early_breaks(heavy_dir, heavy["bonds"]) <= _early_breaks(run_dir, row["bonds"]) + 0.01


def test_end_of_run_line_reports_the_crushing_force(small_crush):
    """The log's last line gives the support's peak over the table rows: result.json's peak force."""
    run_dir, row = small_crush
    done = [line for line in RunDir(run_dir).log_text().splitlines() if line.startswith("CRUSHGEN_DONE")]
    assert len(done) == 1
    words = done[0].split()
    fields = dict(zip(words[1::2], map(float, words[2::2])))
    assert fields["support_peak_N"] == pytest.approx(row["peak_force"], rel=1e-12)
    assert fields["travel_m"] == pytest.approx(row["final_travel"], rel=1e-9)
    assert fields["stop_rule_peak_top_N"] <= row["peak_force_top"]
