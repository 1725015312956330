"""Fragments of the intact-bond graph and the failure-mode classifier (synthetic curves, one real crush)."""

import dataclasses
import json
import math

import numpy as np
import pandas as pd
import pytest

from crushgen.store import BOND_TABLE, BREAKS, MANIFEST, PLATEN_TABLE, SPHERES
from crushgen.postproc.fragments import fragment_labels, fragment_summary, fragment_table, fragments_at
from crushgen.analysis.modes import (
    ModeCriteria,
    classify,
    classify_run,
    curve_features,
    drop_vote,
    fragment_vote,
    votes,
)

# ---------------------------------------------------------------- fragment graph


def test_chain_is_one_fragment_until_a_bond_breaks():
    id1, id2 = [1, 2, 3], [2, 3, 4]
    assert len(set(fragment_labels(4, id1, id2))) == 1
    labels = fragment_labels(4, id1, id2, intact_mask=[True, False, True])
    assert labels[0] == labels[1] != labels[2] == labels[3]


def test_two_components_and_an_unbonded_sphere():
    labels = fragment_labels(6, [1, 3, 4], [2, 4, 5])
    assert labels[0] == labels[1]
    assert labels[2] == labels[3] == labels[4]
    assert len({labels[0], labels[2], labels[5]}) == 3


def test_all_broken_gives_one_fragment_per_sphere_all_intact_one():
    rng = np.random.default_rng(1)
    n = 30
    # a spanning chain plus random extra bonds: a connected grain
    id1 = np.concatenate([np.arange(1, n), rng.integers(1, n + 1, 40)])
    id2 = np.concatenate([np.arange(2, n + 1), rng.integers(1, n + 1, 40)])
    assert len(np.unique(fragment_labels(n, id1, id2))) == 1
    broken = fragment_labels(n, id1, id2, intact_mask=np.zeros(id1.size, bool))
    assert len(np.unique(broken)) == n


def test_bad_ids_and_mask_are_rejected():
    with pytest.raises(ValueError):
        fragment_labels(3, [1], [4])
    with pytest.raises(ValueError):
        fragment_labels(3, [0], [1])
    with pytest.raises(ValueError):
        fragment_labels(3, [1, 2], [2, 3], intact_mask=[True])


def test_fragment_table_masses_are_radius_cubed_shares():
    table = fragment_table([1.0, 1.0, 2.0, 0.5], [0, 0, 1, 2])
    assert table["mass_fraction"].sum() == pytest.approx(1.0)
    assert list(table["fragment"]) == [1, 0, 2]  # heaviest first
    assert table["mass_fraction"].iloc[0] == pytest.approx(8 / 10.125)
    assert list(table["spheres"]) == [1, 2, 1]


def test_fragment_summary_ignores_debris_by_spheres_and_mass():
    table = pd.DataFrame(
        {"fragment": [0, 1, 2, 3], "spheres": [100, 80, 2, 5], "mass_fraction": [0.5, 0.4, 0.095, 0.005]}
    )
    s = fragment_summary(table)
    assert s["fragments"] == 2  # the 2-sphere piece and the 0.5 % piece are debris
    assert s["pieces"] == 4
    assert s["ratio"] == pytest.approx(0.8)
    assert s["debris_mass"] == pytest.approx(0.1)
    assert fragment_summary(table, min_spheres=1, min_mass=0.0)["fragments"] == 4


def _write_run(tmp_path, travel, force, breaks):
    """A hand-made run directory: a 2x4 block of spheres, bonds, breaks, platen table."""
    ids = np.arange(1, 9)
    spheres = pd.DataFrame({"id": ids, "x": ids % 4, "y": ids // 4, "z": 0.0, "radius": 0.5})
    spheres.to_csv(tmp_path / SPHERES, index=False)
    pairs = [(1, 2), (2, 3), (3, 4), (5, 6), (6, 7), (7, 8), (1, 5), (2, 6), (3, 7), (4, 8)]
    bonds = pd.DataFrame(pairs, columns=["id1", "id2"])
    bonds.insert(0, "bond", np.arange(1, len(pairs) + 1))
    for col in ["type", "radius", "length", "u", "strength_drawn", "tensile_strength", "cohesion"]:
        bonds[col] = 1.0
    bonds.to_csv(tmp_path / BOND_TABLE, index=False)
    (tmp_path / BREAKS).write_text("".join(f"{a} {b} {step} 0 0 0\n" for a, b, step in breaks))
    manifest = {"schema": 1, "deck": {"dt": 1.0, "speed": 1.0}, "weak_strong_threshold": 0.5}
    (tmp_path / MANIFEST).write_text(json.dumps(manifest))
    rows = [f"{i} {i} {x} 1 {f} {f} 0 0" for i, (x, f) in enumerate(zip(travel, force))]
    header = "step time travel gap F_top F_bottom broken ke\n"
    (tmp_path / PLATEN_TABLE).write_text(header + "\n".join(rows) + "\n")
    return tmp_path


def test_fragments_at_removes_bonds_broken_up_to_the_step(tmp_path):
    x = np.linspace(0, 1.2, 121)
    # split the block into halves {1,2,5,6} and {3,4,7,8} at step 50 and 60
    run = _write_run(tmp_path, x, x, [(2, 3, 50), (6, 7, 60)])
    assert len(fragments_at(run, step=0)) == 1
    assert len(fragments_at(run, step=55)) == 1  # one of the two bonds still holds
    end = fragments_at(run)
    assert list(end["spheres"]) == [4, 4]
    assert end["mass_fraction"].tolist() == pytest.approx([0.5, 0.5])


# ---------------------------------------------------------------- synthetic curves


def _curve(points, step=0.001):
    px, pf = np.array(points).T
    x = np.arange(0.0, px[-1] + step / 2, step)
    return x, np.interp(x, px, pf)


def mode_i_curve():
    """Linear rise, two small early dips (corners), sharp drop to ~0."""
    pts = [(0, 0), (0.2, 0.2), (0.21, 0.17), (0.3, 0.3), (0.31, 0.26)]
    return _curve(pts + [(1.0, 1.0), (1.02, 0.02), (1.2, 0.03)])


def mode_ii_curve():
    """Rise with slight fluctuations (one early, two late dips of ~6 %), then a drop to 30 %."""
    pts = [(0, 0), (0.15, 0.15), (0.16, 0.14), (0.6, 0.6), (0.61, 0.56), (0.8, 0.8), (0.81, 0.75)]
    return _curve(pts + [(1.0, 1.0), (1.03, 0.3), (1.2, 0.32)])


def mode_iii_curve(teeth=12):
    """Rising sawtooth with many 8 % drops and no collapse after the peak."""
    pts = [(0.0, 0.0)]
    for k in range(1, teeth + 1):
        top = k / teeth
        pts += [(top, top), (top + 0.01, 0.92 * top)]
    return _curve(pts + [(1.1, 0.97), (1.11, 0.88), (1.2, 0.9)])


def _summary(masses, spheres_per_unit=250):
    masses = np.asarray(masses, float)
    spheres = np.maximum(1, (masses * spheres_per_unit).round())
    table = pd.DataFrame({"fragment": range(masses.size), "spheres": spheres, "mass_fraction": masses})
    return fragment_summary(table)


FRAGMENTS = {
    "I": [0.52, 0.43, 0.03, 0.02],  # two halves and debris
    "II": [0.40, 0.25, 0.15, 0.12, 0.05, 0.03],
    "III": [0.07] * 12 + [0.01] * 16,  # ground to many pieces
}
CURVES = {"I": mode_i_curve, "II": mode_ii_curve, "III": mode_iii_curve}


def _features(mode, criteria=None):
    return {**curve_features(*CURVES[mode](), criteria), **_summary(FRAGMENTS[mode])}


def test_curve_features_of_the_synthetic_curves():
    f1 = curve_features(*mode_i_curve())
    assert (f1["early_drops"], f1["late_drops"]) == (2, 0)
    assert f1["post_peak_drop"] == pytest.approx(0.98, abs=0.01)
    assert f1["travel_at_peak"] == pytest.approx(1.0)
    f2 = curve_features(*mode_ii_curve())
    assert (f2["early_drops"], f2["late_drops"]) == (1, 2)
    assert f2["post_peak_drop"] == pytest.approx(0.70, abs=0.01)
    f3 = curve_features(*mode_iii_curve())
    assert f3["late_drops"] >= 5 and f3["early_drops"] >= 4
    assert f3["post_peak_drop"] < 0.15
    assert f3["post_window_covered"]


@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_each_synthetic_crush_is_classified_as_its_mode(mode):
    features = _features(mode)
    assert set(votes(features).values()) == {mode}  # every indicator agrees
    assert classify(features) == mode


def test_noise_below_the_drop_threshold_is_not_a_drop():
    x, f = mode_i_curve()
    noisy = f + 0.01 * np.sin(x * 400)  # 1 % ripple
    assert curve_features(x, noisy)["late_drops"] == 0
    assert curve_features(x, noisy, ModeCriteria(drop_fraction=0.005))["late_drops"] > 0


def test_moving_thresholds_changes_the_mode():
    ii = _features("II")
    # a drop to 30 % counts as sharp and two late dips as a clean rise: brittle
    assert classify(ii, ModeCriteria(sharp_drop=0.65, few_drops=3)) == "I"
    # only a near-total collapse is "large" and two dips are already a sawtooth: ductile
    assert classify(ii, ModeCriteria(large_drop=0.75, sharp_drop=0.9, few_drops=1, many_drops=2)) == "III"
    # fragments alone: a 0.25 pair ratio is "similar" only when the bar is low enough
    pair = _summary([0.60, 0.15, 0.13, 0.12])
    assert fragment_vote(pair) == "II"
    assert fragment_vote(pair, ModeCriteria(similar_ratio=0.2, pair_mass=0.7)) == "I"
    assert fragment_vote(pair, ModeCriteria(max_several=3)) == "III"
    assert fragment_vote(pair, ModeCriteria(grind_largest=0.55)) == "III"
    # a window shorter than the drop sees only part of it
    short = curve_features(*mode_ii_curve(), ModeCriteria(post_window=0.01))
    assert short["post_peak_drop"] < 0.4 and drop_vote(short) == "III"


def test_median_rule_and_tie_breaking():
    base = _features("I")
    mixed = {**curve_features(*mode_iii_curve()), **_summary(FRAGMENTS["I"])}
    assert classify(mixed) == "III"  # two curve votes III outvote the fragments
    split = {"post_peak_drop": 0.95, "late_drops": 3, **_summary(FRAGMENTS["III"])}
    assert votes(split) == {"drop": "I", "fluctuation": "II", "fragments": "III"}
    assert classify(split) == "II"
    assert classify({"post_peak_drop": 0.95, "late_drops": 6}) == "II"  # two disagreeing votes
    assert classify({"post_peak_drop": 0.95, "late_drops": 0}) == "I"  # two agreeing votes
    assert classify({"post_peak_drop": math.nan, **_summary(FRAGMENTS["III"])}) == "III"  # one vote
    assert classify({}) == "II"  # no evidence
    assert classify(base) == "I"


def test_degenerate_curves_still_get_a_mode():
    flat = curve_features([0.0, 1.0, 2.0], [0.0, 0.0, 0.0])
    assert math.isnan(flat["post_peak_drop"])
    assert classify(flat) in {"I", "II", "III"}
    rising = curve_features([0.0, 1.0, 2.0], [0.0, 1.0, 2.0])  # peak at the last record
    assert math.isnan(rising["post_peak_drop"]) and not rising["post_window_covered"]
    with pytest.raises(ValueError):
        curve_features([], [])


def test_criteria_are_validated():
    with pytest.raises(ValueError):
        ModeCriteria(sharp_drop=0.3, large_drop=0.5)
    with pytest.raises(ValueError):
        ModeCriteria(few_drops=5, many_drops=5)
    assert dataclasses.replace(ModeCriteria(), max_several=8).max_several == 8


def test_classify_run_on_a_hand_made_brittle_crush(tmp_path):
    x, f = mode_i_curve()
    # the block splits into two equal halves right after the peak (step = record index)
    i_peak = int(f.argmax())
    run = _write_run(tmp_path, x, f, [(2, 3, i_peak + 2), (6, 7, i_peak + 3)])
    mode, features = classify_run(run)
    assert (features["fragments"], features["ratio"]) == (2, 1.0)
    assert features["vote_fragments"] == "I" and mode == "I"
    # fragments judged at the peak (failure level above every post-peak force): still one piece
    _, at_peak = classify_run(run, ModeCriteria(failure_level=1.0))
    assert at_peak["fragments"] == 1 and at_peak["vote_fragments"] == "III"


# ---------------------------------------------------------------- a real crush


@pytest.mark.lammps
def test_real_crush_fragments_and_mode(small_crush):
    run_dir, _ = small_crush
    n = len(pd.read_csv(run_dir / SPHERES))
    start = fragments_at(run_dir, step=0)
    assert len(start) == 1 and start["spheres"].iloc[0] == n  # the generator keeps one bonded cluster
    assert start["mass_fraction"].iloc[0] == pytest.approx(1.0)
    end = fragments_at(run_dir)
    assert len(end) > 1
    assert end["mass_fraction"].sum() == pytest.approx(1.0)
    assert end["spheres"].sum() == n
    mode, features = classify_run(run_dir)
    assert mode in {"I", "II", "III"}
    assert features["post_peak_drop"] > 0 and features["pieces"] == len(end)
