"""The generator knobs behind the effect library: cracks, correlated strength, seating tilt."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from crushgen.config import load_config
from crushgen.generator.grain import build_grain
from crushgen.generator.strength_field import correlate, gaussian_field

BASE = ["packing.spheres=400", "seed=5"]


def grain(*extra, size="9-12"):
    return build_grain(load_config(overrides=[*BASE, f'grain.size_class="{size}"', *extra]))


def test_default_knobs_keep_the_grain_and_its_digest():
    plain = load_config(overrides=BASE)
    explicit = load_config(overrides=[*BASE, "bonds.flaw_density=0", "bonds.correlated_fraction=0",
                                      "grain.seating_tilt=0"])
    assert explicit.digest() == plain.digest()


def test_cracks_remove_bonds_and_only_bonds():
    g0, g1 = grain(), grain("bonds.flaw_density=2e7", "bonds.flaw_radius=2e-3")
    assert g1.cracks > 0 and g1.n_bonds < g0.n_bonds
    assert np.array_equal(g0.positions, g1.positions)  # same spheres
    # the surviving bonds keep their own strength draws (common random numbers)
    key = ["id1", "id2"]
    merged = g1.bonds.bonds.merge(g0.bonds.bonds, on=key, suffixes=("", "_0"))
    assert len(merged) == g1.n_bonds
    assert np.array_equal(merged["u"], merged["u_0"])


def test_crack_count_grows_with_grain_volume():
    counts = {s: np.mean([build_grain(load_config(overrides=[
        "packing.spheres=150", f"seed={k}", f'grain.size_class="{s}"', "bonds.flaw_density=1e7"])).cracks
        for k in range(6)]) for s in ("6-9", "18-21")}
    # Poisson mean = density × volume; volume ∝ d³, so the large class holds many times more
    assert counts["18-21"] > 5 * max(counts["6-9"], 0.5)


def test_correlated_strength_keeps_the_weibull_marginal_and_correlates_neighbours():
    rng = np.random.default_rng(0)
    # the marginal over many correlation lengths of space (one grain alone is one correlated sample)
    wide = rng.uniform(0, 0.3, size=(4000, 3))
    v = correlate(rng.random(4000), wide, 0.8, 3e-3, np.random.default_rng(1))
    assert stats.kstest(v, "uniform").pvalue > 0.01  # so the Weibull law of δ is kept
    pts = rng.uniform(0, 0.02, size=(4000, 3))
    z = stats.norm.ppf(correlate(rng.random(4000), pts, 0.8, 3e-3, np.random.default_rng(2)))
    near = np.linalg.norm(pts[:2000] - pts[2000:], axis=1) < 1e-3
    assert np.corrcoef(z[:2000][near], z[2000:][near])[0, 1] > 0.4
    far = np.linalg.norm(pts[:2000] - pts[2000:], axis=1) > 15e-3
    assert abs(np.corrcoef(z[:2000][far], z[2000:][far])[0, 1]) < 0.3
    f = gaussian_field(wide, 3e-3, np.random.default_rng(3))
    assert f.std() == pytest.approx(1.0, abs=0.1)


def test_seating_tilt_changes_the_orientation_not_the_shape():
    g0, g1 = grain(), grain("grain.seating_tilt=40")
    assert g1.polyhedron.volume == pytest.approx(g0.polyhedron.volume, rel=1e-9)
    assert g1.height != pytest.approx(g0.height, rel=1e-3)


def test_crack_density_follows_each_class_s_porosity():
    """bonds.flaws_per_porosity: a class of porosity P % holds flaws_per_porosity × P cracks per m³
    (Poisson), so cracks per volume rise with the porosity; the effect carries the study's Table 1."""
    from crushgen.config import ConfigError
    from crushgen.diagnose.effects import EFFECTS
    from crushgen.diagnose.effects.flaws_by_porosity import table1_porosity

    porosity = table1_porosity()
    assert porosity["6-9"] == pytest.approx(0.00531) and porosity["18-21"] == pytest.approx(0.01134)
    sets = EFFECTS["flaws_by_porosity"].settings(10.0, load_config(overrides=BASE))
    per_volume = {}
    for size in ("6-9", "18-21"):
        cfg = load_config(overrides=[*BASE, f'grain.size_class="{size}"', *sets])
        assert cfg.bonds.crack_density(size) == pytest.approx(10e6 * 100 * porosity[size])
        grains = [build_grain(cfg.model_copy(update={"seed": k})) for k in range(8)]
        per_volume[size] = sum(g.cracks for g in grains) / sum(g.polyhedron.volume for g in grains)
    # Poisson counts of about 6 and 50 cracks per grain: the ratio of densities is 2.1 (Table 1)
    assert per_volume["18-21"] / per_volume["6-9"] == pytest.approx(0.01134 / 0.00531, rel=0.35)
    # a class without a porosity is refused before anything is built, naming the field and the class
    with pytest.raises(ConfigError, match=r"bonds.class_porosity has no porosity for class 12-15"):
        load_config(overrides=[*BASE, 'grain.size_class="12-15"', "bonds.flaws_per_porosity=1e6",
                               'bonds.class_porosity={"6-9" = 0.005}'])
    with pytest.raises(ConfigError, match=r"a porosity is a fraction"):
        load_config(overrides=[*BASE, 'bonds.class_porosity={"9-12" = 0.874}'])
    # at θ = 0 the baseline is untouched (its digest too)
    assert EFFECTS["flaws_by_porosity"].settings(0.0, load_config(overrides=BASE)) == []


def test_a_weak_plane_weakens_a_band_of_bonds_and_nothing_else():
    """bonds.weak_plane_factor: the bonds of one band through the grain's centre keep their spheres and
    draws but carry factor × their strengths, as bond types of their own; the rest are untouched."""
    g0 = grain()
    g1 = grain("bonds.weak_plane_factor=0.25", 'bonds.weak_plane_width="2 mm"')
    assert np.array_equal(g0.positions, g1.positions) and g0.n_bonds == g1.n_bonds
    b0, b1 = g0.bonds.bonds, g1.bonds.bonds
    weak = b1["tensile_strength"].to_numpy() < b0["tensile_strength"].to_numpy()
    assert weak.sum() == g1.weak_plane_bonds and 0.03 < weak.mean() < 0.5
    np.testing.assert_allclose(b1.loc[weak, "tensile_strength"], 0.25 * b0.loc[weak, "tensile_strength"])
    np.testing.assert_allclose(b1.loc[weak, "cohesion"], 0.25 * b0.loc[weak, "cohesion"])
    assert np.array_equal(b1.loc[~weak, "type"], b0.loc[~weak, "type"])
    # the weak bonds are those whose midpoints lie within 1 mm of the plane through the spheres' centre
    from crushgen.generator.grain import streams
    from crushgen.generator.weak_plane import random_normal

    normal = random_normal(streams(5)["plane"])
    mid = 0.5 * (g1.positions[b1["id1"] - 1] + g1.positions[b1["id2"] - 1])
    distance = np.abs((mid - g1.positions.mean(axis=0)) @ normal)
    assert np.array_equal(weak, distance < 1e-3)
    # each type's row holds the strength of its bonds (the deck reads the type table)
    types = g1.bonds.types.set_index("type").loc[b1["type"]]
    np.testing.assert_allclose(types["tensile_strength"].to_numpy(), b1["tensile_strength"].to_numpy())
    assert len(g1.bonds.types) == 2 * len(g0.bonds.types)
    assert load_config(overrides=[*BASE, "bonds.weak_plane_factor=1"]).digest() == load_config(overrides=BASE).digest()
