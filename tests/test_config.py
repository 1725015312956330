"""Bad input is refused before anything is written, with the field and its valid range named."""

import math

import pytest

from crushgen.config import ConfigError, load_config
from crushgen.units import to_si


def refuse(*overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_config(overrides=list(overrides))


def test_defaults_follow_table_2():
    cfg = load_config()
    assert cfg.material.effective_modulus == 3.8e9
    assert cfg.material.stiffness_ratio == 1.25
    assert cfg.material.friction == 0.1
    assert cfg.material.density == 2650.0
    assert cfg.loading.local_damping == 0.7
    assert cfg.bonds.weibull_scale == 8.1e6
    assert cfg.bonds.weibull_shape == 1.5
    assert cfg.packing.spheres >= 2500


def test_unit_suffixes_convert_to_si():
    cfg = load_config(overrides=['bonds.weibull_scale="8.1 MPa"', 'loading.platen_speed="1 mm/min"',
                                 'packing.sphere_radius="0.2 mm"'])
    assert cfg.bonds.weibull_scale == pytest.approx(8.1e6)
    assert cfg.loading.platen_speed == pytest.approx(1e-3 / 60)
    assert cfg.packing.sphere_radius == pytest.approx(2e-4)
    assert to_si("3.8 GPa", "pressure") == pytest.approx(3.8e9)


@pytest.mark.parametrize(
    "override, field",
    [
        ('grain.size_class="5-8"', "grain.size_class"),
        ("material.effective_modulus=-1", "material.effective_modulus"),
        ("material.effective_modulus=0", "material.effective_modulus"),
        ("bonds.weibull_scale=0", "bonds.weibull_scale"),
        ("bonds.weibull_shape=0", "bonds.weibull_shape"),
        ("bonds.weibull_shape=-1.5", "bonds.weibull_shape"),
        ("loading.platen_speed=0", "loading.platen_speed"),
        ("packing.spheres=10", "packing.spheres"),
        ("packing.spheres=10000000", "packing.spheres"),
        ('material.density="heavy"', "material.density"),
        ("material.friction=nan", "material.friction"),
        ("material.friction=inf", "material.friction"),
        ('bonds.weibull_scale="8.1 MPa/s"', "bonds.weibull_scale"),
        ('packing.sphere_radius="0.2 MPa"', "packing.sphere_radius"),
        ("grain.colour=3", "grain.colour"),
        ("bogus=1", "bogus"),
    ],
)
def test_bad_values_name_the_field(override, field):
    with pytest.raises(ConfigError) as info:
        load_config(overrides=[override])
    assert field in str(info.value)


def test_range_is_stated():
    with pytest.raises(ConfigError, match=r"valid range: gt 0"):
        load_config(overrides=["bonds.weibull_shape=0"])


def test_size_outside_class_is_refused():
    refuse('grain.size_class="9-12"', 'grain.size="15 mm"', match=r"outside class 9-12 mm \(valid range 9-12 mm\)")


def test_few_spheres_by_radius_is_refused_at_packing():
    from crushgen.generator.grain import build_grain

    cfg = load_config(overrides=['packing.resolution="radius"', 'packing.sphere_radius="2 mm"'])
    with pytest.raises(ValueError, match="fewer than 50"):
        build_grain(cfg)


def test_malformed_override_and_file(tmp_path):
    refuse("packing.spheres", match="expected key=value")
    bad = tmp_path / "bad.toml"
    bad.write_text("[packing\nspheres = 3")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")


def test_toml_file_and_digest(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('seed = 3\n[bonds]\nweibull_scale = "9 MPa"\n')
    a = load_config(f)
    assert a.bonds.weibull_scale == 9e6 and a.seed == 3
    assert a.digest() == load_config(f).digest()
    assert a.digest() != load_config(f, ["bonds.weibull_shape=2"]).digest()
    # how a crush is launched does not change its identity
    assert a.digest() == load_config(f, ["run.mpi_ranks=2"]).digest()
    assert not math.isnan(a.bonds.weibull_scale)


def test_platen_speed_keeps_the_quasi_static_number():
    """v = I σ_ref / sqrt(ρ S E*): weaker bonds (smaller failure strain) get a slower platen."""
    base = load_config()
    strong = load_config(overrides=["bonds.strength_scale=20"])
    assert strong.platen_speed() == pytest.approx(20 * base.platen_speed())
    stiff = load_config(overrides=["material.stiffness_scale=4"])
    assert stiff.platen_speed() == pytest.approx(base.platen_speed() / 2)
    # I = v sqrt(ρ S E*) / σ_ref holds for the default
    i = base.platen_speed() * (2650 * 100 * 3.8e9) ** 0.5 / 8.1e6
    assert i == pytest.approx(0.01)
    assert load_config(overrides=["loading.platen_speed='1 mm/min'"]).platen_speed() == pytest.approx(1e-3 / 60)


def test_a_fast_intact_phase_must_end_before_the_stop_and_speed_up_rules():
    """At the fast intact speed neither the stop rule nor the post-peak speed-up may act: a threshold at
    or above theirs is refused, naming both fields; off (intact_speedup 1) it is not checked."""
    refuse("loading.intact_speedup=4", "loading.intact_broken=0.02",
           match=r"loading.intact_broken = 0.02 must be below loading.stop_broken = 0.02 .*valid range: gt 0, lt 0.02")
    refuse("loading.intact_speedup=4", "loading.post_peak_speedup=2", "loading.post_peak_broken=0.004",
           match=r"below loading.post_peak_broken = 0.004")
    refuse("loading.intact_speedup=0.5", match=r"loading.intact_speedup")
    assert load_config(overrides=["loading.intact_broken=0.03"]).loading.intact_speedup == 1.0
    assert load_config(overrides=["loading.intact_speedup=4", "loading.post_peak_broken=0.004"]).loading.intact_broken == 0.005
