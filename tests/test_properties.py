"""Property-based tests of the configuration model and of deck safety (Hypothesis).

Guarantees checked here (see docs/guarantees.md):

* every malformed value of every field (wrong type, NaN, ±inf, out of range, unknown key, wrong
  unit suffix, absurd resolution) is refused with a ConfigError naming the field's dotted path and,
  for range errors, the violated bound, before anything is written;
* every configuration sampled from the documented "sensible" domain renders a deck, and LAMMPS
  accepts the deck (a zero-step run of it);
* no string, in any field or ``--set`` key or value, reaches a deck as text: it is refused, or it
  becomes a number/choice; decks only hold the template's commands and words, and run directories
  stay inside the output root.

The fields are read from the pydantic model itself, so a field added later is covered (and must be
range-checked: ``test_every_numeric_field_has_finite_bounds``).  Examples are derandomised and no
example database is written, so CI is deterministic; set ``CRUSHGEN_HYPOTHESIS_EXPLORE=1`` to draw
fresh examples (and more of them) locally.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import string
import subprocess
import sys
import tempfile
import tomllib
import typing
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import annotated_types as at
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from crushgen.config import SIZE_CLASSES, ConfigError, CrushConfig, load_config
from crushgen.generator.deck import render, run_dir_name
from crushgen.store import DECK, MANIFEST
from crushgen.units import UNITS, to_si

TEMPLATE = Path(__file__).parents[1] / "src/crushgen/templates/in.crush.j2"
EXPLORE = bool(os.environ.get("CRUSHGEN_HYPOTHESIS_EXPLORE"))
CI = settings(
    database=None,  # writes no .hypothesis/ directory into the work tree
    deadline=None,
    derandomize=not EXPLORE,
    max_examples=600 if EXPLORE else 150,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large],
)


# ------------------------------------------------------------------ the fields, read from the model


@dataclass(frozen=True)
class Leaf:
    path: str  # dotted path, as in --set
    kind: str  # "int", "float" or "enum"
    dimension: str | None  # key of crushgen.units.UNITS when the field takes a unit suffix
    optional: bool
    lower: tuple[float, bool] | None  # (bound, inclusive)
    upper: tuple[float, bool] | None
    choices: tuple[str, ...]
    default: typing.Any

    @property
    def section(self) -> str:
        return self.path.rpartition(".")[0]

    def in_range(self, v: float) -> bool:
        lo, hi = self.lower, self.upper
        return (lo is None or (v >= lo[0] if lo[1] else v > lo[0])) and (
            hi is None or (v <= hi[0] if hi[1] else v < hi[0])
        )


def _dimension(meta: list) -> str | None:
    for m in meta:
        for cell in getattr(getattr(m, "func", None), "__closure__", None) or ():
            if isinstance(cell.cell_contents, str) and cell.cell_contents in UNITS:
                return cell.cell_contents
    return None


def _leaves(model: type[BaseModel] = CrushConfig, prefix: str = "") -> list[Leaf]:
    out = []
    for name, f in model.model_fields.items():
        ann = f.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            out += _leaves(ann, f"{prefix}{name}.")
            continue
        meta = list(f.metadata)
        args = typing.get_args(ann)
        optional = type(None) in args
        if optional:
            ann = next(a for a in args if a is not type(None))
        if typing.get_origin(ann) is typing.Annotated:
            ann, *extra = typing.get_args(ann)
            meta += extra
        lower = upper = None
        for m in meta:
            if isinstance(m, at.Gt):
                lower = (m.gt, False)
            elif isinstance(m, at.Ge):
                lower = (m.ge, True)
            elif isinstance(m, at.Lt):
                upper = (m.lt, False)
            elif isinstance(m, at.Le):
                upper = (m.le, True)
        if isinstance(ann, type) and issubclass(ann, Enum):
            kind, choices = "enum", tuple(e.value for e in ann)
        elif typing.get_origin(ann) is typing.Literal:  # a choice written as Literal["a", "b"]
            kind, choices = "enum", typing.get_args(ann)
        elif typing.get_origin(ann) is dict:  # a value per sieve class, e.g. bonds.class_porosity
            kind, choices = "table", tuple(SIZE_CLASSES)
        else:
            kind, choices = ("int" if ann is int else "float"), ()
        default = f.default.value if isinstance(f.default, Enum) else f.default
        out.append(Leaf(prefix + name, kind, _dimension(meta), optional, lower, upper, choices, default))
    return out


LEAVES = _leaves()
NUMERIC = [leaf for leaf in LEAVES if leaf.kind not in ("enum", "table")]
SECTIONS = sorted({leaf.section for leaf in LEAVES})  # "" is the top level


def toml_literal(value: typing.Any) -> str:
    """``value`` written as a TOML literal (what --set and config files parse)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_literal(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def nested(path: str, value: typing.Any) -> dict:
    tree: dict = {}
    node = tree
    *sections, key = path.split(".")
    for s in sections:
        node = node.setdefault(s, {})
    node[key] = value
    return tree


CHANNELS = ("set", "file", "base")


def load_via(channel: str, path: str, literal: str, tmp: Path, extra: list[str] = ()) -> CrushConfig:
    """load_config with ``path = literal`` given as a --set override, in a TOML file, or as a ``base`` dict."""
    if channel == "set":
        return load_config(overrides=[f"{path}={literal}", *extra])
    if channel == "file":
        *sections, key = path.split(".")
        head = f"[{'.'.join(sections)}]\n" if sections else ""
        cfg_file = tmp / "config.toml"
        cfg_file.write_text(f"{head}{key} = {literal}\n")
        return load_config(cfg_file, list(extra))
    value = tomllib.loads(f"v = {literal}")["v"]
    return load_config(base=nested(path, value), overrides=list(extra))


def names_field(message: str, path: str) -> bool:
    return re.search(rf"(?<![\w.]){re.escape(path)}(?![\w])", message) is not None


def assert_refused(path: str, literal: str, channel: str, bound: str | None = None) -> str:
    """``path = literal`` is refused with a ConfigError naming ``path`` (and ``bound``), before anything is written."""
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        out = tmp / "out"
        with pytest.raises(ConfigError) as info:
            render(load_via(channel, path, literal, tmp), out)
        assert not out.exists(), f"{out} was created for a refused configuration"
    msg = str(info.value)
    assert names_field(msg, path), f"the message does not name {path}: {msg}"
    if bound is not None:
        assert "valid range" in msg and bound in msg, f"the message does not state the range ({bound}): {msg}"
    assert "Traceback" not in msg
    return msg


def bound_text(op: str, value: float) -> str:
    return f"{op} {value}"


# ----------------------------------------------------------------------- the model's own invariants


def test_every_numeric_field_has_finite_bounds():
    """Every number that can reach a deck is range-checked on both sides (no unbounded field)."""
    assert len(LEAVES) >= 40
    for leaf in NUMERIC:
        assert leaf.lower is not None and leaf.upper is not None, f"{leaf.path} has no range"
        assert math.isfinite(leaf.lower[0]) and math.isfinite(leaf.upper[0]), leaf.path
    dims = {leaf.path: leaf.dimension for leaf in LEAVES if leaf.dimension}
    assert dims["bonds.weibull_scale"] == "pressure" and dims["packing.sphere_radius"] == "length"
    assert dims["run.timeout"] == "time" and dims["run.stall_timeout"] == "time"


# --------------------------------------------------------------------------- malformed values


def _out_of_range(leaf: Leaf) -> st.SearchStrategy[tuple[float, str]]:
    """(value in SI, the bound it violates as the message states it)."""
    options = []
    if leaf.lower is not None:
        b, inclusive = leaf.lower
        op = "ge" if inclusive else "gt"
        if leaf.kind == "int":
            top = math.ceil(b) - 1 if inclusive else math.floor(b)
            options.append(st.integers(max_value=top, min_value=top - 2**70).map(lambda v, op=op, b=b: (v, bound_text(op, b))))
        else:
            options.append(
                st.floats(max_value=b, exclude_max=inclusive, min_value=-1e300).map(lambda v, op=op, b=b: (v, bound_text(op, b)))
            )
    if leaf.upper is not None:
        b, inclusive = leaf.upper
        op = "le" if inclusive else "lt"
        if leaf.kind == "int":
            low = math.floor(b) + 1 if inclusive else math.ceil(b)
            options.append(st.integers(min_value=low, max_value=low + 2**70).map(lambda v, op=op, b=b: (v, bound_text(op, b))))
        else:
            options.append(
                st.floats(min_value=b, exclude_min=inclusive, max_value=1e300).map(lambda v, op=op, b=b: (v, bound_text(op, b)))
            )
    return st.one_of(options)


def test_exact_exclusive_bounds_are_refused():
    """The bounds themselves of exclusive limits, and the README's example."""
    assert_refused("bonds.weibull_shape", "0.05", "set", "gt 0.05")
    assert_refused("grain.roughness", "0.6", "set", "lt 0.6")
    assert_refused("packing.spheres", "49", "set", "ge 50")
    assert_refused("seed", str(2**63), "set", f"lt {2**63}")
    assert_refused("grain.size", '"1 mm"', "file", "gt 0.001")
    assert_refused("grain.size", '"15 mm"', "set", "valid range 9-12 mm")  # inside the schema, outside the class


@CI
@given(data=st.data(), channel=st.sampled_from(CHANNELS))
def test_out_of_range_values_are_refused_naming_field_and_range(data, channel):
    leaf = data.draw(st.sampled_from(NUMERIC), label="field")
    value, bound = data.draw(_out_of_range(leaf), label="value")
    literal = toml_literal(value)
    if leaf.dimension and data.draw(st.booleans(), label="with unit"):
        suffix, factor = data.draw(st.sampled_from(sorted(UNITS[leaf.dimension].items())), label="unit")
        literal = json.dumps(f"{value / factor!r} {suffix}")
        converted = to_si(json.loads(literal), leaf.dimension)
        assume(math.isfinite(converted) and not leaf.in_range(converted))
    assert_refused(leaf.path, literal, channel, bound)


@CI
@given(
    leaf=st.sampled_from(NUMERIC),
    literal=st.sampled_from(["nan", "inf", "-inf", "+inf", "1e999", "-1e999", '"nan"', '"inf"', '"-inf"', '"NaN"',
                             '"Infinity"', '"1e999"', '"nan mm"', '"inf MPa"', '"1e999 m"']),
    channel=st.sampled_from(CHANNELS),
)
def test_nan_and_infinity_are_refused(leaf, literal, channel):
    assert_refused(leaf.path, literal, channel)


_NOT_A_NUMBER = st.text(alphabet=string.ascii_letters + string.punctuation + " ", min_size=0, max_size=12)


def _parses_as_number(s: str) -> bool:
    for parse in (float, lambda x: to_si(x, "length")):
        try:
            parse(s)
            return True
        except (ValueError, OverflowError):
            pass
    return False


def _wrong_type(leaf: Leaf) -> st.SearchStrategy[str]:
    """TOML literals of the wrong type for ``leaf``: bools, arrays, tables, dates, words."""
    words = _NOT_A_NUMBER.filter(lambda s: not _parses_as_number(s))
    common = st.one_of(
        st.sampled_from(["[]", "[1.0]", "[1, 2]", "{}", "{x = 1}", "1979-05-27", "1979-05-27T07:32:00Z", "07:32:00"]),
        st.lists(st.integers(0, 9), min_size=1, max_size=3).map(toml_literal),
    )
    if leaf.kind == "table":  # anything but a table of known classes and finite numbers
        bad_tables = ['{x = 1}', '{"6-10" = 0.01}', '{"9-12" = "a"}', '{"9-12" = true}', '{"9-12" = [1]}',
                      '{"9-12" = {a = 1}}', '{"9-12" = nan}', '{"9-12" = 0.9}', '{"9-12" = -0.1}']
        return st.one_of(st.sampled_from(["[]", "[1.0]", "1", "0.5", "true", "1979-05-27", *bad_tables]),
                         words.map(json.dumps))
    if leaf.kind == "enum":
        others = st.one_of(words, st.sampled_from([c.upper() for c in leaf.choices] + [c + " " for c in leaf.choices]))
        return st.one_of(common, st.sampled_from(["true", "false", "1", "0.5", "-1", "nan"]),
                         others.filter(lambda s: s not in leaf.choices).map(json.dumps))
    if leaf.kind == "int":
        # a number with a fractional part, written as a float or a string
        frac = st.floats(-1e6, 1e6).filter(lambda v: v != int(v)).map(lambda v: toml_literal(float(v)))
        return st.one_of(common, words.map(json.dumps), frac)
    return st.one_of(common, st.sampled_from(["true", "false"]), words.map(json.dumps))


@CI
@given(data=st.data(), channel=st.sampled_from(CHANNELS))
def test_wrong_types_are_refused(data, channel):
    leaf = data.draw(st.sampled_from(LEAVES), label="field")
    literal = data.draw(_wrong_type(leaf), label="value")
    if channel == "base":  # a Python dict holds JSON-like values only (load_config copies it through JSON)
        assume(not re.match(r"^\d{2}(\d{2}-|:)", literal))
    assert_refused(leaf.path, literal, channel)


#: suffixes that are no unit of any dimension, or that people might write by mistake
FOREIGN_UNITS = ["kg", "g", "N", "kN", "J", "K", "%", "MPa/s", "mm^2", "mm²", "m/s^2", "lb", "in", "ft", "psi",
                 "MM", "Mpa", "mpa", "mm/h", "rad", "deg", "°", "Hz", "x", "e", "m m", "mm;"]
ALL_UNITS = sorted({u for table in UNITS.values() for u in table} | set(FOREIGN_UNITS))


def test_wrong_unit_examples():
    msg = assert_refused("packing.sphere_radius", '"3 kg"', "set")
    assert "valid units: m, mm, um" in msg
    assert_refused("packing.sphere_radius", '"0.2 MPa"', "set")
    assert_refused("run.timeout", '"8 MPa"', "set")
    assert_refused("material.friction", '"0.1 mm"', "set")
    assert_refused("packing.spheres", '"100 mm"', "file")


@CI
@given(data=st.data(), channel=st.sampled_from(CHANNELS))
def test_wrong_unit_suffix_is_refused(data, channel):
    """"3 kg" for a length, "8 MPa" for a time, any unit for a dimensionless ratio or a count."""
    leaf = data.draw(st.sampled_from(NUMERIC), label="field")
    own = UNITS.get(leaf.dimension, {}) if leaf.dimension else {}
    suffix = data.draw(st.sampled_from([u for u in ALL_UNITS if u not in own]), label="unit")
    # a number that would be valid without the unit, so only the unit is wrong
    number = leaf.default if isinstance(leaf.default, (int, float)) and not isinstance(leaf.default, bool) else 1
    if not leaf.in_range(number):
        number = leaf.upper[0] if leaf.upper[1] else leaf.lower[0] if leaf.lower[1] else (leaf.lower[0] + leaf.upper[0]) / 2
    sep = data.draw(st.sampled_from(["", " ", "  "]), label="space")
    assert_refused(leaf.path, json.dumps(f"{number}{sep}{suffix}"), channel)


_KEY = st.text(alphabet=string.ascii_lowercase + string.digits + "_", min_size=1, max_size=14)


@CI
@given(section=st.sampled_from(SECTIONS), key=_KEY, channel=st.sampled_from(CHANNELS))
def test_unknown_keys_are_refused(section, key, channel):
    known = {leaf.path for leaf in LEAVES} | set(SECTIONS)
    path = f"{section}.{key}" if section else key
    assume(path not in known)
    msg = assert_refused(path, "1", channel)
    assert "unknown key" in msg


@pytest.mark.parametrize("override, named", [("grain.size_class.x=1", "grain.size_class"), ("packing.spheres.x=1", "packing.spheres"),
                                             ("bonds.x.y=1", "bonds.x"), ("grain=3", "grain"), ("grain=3", "grain")])
def test_value_below_a_field_is_refused(override, named, tmp_path):
    """A key under a number, a choice or an unknown key: refused, naming the field that holds it."""
    with pytest.raises(ConfigError) as info:
        render(load_config(overrides=[override]), tmp_path / "out")
    assert names_field(str(info.value), named)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("override", ["packing.spheres=200001", "packing.spheres=1000000000", "packing.max_iterations=10000000",
                                      "bonds.strength_types=1000000", "bonds.radius_types=100000", "grain.vertices=100000",
                                      "run.mpi_ranks=100000", 'packing.sphere_radius="1 um"'])
def test_absurd_resolution_is_refused(override, tmp_path):
    path, literal = override.split("=", 1)
    assert_refused(path, literal, "set", "valid range")


def test_absurd_radius_resolution_is_refused_before_packing():
    # only load_config is called: the grain is never built (it would exhaust memory)
    with pytest.raises(ConfigError, match="packing.sphere_radius"):
        load_config(overrides=['grain.size_class="18-21"', 'packing.resolution="radius"', 'packing.sphere_radius="2 um"'])


@pytest.mark.parametrize("path", ["bonds.weibull_scale", "material.friction"])
def test_integer_too_large_for_a_float_is_refused(path):
    with pytest.raises(ConfigError, match=re.escape(path)):
        load_config(overrides=[f"{path}={'1' * 400}"])


@pytest.mark.parametrize("path", ["seed", "bonds.strength_types", "bonds.radius_types", "run.mpi_ranks"])
def test_booleans_are_refused_for_counts(path):
    with pytest.raises(ConfigError, match=re.escape(path)):
        load_config(overrides=[f"{path}=true"])  # load only: an accepted value would build a 2,500-sphere grain


def test_set_value_spanning_lines_is_refused():
    with pytest.raises(ConfigError, match="bonds.weibull_shape"):
        load_config(overrides=["bonds.weibull_shape=2\n[bonds]\nweibull_scale=1"])


# ------------------------------------------------------------------- valid configurations render

#: The "sensible" domain sampled below: every field within its schema range, restricted where noted.
#: Numbers default to two decades either side of their default (log-uniform), clipped to the schema.
#: The restrictions keep each example fast (spheres, iterations), or keep it clear of corners of the
#: schema where a valid configuration is refused when rendered (spheres too large for a thin grain, a
#: deck needing more steps than LAMMPS reads: see test_schema_valid_configuration_renders_or_is_refused).
#: The combined draw must also give a crush LAMMPS can run (lammps_can_run, in valid_trees).
SENSIBLE: dict[str, st.SearchStrategy] = {
    "packing.resolution": st.just("count"),  # radius mode: see test_radius_resolution_renders
    "packing.packer": st.just("crushgen"),  # liggghts, an external engine: tests/test_liggghts_packer.py
    "packing.spheres": st.integers(50, 150),  # speed
    "packing.max_iterations": st.integers(1000, 4000),  # fewer: a loosely relaxed packing
    "grain.vertices": st.integers(16, 60),  # few vertices: thin, sharp grains whose spheres may not fit (refused)
    "grain.elongation": st.floats(0.6, 1.0),  # thin grains: spheres may not fit (refused with a ConfigError)
    "grain.flatness": st.floats(0.6, 1.0),
    "grain.roughness": st.floats(0.05, 0.59),
    "bonds.strength_types": st.integers(1, 256),  # speed: rendering costs ~0.6 ms per bond type (4096 x 64: minutes)
    "bonds.radius_types": st.integers(1, 8),
    "bonds.weibull_shape": st.floats(0.1, 50.0),  # t near its bound 0.05: strengths up to ~1e30 Pa
    "bonds.radius_multiplier": st.floats(0.01, 1.0),
    # slower platens need more steps per table row than LAMMPS reads (refused with a ConfigError)
    "loading.platen_speed": st.none() | st.floats(-4, 1).map(lambda e: 10.0**e),
    "loading.dump_interval": st.just(0.0) | st.floats(1e-5, 1e-2),
    "seed": st.integers(0, 2**63 - 1),
}


def _sensible(leaf: Leaf) -> st.SearchStrategy:
    if leaf.path in SENSIBLE:
        return SENSIBLE[leaf.path]
    if leaf.kind == "enum":
        return st.sampled_from(leaf.choices)
    if leaf.kind == "table":
        return st.sampled_from([{}, {size: 0.005 + 0.001 * i for i, size in enumerate(SIZE_CLASSES)}])
    lo, lo_in = leaf.lower
    hi, hi_in = leaf.upper
    if leaf.kind == "int":
        return st.integers(math.ceil(lo) if lo_in else math.floor(lo) + 1, math.floor(hi) if hi_in else math.ceil(hi) - 1)
    if leaf.path == "grain.size":
        return st.none()  # drawn against the class in valid_trees
    d = float(leaf.default)
    a, b = max(lo, d / 100), min(hi, d * 100)
    if a == lo and not lo_in:
        a = math.nextafter(a, math.inf)
    if b == hi and not hi_in:
        b = math.nextafter(b, -math.inf)
    if a <= 0:
        return st.floats(a, b)
    return st.floats(math.log10(a), math.log10(b)).map(lambda e, a=a, b=b: min(max(10.0**e, a), b))


@st.composite
def valid_trees(draw) -> dict:
    tree: dict = {}
    for leaf in LEAVES:
        value = draw(_sensible(leaf))
        if value is None:
            continue
        if leaf.dimension and isinstance(value, float) and draw(st.booleans()):
            suffix, factor = draw(st.sampled_from(sorted(UNITS[leaf.dimension].items())))
            text = f"{value / factor!r} {suffix}"
            if leaf.in_range(to_si(text, leaf.dimension)):
                value = text
        node = tree
        *sections, key = leaf.path.split(".")
        for s in sections:
            node = node.setdefault(s, {})
        node[key] = value
    _end_the_intact_phase_first(tree.get("loading", {}))
    klass = tree["grain"]["size_class"]
    if draw(st.booleans()):
        lo, hi = (float(x) * 1e-3 for x in klass.split("-"))
        tree["grain"]["size"] = draw(st.floats(lo, hi))
    assume(lammps_can_run(tree))
    return tree


def _end_the_intact_phase_first(loading: dict) -> None:
    """Fields drawn one by one can break the one cross-field rule of the loading: a fast intact phase
    must end (intact_broken) before the stop rule or the post-peak speed-up can act; keep it below them,
    or switch the phase off where no share can be (a stop rule needing no broken bond)."""
    if loading.get("intact_speedup", 1.0) <= 1.0:
        return
    limits = [loading.get("stop_broken", 0.02)]
    if loading.get("post_peak_speedup", 1.0) > 1.0:
        limits.append(loading.get("post_peak_broken", 0.1))
    if min(limits) <= 0.0:
        loading["intact_speedup"] = 1.0
    elif loading.get("intact_broken", 0.005) >= min(limits):
        loading["intact_broken"] = min(limits) / 2


#: LAMMPS reads step intervals (thermo, fix print, dump, run N) as 32-bit integers
LAMMPS_INT = 2**31 - 1


def lammps_can_run(tree: dict) -> bool:
    """The crush's step counts fit LAMMPS: steps between table rows, per stop-rule chunk (0.25 % of the
    gap) and between dumps stay below 2^31 (LAMMPS refuses a larger one, "Integer ... out of range").

    Drawn independently, the stiffness, strength, time-step and speed fields can combine into a platen
    that moves 1e-15 m per step (a crush of 1e11 steps); render refuses those with a ConfigError
    (test_schema_valid_configuration_renders_or_is_refused). Estimated here from the polyhedron and the
    mean sphere radius, with a margin of 4 for the radius spread and the final shrink of the radii.
    """
    from crushgen.generator.geometry import make_polyhedron
    from crushgen.generator.grain import streams
    from crushgen.generator.micro import critical_timestep
    from crushgen.generator.packing import sphere_count_and_radius

    cfg = load_config(base=tree)
    poly = make_polyhedron(cfg.grain, streams(cfg.seed)["geometry"])
    _, r = sphere_count_and_radius(cfg.packing, poly.volume)
    ld = cfg.loading
    dt = ld.timestep_factor * critical_timestep(cfg.material, r * (1 - cfg.packing.radius_spread), cfg.material.density * ld.density_scale)
    step_travel = cfg.platen_speed() * dt
    gap = float(poly.extent[2])
    longest = max(ld.output_interval, 0.0025 * gap, min(ld.dump_interval, ld.max_travel * gap))
    return 4 * longest / step_travel < LAMMPS_INT


def commands(text: str) -> set[str]:
    return {line.split()[0] for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")}


TEMPLATE_TEXT = TEMPLATE.read_text()
TEMPLATE_COMMANDS = {c for c in commands(TEMPLATE_TEXT) if not c.startswith("{")}
TEMPLATE_WORDS = set(re.findall(r"[A-Za-z_/][\w/]*", TEMPLATE_TEXT))


def assert_safe_deck(run_dir: Path, out_root: Path, cfg: CrushConfig) -> None:
    """The deck holds only the template's commands and words; the run directory is a child of the root."""
    deck = (run_dir / DECK).read_text()
    assert commands(deck) <= TEMPLATE_COMMANDS
    assert not {"shell", "include", "python", "fix_modify"} & commands(deck)
    assert set(re.findall(r"[A-Za-z_/][\w/]*", deck)) - TEMPLATE_WORDS <= {"e"}  # 1e-05
    assert run_dir.resolve().parent == out_root.resolve()
    assert run_dir.name == run_dir_name(cfg)
    assert [p.name for p in out_root.iterdir()] == [run_dir.name]  # nothing else, no temporary left
    manifest = json.loads((run_dir / MANIFEST).read_text())
    assert manifest["digest"] == cfg.digest()


@settings(CI, max_examples=40 if EXPLORE else 12)
@given(tree=valid_trees())
def test_valid_configurations_render_a_deck(tree):
    cfg = load_config(base=tree)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        run_dir = render(cfg, out)
        assert_safe_deck(run_dir, out, cfg)
        assert render(cfg, out) == run_dir  # idempotent


def test_radius_resolution_renders(tmp_path):
    cfg = load_config(overrides=['grain.size_class="6-9"', 'packing.resolution="radius"', 'packing.sphere_radius="0.7 mm"'])
    run_dir = render(cfg, tmp_path)
    assert 50 <= json.loads((run_dir / MANIFEST).read_text())["grain"]["spheres"] <= 400
    assert_safe_deck(run_dir, tmp_path, cfg)


def zero_step_check(run_dir: Path, engine, scratch: Path) -> str:
    """Run a copy of the deck with every ``run N`` set to ``run 0``: LAMMPS reads and sets up everything.

    ``-skiprun`` cannot be used: the deck's stop rule evaluates computes between runs, which LAMMPS
    refuses before a first real run ("compute cannot be invoked before initialization by a run").
    """
    work = scratch / "check"
    shutil.copytree(run_dir, work)
    # every run, the stop-rule loop's ``run ${chunk_steps}`` too: a slow sampled platen makes a chunk of
    # hundreds of millions of steps, which a check of the deck must not run
    deck = re.sub(r"^(run\s+)(\d+|\$\{chunk_steps\})", r"\g<1>0", (work / DECK).read_text(), flags=re.M)
    (work / "in.check").write_text(deck)
    proc = subprocess.run(
        [str(engine.path), "-in", "in.check", "-log", "log.check", "-screen", "screen.check", "-nocite"],
        cwd=work, env=engine.environment(), capture_output=True, text=True, timeout=300,
    )
    log = (work / "log.check").read_text(errors="replace") if (work / "log.check").exists() else ""
    errors = [line for line in log.splitlines() if line.startswith("ERROR")]
    assert proc.returncode == 0 and not errors, f"LAMMPS refused the deck: {errors or proc.stderr[-2000:]}"
    assert "CRUSHGEN_DONE" in log  # the whole deck was read, its loop included
    return log


@pytest.mark.lammps
@settings(CI, max_examples=12 if EXPLORE else 4)
@given(tree=valid_trees())
def test_lammps_accepts_sampled_decks(tree, engine):
    cfg = load_config(base=tree)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        run_dir = render(cfg, out)
        log = zero_step_check(run_dir, engine, Path(tmp))
        assert f"{json.loads((run_dir / MANIFEST).read_text())['grain']['bonds']} bonds" in log


# corners of the schema found by sampling its full range, where render used to crash with a raw
# exception (or never end); each now renders or is refused with a ConfigError naming the fields

SMALL = ['grain.size_class="6-9"', "packing.spheres=60"]
SCHEMA_VALID_BUT_BROKEN = [
    pytest.param([*SMALL, "bonds.weibull_scale=1e-300"], id="weibull_scale=1e-300: OverflowError at deck.py:82"),
    pytest.param([*SMALL, "bonds.weibull_shape=0.001"], id="weibull_shape=0.001: inf in the deck"),
    pytest.param([*SMALL, "bonds.radius_multiplier=1e-300"], id="radius_multiplier=1e-300: nan in the deck"),
    pytest.param([*SMALL, "loading.platen_speed=5e-324"], id="platen_speed=5e-324: ZeroDivisionError at deck.py:82"),
    pytest.param(["seed=13830", "grain.elongation=0.6", "grain.flatness=0.5361313636518339", "packing.spheres=91",
                  "packing.solid_fraction=0.6313832022809985", "packing.max_iterations=290"],
                 id="packing diverges: positions ~1e127 m, cKDTree ValueError"),
    pytest.param([*SMALL, "grain.elongation=0.2000001", "grain.flatness=0.2000001"],
                 id="thin grain: packing._random_inside never ends"),
    # the lowest values of the bounds that replaced the ones above, and a sharp grain of 8 vertices
    pytest.param([*SMALL, "bonds.weibull_scale=1e3", "bonds.strength_scale=1e-3", "loading.quasi_static_number=1e-6"],
                 id="weakest bonds at the slowest quasi-static speed: too many steps for LAMMPS"),
    pytest.param([*SMALL, "bonds.weibull_shape=0.0500001"], id="weibull_shape at its bound"),
    pytest.param([*SMALL, "bonds.radius_multiplier=1e-3"], id="radius_multiplier at its bound"),
    pytest.param([*SMALL, "loading.platen_speed=1e-9"], id="platen_speed at its bound"),
    pytest.param([*SMALL, "grain.vertices=8"], id="8 vertices: packing diverged"),
]


@pytest.mark.parametrize("overrides", SCHEMA_VALID_BUT_BROKEN)
def test_schema_valid_configuration_renders_or_is_refused(overrides, tmp_path):
    code = (
        "import sys, json, warnings; warnings.simplefilter('ignore')\n"
        "from crushgen.config import load_config, ConfigError\n"
        "from crushgen.generator.deck import render\n"
        "try:\n"
        f"    render(load_config(overrides={overrides!r}), sys.argv[1])\n"
        "except ConfigError as e:\n"
        "    print('refused:', e); sys.exit(0)\n"
    )
    try:
        proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "out")], capture_output=True, text=True, timeout=15)
    except subprocess.TimeoutExpired:
        pytest.fail("render did not finish within 15 s")
    assert proc.returncode == 0, proc.stderr[-1500:]


# --------------------------------------------------------------------------- adversarial strings

EVIL_PIECES = ["\n", "\r\n", "\r", "\t", " ", "shell", "include", "python", "jump SELF", "label", "print", "variable",
               "$(", ")", "${", "}", "`", "'", '"', "\\", ";", "&&", "|", "#", "../", "..", "/", "/etc/passwd", "rm -rf /",
               "{{", "}}", "{%", "%}", "v_x", "1", "0.5", "1e5", "-", ".", "mm", "MPa", "=", "[", "]", "\x00", "\x1b",
               "é", "µm", "\u2028"]
EVIL = st.lists(st.sampled_from(EVIL_PIECES), min_size=1, max_size=8).map("".join)


def _accepted_value_is_plain(cfg: CrushConfig, leaf: Leaf) -> None:
    node: typing.Any = cfg
    for key in leaf.path.split("."):
        node = getattr(node, key)
    if leaf.kind == "enum":
        value = node.value if isinstance(node, Enum) else node  # an Enum member, or a str of a Literal
        assert isinstance(value, str) and value in leaf.choices
    elif leaf.kind == "table":
        assert isinstance(node, dict) and set(node) <= set(SIZE_CLASSES)
        assert all(isinstance(v, float) and math.isfinite(v) for v in node.values())
    else:
        assert node is None or (isinstance(node, (int, float)) and not isinstance(node, bool) and math.isfinite(node))


@CI
@given(leaf=st.sampled_from(LEAVES), evil=EVIL, channel=st.sampled_from(("set", "set-bare", "file", "base")))
@example(leaf=LEAVES[0], evil="1\nshell rm -rf /", channel="set-bare")
def test_strings_in_any_field_are_refused_or_become_numbers(leaf, evil, channel):
    """Every field, every channel: a string is refused, or (a number with spaces, say) becomes a number."""
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        out = tmp / "a" / "out"
        small = ['grain.size_class="6-9"', "packing.spheres=60"]
        small = [s for s in small if not s.startswith(leaf.path + "=")]
        try:
            if channel == "set-bare":  # as typed on a command line: --set key=<raw text>
                cfg = load_config(overrides=[*small, f"{leaf.path}={evil}"])
            elif channel == "base":
                cfg = load_config(base=nested(leaf.path, evil), overrides=small)
            else:
                cfg = load_via(channel, leaf.path, json.dumps(evil), tmp, small)
        except ConfigError as exc:
            msg = str(exc)
            assert names_field(msg, leaf.path) or (channel == "file" and "not valid TOML" in msg), msg
            assert not out.exists()
            return
        _accepted_value_is_plain(cfg, leaf)
        if cfg.packing.spheres > 200 or cfg.packing.max_iterations > 20000:
            return  # accepted as a (large) number: nothing textual reached the model; too slow to render here
        run_dir = render(cfg, out)
        assert_safe_deck(run_dir, out, cfg)
        created = {p.relative_to(tmp).parts[:3] for p in tmp.rglob("*")}
        assert created <= {("a",), ("a", "out"), ("a", "out", run_dir.name), ("config.toml",)}


@CI
@given(key=EVIL, value=st.one_of(EVIL, st.just("1")))
@example(key="../../etc/passwd", value="1")
@example(key="grain.size_class\nshell ls", value='"6-9"')
@example(key="", value="1")
def test_evil_set_keys_are_refused(key, value):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        with pytest.raises(ConfigError):
            render(load_config(overrides=[f"{key}={value}"]), out)
        assert not out.exists()


@pytest.mark.parametrize("evil", ["1\nshell touch /tmp/crushgen-pwned", "$(touch /tmp/crushgen-pwned)", "`id`",
                                  "include /etc/passwd", "'; shell ls", "../../../etc", '6-9"\nshell ls'])
def test_cli_set_values_are_refused_cleanly(evil, tmp_path):
    """Through the real command line: exit code 2, an 'error:' line naming the field, no traceback, nothing written."""
    from typer.testing import CliRunner

    from crushgen.cli import app

    out = tmp_path / "out"
    for field in ("material.friction", "grain.size_class", "packing.spheres"):
        result = CliRunner().invoke(app, ["render", "--out", str(out), "--set", f"{field}={evil}"])
        text = result.output
        assert result.exit_code == 2, text
        assert "error:" in text and field in text and "Traceback" not in text
        assert not out.exists()
    result = CliRunner().invoke(app, ["sweep", "--out", str(out), "--sizes", evil, "--grains", "1"])
    assert result.exit_code == 2 and not out.exists()
    assert not Path("/tmp/crushgen-pwned").exists()
