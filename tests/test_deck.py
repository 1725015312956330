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
