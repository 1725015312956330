"""Engine discovery: the wheel's LAMMPS is found and launched without help; others are judged by their styles."""

from pathlib import Path

import pytest

from crushgen.runs.engine import Engine, EngineNotFound, find_engine, inspect, parse_help

FIXTURES = Path(__file__).parent / "data"


def test_default_engine_has_bpm_and_granular(engine):
    assert engine.usable
    assert {"BPM", "GRANULAR", "EXTRA-FIX"} <= set(engine.packages)
    if engine.origin == "pypi-wheel":
        assert "LD_LIBRARY_PATH" in engine.env  # crushgen sets it; the user types nothing


def test_debian_12_lammps_lacks_bpm():
    """`lmp -h` of Debian 12's lammps package, captured on this machine."""
    version, packages, styles = parse_help((FIXTURES / "debian12-lmp-help.txt").read_text())
    assert version.startswith("29 Sep 2021")
    assert "GRANULAR" in packages and "BPM" not in packages
    assert "granular" in styles["Pair styles"]
    assert "bpm/rotational" not in styles.get("Bond styles", set())


def test_explicit_missing_binary_is_an_error_with_advice(tmp_path):
    with pytest.raises(EngineNotFound, match="does not exist") as info:
        find_engine(tmp_path / "no-lmp")
    assert "pip install" in str(info.value)


def test_explicit_binary_without_styles_is_refused(tmp_path, monkeypatch):
    fake = tmp_path / "lmp"
    fake.write_text(
        "#!/bin/sh\n"
        f"cat {FIXTURES / 'debian12-lmp-help.txt'}\n"
    )
    fake.chmod(0o755)
    e = inspect(Engine(fake, "option"))
    assert "atom bpm/sphere" in e.missing and "bond bpm/rotational" in e.missing
    monkeypatch.setenv("CRUSHGEN_LMP", str(fake))
    with pytest.raises(EngineNotFound, match="bpm/rotational"):
        find_engine()
