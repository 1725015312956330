"""The benchmarks' own tools on a real crush: the stop-rule replay must reproduce the deck's rule."""

import sys
from pathlib import Path

import pytest

from crushgen.store import read_manifest
from .data import CAMPAIGNS

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from stop_replay import replay_stop_rules
from convergence import early_breaks

pytestmark = pytest.mark.lammps


def test_replaying_the_decks_rule_stops_where_lammps_stopped(small_crush):
    run_dir, row = small_crush
    cfg = read_manifest(run_dir)["config"]["loading"]
    own = (cfg["stop_drop"], cfg["stop_travel"], cfg["stop_broken"])
    looser = (own[0] + 0.2, own[1] / 2, 0.0)  # stops no later than the deck's rule
    replay = replay_stop_rules([str(run_dir)], [own, looser])
    mine, other = replay["per_run"]
    assert mine["steps"] == row["steps"] and not mine["beyond_table"]
    assert mine["peak_kept"] and mine["peak_force"] == pytest.approx(row["peak_force"])
    assert other["steps"] <= mine["steps"]
    assert replay["rules"][0]["mean_ratio"] == pytest.approx(row["steps"] / row["step_at_peak"])


def test_a_split_aware_rule_lies_between_its_early_rule_and_the_default(small_crush):
    """A grain always split (largest fragment < 101 %) stops at the early rule; one never split (< 0 %)
    at the default rule; a real threshold stops no earlier than the first and no later than the second."""
    from stop_replay import DEFAULT

    run_dir, _ = small_crush
    early = (0.6, 0.01, 0.0)
    replay = replay_stop_rules([str(run_dir)], [DEFAULT, early, (*early, 1.01), (*early, 0.0), (*early, 0.75)])
    default, plain, always, never, real = (r["steps"] for r in replay["per_run"])
    assert always == plain and never == default
    assert plain <= real <= default
    assert plain < default  # the fixture's crush gives the early rule something to save


def test_early_breaks_is_a_small_share_for_a_stable_step(small_crush):
    run_dir, row = small_crush
    share = early_breaks(str(run_dir))
    assert 0.0 <= share < 0.05  # the default step breaks (almost) no bond before the grain is loaded
    assert share * row["bonds"] <= row["broken_peak"]


def test_campaigns_summarised_on_different_platens_are_not_compared():
    """The moving platen's peak is 15-20 % above the support's: comparing the two would report a bias."""
    import pandas as pd
    from campaign_equivalence import compare

    root = CAMPAIGNS
    top = pd.read_parquet(root / "campaign-400x35-gen2" / "results.parquet")  # summary version 1
    support = pd.read_parquet(root / "campaign-400x35-gen2" / "support" / "results.parquet")
    with pytest.raises(ValueError, match="not the same measure"):
        compare(top, support)
    assert len(compare(support, pd.read_parquet(root / "campaign-400x35-gen3" / "results.parquet"))) == 5



def test_the_paired_mode_test_sees_a_shift_of_modes_and_not_a_reshuffle():
    """Equal counts give p = 1 whatever the pairs; grains that all turn from Mode II to III are a shift
    the test must see; a few grains changing mode both ways are not."""
    import numpy as np
    from campaign_equivalence import paired_mode_test

    ref = np.array(["II"] * 20 + ["I"] * 5 + ["III"] * 10)
    assert paired_mode_test(ref, ref) == 1.0
    swapped = ref.copy()
    swapped[[0, 20]] = ["I", "II"]  # one grain I -> II, another II -> I: the same counts
    assert paired_mode_test(ref, swapped) == 1.0
    shifted = ref.copy()
    shifted[:12] = "III"  # 12 of the 20 Mode II grains ductile now
    assert paired_mode_test(ref, shifted) < 0.001
    one = ref.copy()
    one[0] = "III"
    assert paired_mode_test(ref, one) == pytest.approx(1.0)  # one grain of 35 changing mode proves nothing


def test_campaigns_that_differ_in_physics_are_not_compared(tmp_path):
    """The equivalence test judges speed levers: two shipped campaigns of the same grains that differ
    only in the post-peak speed-up are compared and the difference named; a campaign whose bond
    strength differs is refused, naming the field and both values."""
    import json
    import shutil

    from campaign_equivalence import main, setting_differences

    root = CAMPAIGNS
    ref, fast = (root / name / "results.parquet" for name in ("campaign-400x35-gen3", "campaign-400x35-speedup2"))
    assert setting_differences(ref, fast) == {"loading.post_peak_speedup": (1.0, 2.0)}
    other = tmp_path / "stronger"
    other.mkdir()
    shutil.copy(fast, other / "results.parquet")
    spec = json.loads((fast.parent / "sweep.json").read_text())
    spec["overrides"] = [o for o in spec["overrides"] if not o.startswith("bonds.strength_scale")]  # the profile's 16.099
    (other / "sweep.json").write_text(json.dumps(spec))
    with pytest.raises(SystemExit, match=r"bonds.strength_scale: 14.542 against 16.099"):
        main([str(ref), str(other / "results.parquet"), "--results", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()


def test_the_eta_check_reads_what_a_sweep_prints(tmp_path):
    """benchmarks/eta_check.py reads the expected and the taken time off a real sweep's output: the
    sweep prints both, with the measured cost of a sphere-step, and the two agree in crushes."""
    from typer.testing import CliRunner

    from crushgen.cli import app
    from eta_check import parse

    result = CliRunner().invoke(app, ["sweep", "--sizes", "6-9", "--grains", "2", "--profile", "none",
                                      "--set", "packing.spheres=150", "--set", "bonds.strength_scale=20",
                                      "--out", str(tmp_path / "sweep")], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    row = parse(result.output)
    assert row["crushes"] == 2 and row["workers"] == 2
    assert row["expected_min"] > 0 and row["took_min"] > 0 and row["sphere_step_us"] > 0
    assert row["cost_source"].startswith("measured now")


def test_the_phases_of_a_crush_come_in_order_and_the_report_skips_unfinished_crushes(small_crush, tmp_path):
    """Seating (support below 1 %, then 5 % of the peak) ends before the peak, and so does the intact
    phase (0.5 %, then 1 % of the bonds broken) of a crush that breaks bonds; the report reads a
    sweep-like tree and skips a crush that never finished."""
    import shutil

    from approach import approach_report, phase_steps
    from crushgen.postproc.crush import force_displacement
    from crushgen.store import LOAD_CELL, RESULT

    run_dir, row = small_crush
    ends = phase_steps(run_dir)
    assert 0 < ends["steps_seating_0.01"] <= ends["steps_seating_0.05"] < ends["steps_to_peak"] == row["step_at_peak"]
    assert ends["steps_intact_0.005"] <= ends["steps_intact_0.01"] <= row["steps"]
    assert row["broken_peak"] < 0.005 * row["bonds"] or ends["steps_intact_0.005"] <= row["step_at_peak"]
    table = force_displacement(run_dir)
    seated = table[table["step"] < ends["steps_seating_0.05"]]
    assert (seated[LOAD_CELL] <= 0.05 * row["peak_force"] * (1 + 1e-9)).all()
    assert ends["share_seating_0.05"] == pytest.approx(ends["steps_seating_0.05"] / row["steps"])
    tree = tmp_path / "sweep" / "runs"
    shutil.copytree(run_dir, tree / "done")
    shutil.copytree(run_dir, tree / "running")
    (tree / "running" / RESULT).unlink()
    assert phase_steps(tree / "running") is None
    report = approach_report([tmp_path / "sweep"], tmp_path / "results")
    assert report["crushes"].tolist() == [1]
    assert (tmp_path / "results" / "approach.md").read_text().count("| sweep |") == 1
    # a light copy made with its curves reads as the original; one made without has no crush to read
    from crushgen.store import archive
    from stop_replay import recorded_crushes

    archive(tmp_path / "sweep", tmp_path / "light", curves=True, read_curve=force_displacement)
    archive(tmp_path / "sweep", tmp_path / "bare")
    (packed,) = recorded_crushes(tmp_path / "light")
    assert {k: v for k, v in phase_steps(packed).items() if k != "run_dir"} == {
        k: v for k, v in phase_steps(tree / "done").items() if k != "run_dir"}
    assert recorded_crushes(tmp_path / "bare") == []


def test_the_lever_accounting_reads_each_phase_and_predicts_the_reference_to_the_peak(tmp_path):
    """benchmarks/lever_steps.py on two real sweeps of the same grains, with the three levers and without:
    every lever saved steps, the time step exactly its ratio, and the steps to the peak it predicts for
    the reference are those the reference ran (within the scatter of a changed path); a light copy,
    which keeps no logs, is refused."""
    import numpy as np

    from crushgen.runs.sweep import SweepSpec, run_sweep
    from crushgen.store import archive
    from lever_steps import main, phase_steps

    log = "\n".join(["CRUSHGEN_INTACT_END step 100 travel_m 1e-5", "CRUSHGEN_SPEEDUP step 900 travel_m 2e-4",
                     "CRUSHGEN_SLOWDOWN step 1000 travel_m 3e-4", "CRUSHGEN_SPEEDUP step 1200 travel_m 3.5e-4"])
    assert phase_steps(log, 1500) == {"steps_intact": 100, "steps_fast": 100 + 300, "intact_end_travel": 1e-5}
    never = phase_steps("", 1500)  # never left the intact phase
    assert never["steps_intact"] == 1500 and never["steps_fast"] == 0 and np.isnan(never["intact_end_travel"])

    tiny = ["packing.spheres=150", "bonds.strength_scale=20"]
    levers = ["loading.timestep_factor=0.3", "loading.intact_speedup=4", "loading.post_peak_speedup=4"]
    spec = dict(sizes=["6-9"], grains=3, seed=2)
    run_sweep(tmp_path / "ref", SweepSpec(**spec, overrides=tiny), workers=2)
    run_sweep(tmp_path / "fast", SweepSpec(**spec, overrides=[*tiny, *levers]), workers=2)
    report = main([str(tmp_path / "fast"), "--reference", str(tmp_path / "ref"), "--results", str(tmp_path / "out")])
    every = report["classes"][-1]
    assert report["reference_factor"] == 0.2 and every["crushes"] == every["reference_crushes"] == 3
    assert every["dt_factor"] == pytest.approx(1.5)
    assert every["intact_factor"] > 1 and every["post_peak_factor"] > 1
    assert 0 < every["share_intact"] < 1 and 0 < every["share_fast"] < 1
    assert 0.8 < every["predicted_over_measured_peak"] < 1.25
    assert every["measured_saving"] < 1  # the levers together ran fewer steps than the reference
    assert 0 < every["intact_end_of_peak_travel"] < 1  # the first damage comes before the peak
    assert (tmp_path / "out" / "lever_steps.md").read_text().count("| 6-9 |") == 1
    archive(tmp_path / "fast", tmp_path / "light")
    with pytest.raises(SystemExit, match="no log"):
        main([str(tmp_path / "light"), "--reference-factor", "0.2", "--results", str(tmp_path / "out2")])


def test_the_equivalence_tests_false_failure_rate_grows_with_the_path_noise_and_ignores_the_bias():
    """Without a bias the 3 % criterion still fails by chance, the more often the more two paths of a
    grain differ: none at no noise, rarely at 2 %, often at 15 %; a bias moves the pooled ratio but not
    the null rate (each class's ratios are centred first)."""
    import numpy as np
    import pandas as pd
    from campaign_equivalence import null_failure_rate, pooled

    ref = pd.read_parquet(CAMPAIGNS / "campaign-2500-fast" / "results.parquet")
    noise = np.random.default_rng(3).standard_normal(len(ref))

    def fast(sd: float, bias: float = 1.0) -> pd.DataFrame:
        return ref.assign(sigma=ref["sigma"] * bias * np.exp(sd * noise))

    assert null_failure_rate(ref, ref, draws=500)["any_class"] == 0.0
    assert pooled(ref, ref)["paired_sigma_ratio"] == pytest.approx(1.0) and pooled(ref, ref)["wilcoxon_p"] == 1.0
    rates = [null_failure_rate(ref, fast(sd), draws=1000)["any_class"] for sd in (0.02, 0.08, 0.15)]
    assert rates[0] < 0.02 < rates[1] < rates[2] and rates[2] > 0.5
    biased = null_failure_rate(ref, fast(0.08, bias=1.05), draws=1000)
    assert biased["any_class"] == pytest.approx(rates[1])
    assert set(biased["per_class"]) == set(ref["size_class"])
    shifted = pooled(ref, fast(0.08, bias=1.05))
    assert shifted["paired_sigma_ratio_ci"][0] > 1.02 and shifted["wilcoxon_p"] < 1e-6


def test_the_performance_report_is_rewritten_from_its_record_when_its_run_directories_are_gone(tmp_path):
    """`benchmarks/run --report-only` after the benchmark's scratch directory was cleared: what was
    measured on its crushes (the stop-rule replay) is kept from performance.json, and the report gains
    the campaign results measured since."""
    import json
    import os
    import shutil

    from performance import crush_dirs, rewrite

    results = tmp_path / "results"
    shutil.copytree(Path(__file__).resolve().parents[1] / "benchmarks" / "results", results)
    record = results / "performance.json"
    dirs = crush_dirs(json.loads(record.read_text()))
    scratch = os.path.commonpath(dirs)
    record.write_text(record.read_text().replace(scratch, str(tmp_path / "cleared")))
    before = json.loads(record.read_text())
    assert len(crush_dirs(before)) == len(dirs) and not any(Path(d).is_dir() for d in crush_dirs(before))
    after = rewrite(results)
    assert after["step_economy"]["replay"] == before["step_economy"]["replay"]
    text = (results / "performance.md").read_text()
    assert "## Goals" in text and "campaign_equivalence_2500.md" in text
    # the verdict says what it rests on, and a replicate draw of a class is reported beside it
    assert "inside each other's 95 % intervals in 5 of 5" in text and "false-failure rate" in text
    assert "Replicate draw (campaign_equivalence_2500_912seed2.md, 35 grains" in text


def test_a_tuning_variant_is_judged_against_the_repeated_default_runs_noise():
    """The tuning repeats the default deck on every grain: a variant 25 % cheaper per step is beyond that
    run-to-run noise (about 3 % here), one 1 % cheaper is not, and the levers row says which."""
    import numpy as np

    from performance import REPEAT, tuning_table
    from performance_report import tuning_lever_row

    noise = np.random.default_rng(5).normal(0.0, 0.03, size=(5, 4))
    cost = {"default": 1.0, REPEAT: 1.0, "cheap": 0.75, "same": 0.99}
    runs = [{"seed": s, "label": name, "steps": 1000, "cpu_lammps": c * np.exp(noise[s, j]),
             "peak_force": 100.0, "s_per_1000_steps": c, "t_lammps": c}
            for s in range(5) for j, (name, c) in enumerate(cost.items())]
    table, spread = tuning_table(runs, list(cost))
    assert 0.01 < spread["run_sd"] < 0.06 and spread["mean_ratio_band"][0] < 1 < spread["mean_ratio_band"][1]
    assert table["cheap"]["beyond_noise"] and table["cheap"]["cost_per_step_ratio"] == pytest.approx(0.75, rel=0.05)
    assert not table["same"]["beyond_noise"]
    row = tuning_lever_row({"variants": table, "noise": spread})
    assert "best (cheap)" in row[1] and "beyond the run-to-run noise" in row[1]
    del table["cheap"]
    assert "within the run-to-run noise" in tuning_lever_row({"variants": table, "noise": spread})[1]
