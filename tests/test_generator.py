"""Geometry, packing, bonds and the Weibull bond table of a grain."""

import numpy as np
import pytest
from scipy import stats

from crushgen.config import load_config
from crushgen.generator.bonds import quantile_bins, weibull_strength
from crushgen.generator.geometry import make_polyhedron
from crushgen.generator.grain import build_grain

from .conftest import small_config


@pytest.fixture(scope="module")
def grain():
    return build_grain(small_config())


def test_polyhedron_is_seeded_and_sized():
    cfg = load_config(overrides=['grain.size_class="12-15"'])
    a = make_polyhedron(cfg.grain, np.random.default_rng(5))
    b = make_polyhedron(cfg.grain, np.random.default_rng(5))
    c = make_polyhedron(cfg.grain, np.random.default_rng(6))
    np.testing.assert_array_equal(a.vertices, b.vertices)
    assert not np.array_equal(a.vertices, c.vertices)
    assert 12e-3 <= a.sieve_size <= 15e-3
    assert a.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    # the hull is convex: every vertex lies inside or on every face plane
    assert a.signed_distance(a.vertices).max() < 1e-12
    # elongated and flat: the three extents differ, the height is the smallest
    ext = np.sort(a.extent)
    assert ext[0] < ext[2]


def test_packing_is_inside_dense_and_overlap_free(grain):
    x, r = grain.positions, grain.radii
    # every packed sphere lies inside the polyhedron
    pack = grain.packing
    assert (grain.polyhedron.signed_distance(pack.positions) + pack.radii).max() < 1e-6 * r.mean()
    # relaxation leaves overlaps of a few per cent at most; shrinking radii removes them
    assert pack.max_overlap < 0.03 and grain.radius_factor > 0.98
    assert 0.30 < grain.packing.porosity < 0.50
    b = grain.bonds.bonds
    i, j = b.id1.to_numpy() - 1, b.id2.to_numpy() - 1
    gap = np.linalg.norm(x[i] - x[j], axis=1) - (r[i] + r[j])
    assert gap.min() >= 0.0  # no bonded overlap: nothing to release when a bond breaks
    assert 4.0 < grain.coordination < 9.0
    assert grain.n_spheres >= 240


def test_relaxation_lists_hold_every_contact_until_a_sphere_moves_half_the_skin():
    """The Verlet lists of the packing miss no contact and no face crossing while each sphere has moved
    less than half the skin since they were built, and are rebuilt once one has moved farther."""
    from scipy.spatial import cKDTree

    from crushgen.generator.packing import _Neighbours, inscribed_sphere

    cfg = small_config()
    rng = np.random.default_rng(5)
    poly = make_polyhedron(cfg.grain, rng)
    _, inradius = inscribed_sphere(poly)
    # centres anywhere inside the grain, so spheres near a face cross it
    cand = rng.uniform(poly.vertices.min(axis=0), poly.vertices.max(axis=0), (4000, 3))
    x = cand[poly.signed_distance(cand) < 0][:600]
    n, skin = len(x), 0.3
    final = np.full(n, 0.08 * inradius)  # equal: the skin is all that covers a pair closing in
    nb = _Neighbours(poly, final, skin * final.mean())
    nb.update(x)
    listed = set(zip(nb.i.tolist(), nb.j.tolist()))
    assert np.all(nb.i < nb.j) and np.all(np.diff(nb.i) >= 0)  # sorted: sums do not depend on the tree
    step = rng.normal(size=(n, 3))
    step *= (0.499 * nb.skin * rng.uniform(0, 1, n) / np.linalg.norm(step, axis=1))[:, None]
    moved = x + step
    nb.update(moved)
    assert nb.builds == 1  # nobody moved half the skin: the lists stand
    touching = cKDTree(moved).query_pairs(2 * final.max(), output_type="ndarray")
    d = np.linalg.norm(moved[touching[:, 0]] - moved[touching[:, 1]], axis=1)
    touching = touching[d < final[touching[:, 0]] + final[touching[:, 1]]]
    assert len(touching) > n // 10 and {tuple(p) for p in np.sort(touching, axis=1).tolist()} <= listed
    crossing = np.flatnonzero(poly.signed_distance(moved) + final > 0)
    assert len(crossing) and set(crossing) <= set(nb.near_wall.tolist())
    assert len(nb.near_wall) < n  # the interior is skipped
    moved[0] += 0.51 * nb.skin
    nb.update(moved)
    assert nb.builds == 2


def test_default_resolution_gives_at_least_2500_spheres():
    cfg = load_config(overrides=["seed=3"])
    from crushgen.generator.packing import sphere_count_and_radius

    poly = make_polyhedron(cfg.grain, np.random.default_rng(3))
    n, r = sphere_count_and_radius(cfg.packing, poly.volume)
    assert n >= 2500
    cfg_r = load_config(overrides=['packing.resolution="radius"', 'packing.sphere_radius="0.2 mm"'])
    n_r, r_r = sphere_count_and_radius(cfg_r.packing, poly.volume)
    assert r_r == 2e-4 and n_r > n  # fixed radius: a grain of this size holds more spheres


def test_same_seed_same_grain_and_strength_change_keeps_geometry():
    a = build_grain(small_config(seed=11))
    b = build_grain(small_config(seed=11))
    c = build_grain(small_config("bonds.strength_scale=5", seed=11))
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.positions, c.positions)  # common random numbers
    np.testing.assert_allclose(c.bonds.bonds.strength_drawn, a.bonds.bonds.strength_drawn / 4.0)


def test_eq13_matches_scipy_weibull():
    u = np.linspace(0.01, 0.99, 50)
    expected = stats.weibull_min.ppf(u, 1.5, scale=8.1e6)
    np.testing.assert_allclose(weibull_strength(u, 8.1e6, 1.5), expected, rtol=1e-12)


def weibull_fit(values):
    shape, _, scale = stats.weibull_min.fit(values, floc=0)
    return shape, scale


def test_binned_strengths_fit_the_continuous_weibull_within_2_percent():
    u = np.random.default_rng(0).random(100_000)
    shape_c, scale_c = weibull_fit(weibull_strength(u, 8.1e6, 1.5))
    k = load_config().bonds.strength_types
    binned = weibull_strength((np.arange(k) + 0.5) / k, 8.1e6, 1.5)[quantile_bins(u, k)]
    shape_b, scale_b = weibull_fit(binned)
    assert shape_b == pytest.approx(shape_c, rel=0.02)
    assert scale_b == pytest.approx(scale_c, rel=0.02)
    # and the check has teeth: 8 bins are too coarse
    coarse = weibull_strength((np.arange(8) + 0.5) / 8, 8.1e6, 1.5)[quantile_bins(u, 8)]
    assert weibull_fit(coarse)[0] != pytest.approx(shape_c, rel=0.02)


def test_bond_table_of_a_grain_fits_phi_and_t():
    g = build_grain(load_config(overrides=["seed=2", "packing.spheres=1500", 'grain.size_class="6-9"']))
    b = g.bonds.bonds
    shape, scale = weibull_fit(b.strength_drawn)
    n = len(b)
    assert n > 4000
    assert shape == pytest.approx(1.5, rel=4 / np.sqrt(n) * 3)
    assert scale == pytest.approx(8.1e6, rel=0.05)
    assert set(b.columns) >= {"id1", "id2", "type", "radius", "tensile_strength", "cohesion"}
    assert (b.id1 < b.id2).all()
    # each bond's type row holds its applied strength and radius bin
    t = g.bonds.types.set_index("type").loc[b.type]
    np.testing.assert_allclose(t.tensile_strength.to_numpy(), b.tensile_strength.to_numpy())
    assert np.abs(t.radius.to_numpy() / b.radius.to_numpy() - 1).max() < 0.25


def test_porosity_is_reported_after_the_radius_shrink(grain):
    """``porosity`` is the void fraction around the spheres LAMMPS gets; the packing's is apart."""
    s = grain.summary()
    solid = float((4.0 / 3.0 * np.pi * grain.radii**3).sum())
    assert s["porosity"] == pytest.approx(1.0 - solid / grain.packing.volume, rel=1e-12)
    assert s["packing_porosity"] == pytest.approx(grain.packing.porosity, rel=1e-12)
    assert grain.radius_factor < 1.0  # the shrink happened, so the two differ
    # shrinking every radius by f leaves (1 - packing porosity) f^3 of solid, less the dropped rattlers
    assert 1.0 - s["porosity"] <= (1.0 - s["packing_porosity"]) * grain.radius_factor**3 * (1 + 1e-9)
    assert s["porosity"] > s["packing_porosity"]
    # the shrink opens every bonded contact: the gaps are positive and the mean is what the tables give
    gaps = grain.bond_gaps()
    assert gaps.min() > 0 and s["bond_gap_mean"] == pytest.approx(gaps.mean())


def test_a_fixed_sphere_radius_gives_sphere_counts_in_proportion_to_d_cubed():
    """packing.resolution = "radius": the micro-structure scale is the same in every class, so the
    sphere count grows as d³ (within 10 %, the scatter of grain shapes), and the radius is kept."""
    counts = {}
    for size in ("9-12", "18-21"):
        per_d3 = []
        for seed in (1, 2):
            g = build_grain(load_config(overrides=[f'grain.size_class="{size}"', 'packing.resolution="radius"',
                                                   'packing.sphere_radius="0.9 mm"', f"seed={seed}"]))
            per_d3.append(g.n_spheres / g.polyhedron.sieve_size**3)
            assert g.radii.mean() / g.radius_factor == pytest.approx(0.9e-3, rel=0.05)
        counts[size] = np.mean(per_d3)
    assert counts["18-21"] == pytest.approx(counts["9-12"], rel=0.10)


def test_volume_exponent_blends_a_fixed_count_into_a_fixed_radius():
    """packing.volume_exponent θ: spheres = spheres × (V/V_ref)^θ. θ = 1 keeps the sphere radius across
    classes (the micro-structure effect of the diagnosis), θ = 0 the count; absurd counts are refused."""
    from crushgen.config import ConfigError, PackingConfig
    from crushgen.generator.packing import sphere_count_and_radius

    v_ref = np.pi / 6 * 10.5e-3**3
    for theta in (0.0, 0.5, 1.0):
        cfg = PackingConfig(spheres=400, volume_exponent=theta)
        (n_small, r_small), (n_large, r_large) = (sphere_count_and_radius(cfg, v) for v in (0.3 * v_ref, 3.0 * v_ref))
        assert n_large / n_small == pytest.approx(10.0**theta, rel=0.01)
        assert sphere_count_and_radius(cfg, v_ref)[0] == 400  # the reference sphere keeps the base count
        if theta == 1.0:
            assert r_large == pytest.approx(r_small, rel=0.01)
    grains = {size: build_grain(load_config(overrides=[f'grain.size_class="{size}"', "packing.spheres=150",
                                                       "packing.volume_exponent=1", "seed=4"]))
              for size in ("6-9", "12-15")}
    r = {s: g.radii.mean() / g.radius_factor for s, g in grains.items()}
    assert r["12-15"] == pytest.approx(r["6-9"], rel=0.05) and grains["12-15"].n_spheres > 4 * grains["6-9"].n_spheres
    with pytest.raises(ConfigError, match="packing.volume_exponent = 1 would put about .* spheres"):
        load_config(overrides=['grain.size_class="18-21"', "packing.spheres=100000", "packing.volume_exponent=1"])
