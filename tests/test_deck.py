"""Decks contain only the template's commands, and only numbers reach them."""

import json
import re
from pathlib import Path

import jinja2
import pytest

from crushgen.config import ConfigError, load_config
from crushgen.generator.deck import _ENV, render
from crushgen.store import DECK, LOAD_CELL, MANIFEST, PLATEN_TABLE

from .conftest import small_config

TEMPLATE = Path(__file__).parents[1] / "src/crushgen/templates/in.crush.j2"


def commands(text):
    return {line.split()[0] for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return render(small_config(), tmp_path_factory.mktemp("deck"))


def test_deck_commands_are_the_templates(run_dir):
    template_cmds = {c for c in commands(TEMPLATE.read_text()) if not c.startswith("{")}
    deck_cmds = commands((run_dir / DECK).read_text())
    assert deck_cmds <= template_cmds
    assert "shell" not in deck_cmds and "include" not in deck_cmds


def test_platen_table_holds_both_forces_and_the_stop_rule_watches_the_moving_platen(run_dir):
    deck = (run_dir / DECK).read_text()
    table_columns = re.search(r'fix\s+platen_table .* title "([^"]+)"', deck).group(1).split()
    assert LOAD_CELL in table_columns and "F_top" in table_columns and PLATEN_TABLE in deck
    # the force the rules watch is the moving platen's (the support's only after a post-peak speed-up)
    assert re.search(r"^variable\s+F_watch equal v_F_top$", deck, flags=re.M)
    assert "v_F_watch < " in deck and '"${F_watch} > ${peak}"' in deck


def test_manifest_records_parameters_and_hash(run_dir):
    m = json.loads((run_dir / MANIFEST).read_text())
    cfg = small_config()
    assert m["digest"] == cfg.digest() and m["seed"] == cfg.seed
    assert m["config"]["bonds"]["weibull_shape"] == 1.5
    assert m["grain"]["spheres"] > 200 and m["deck"]["dt"] > 0
    assert run_dir.name.endswith(cfg.digest()[:10])


def test_render_is_idempotent(run_dir):
    before = (run_dir / DECK).stat().st_mtime_ns
    assert render(small_config(), run_dir.parent) == run_dir
    assert (run_dir / DECK).stat().st_mtime_ns == before


def test_an_unfinished_crush_whose_inputs_are_gone_is_rendered_again(tmp_path):
    """A light copy of a running campaign keeps only the manifests of the crushes in flight: rendering
    again restores their inputs; a finished crush's missing deck is still refused."""
    from crushgen.errors import MissingData
    from crushgen.store import MANIFEST, RESULT

    cfg = small_config()
    run = render(cfg, tmp_path)
    deck = (run / DECK).read_bytes()
    for path in run.iterdir():
        if path.name != MANIFEST:
            path.unlink()
    assert render(cfg, tmp_path) == run
    assert (run / DECK).read_bytes() == deck
    (run / RESULT).write_text("{}")
    (run / DECK).unlink()
    with pytest.raises(MissingData, match="in.crush"):
        render(cfg, tmp_path)


@pytest.mark.parametrize("evil", ["1\nshell rm -rf /", "$(touch /tmp/x)", "include /etc/passwd", "'; shell ls", "../../etc"])
def test_strings_never_reach_a_deck(evil):
    with pytest.raises(ConfigError):
        load_config(overrides=[f"material.friction={json.dumps(evil)}"])
    with pytest.raises(ConfigError):
        load_config(overrides=[f"grain.size_class={json.dumps(evil)}"])
    # and even a template fed a string directly refuses to render it
    with pytest.raises(TypeError, match="numbers only"):
        _ENV.from_string("fix x all print 1 {{ v }}").render(v=evil)


def test_templates_refuse_undefined_values():
    with pytest.raises(jinja2.UndefinedError):
        _ENV.get_template("in.crush.j2").render()


def test_deck_numbers_only(run_dir):
    # every value substituted into the deck is a number: no letters outside the template's own words
    template_words = set(re.findall(r"[A-Za-z_/][\w/]*", TEMPLATE.read_text()))
    deck_words = set(re.findall(r"[A-Za-z_/][\w/]*", (run_dir / DECK).read_text()))
    assert deck_words - template_words <= {"e"}  # exponents of numbers like 1e-05


def _atoms(run_dir):
    """(radius, density) of every sphere as the data file gives them to LAMMPS."""
    import numpy as np

    from crushgen.store import DATA

    lines = (run_dir / DATA).read_text().splitlines()
    start = lines.index("Atoms # bpm/sphere") + 2
    n = int(lines[2].split()[0])
    atoms = np.array([line.split()[:5] for line in lines[start:start + n]], dtype=float)
    return atoms[:, 3] / 2, atoms[:, 4]


def test_a_mass_floor_raises_the_small_spheres_mass_and_lengthens_the_step(tmp_path):
    """loading.mass_floor = 1: every sphere smaller than the mean radius carries the mass of a sphere of
    the mean radius (the larger ones keep theirs), the bond damping follows those masses, and the time
    step, which follows the lightest sphere, grows by mean radius / smallest radius; the grain is the same."""
    import numpy as np
    import pandas as pd

    from crushgen.runs.estimate import crush_seconds
    from crushgen.store import BOND_TYPES, SPHERES, read_manifest

    true_dir = render(small_config(), tmp_path / "true")
    floor_dir = render(small_config("loading.mass_floor=1"), tmp_path / "floor")
    assert (true_dir / SPHERES).read_text() == (floor_dir / SPHERES).read_text()
    r, rho_true = _atoms(true_dir)
    _, rho = _atoms(floor_dir)
    deck_true, deck = read_manifest(true_dir)["deck"], read_manifest(floor_dir)["deck"]
    rho0 = deck_true["density_scaled"]
    assert np.all(rho_true == rho0) and deck_true["floor_radius"] == pytest.approx(r.min())
    small = r < r.mean()
    assert 0.2 < small.mean() < 0.8
    np.testing.assert_allclose(rho[small] * r[small] ** 3, rho0 * r.mean() ** 3, rtol=1e-6)
    assert np.all(rho[~small] == rho0)
    assert deck["floor_radius"] == pytest.approx(r.mean())
    assert deck["dt"] / deck_true["dt"] == pytest.approx(r.mean() / r.min(), rel=1e-6)
    # the bonds' damping: a fraction of critical for the raised masses (none lower, some higher)
    gn_true = pd.read_csv(true_dir / BOND_TYPES)["gn"].to_numpy()
    gn = pd.read_csv(floor_dir / BOND_TYPES)["gn"].to_numpy()
    assert np.all(gn >= gn_true * (1 - 1e-9)) and np.any(gn > gn_true * 1.01)
    # a half floor: the lightest sphere weighs half a mean sphere
    half = read_manifest(render(small_config("loading.mass_floor=0.5"), tmp_path / "half"))["deck"]
    assert half["floor_radius"] == pytest.approx(max(r.min(), 0.5 ** (1 / 3) * r.mean()))
    # the cost estimate runs the same longer step: fewer steps by smallest / mean radius (1 − spread)
    cfg, floored = small_config(), small_config("loading.mass_floor=1")
    steps_true, _ = crush_seconds(cfg, 300, 0.4e-3, 8e-3)
    steps_floor, _ = crush_seconds(floored, 300, 0.4e-3, 8e-3)
    assert steps_floor / steps_true == pytest.approx(1 - cfg.packing.radius_spread)
    # a floor outside 0-1 is refused with the field named
    with pytest.raises(ConfigError, match="loading.mass_floor"):
        small_config("loading.mass_floor=1.5")
