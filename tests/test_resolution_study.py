"""The resolution study's analysis on its committed R = 0.8 mm campaign, where the generator refused
half of the 6-9 mm grains (fewer than 50 spheres at that radius)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from resolution_study import analyse, markdown
from .data import CAMPAIGNS

CAMPAIGN = CAMPAIGNS / "resolution-R0.8mm"


def test_failed_grains_are_counted_and_alpha_is_also_given_without_their_class():
    run = analyse(CAMPAIGN, n_boot=200, seed=1)
    small = run["classes"]["6-9"]
    assert small["failed"] == 10 and small["n"] == 10
    assert run["classes"]["18-21"]["failed"] == 0
    assert run["complete_classes"] == ["12-15", "18-21"]
    lo, hi = run["alpha_complete_ci"]
    assert lo < run["alpha_complete"] < hi
    # the refused grains are the smallest: the class's remaining grains hold more spheres than 50
    assert small["spheres_mean"] > 50
    text = markdown({"command": "test", "commit": "test", "seed": 1, "profile": "p", "grains": 20,
                     "runs": {"R0.8mm": {"radius_mm": 0.8, "flaws": 0.0, **run}}})
    assert "10 (10 failed)" in text and "over 12-15, 18-21" in text
