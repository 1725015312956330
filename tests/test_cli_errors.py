"""One error path for the command line: every bad input is an ``error:`` line, never a traceback.

Markup, huge integers, odd digits and bad paths are fed to every command; the answer is exit
code 2 (3 for the engine) with one line naming the field or the path, and the user's text is
printed as it is (rich markup in it is neither interpreted nor allowed to crash the printer).
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from crushgen.cli import app
from crushgen.runs.engine import candidates
from crushgen.store import RESULTS, SPEC

from .test_properties import LEAVES

CI = settings(database=None, deadline=None, derandomize=True, max_examples=150,
              suppress_health_check=[HealthCheck.too_slow])

#: values that broke the printer or the parser: rich markup, huge integers, digits that are not ASCII
PAYLOADS = [
    "[/]", "[red]8 MPa", "[bold]1[/bold]", "[link=file:///etc/passwd]x[/link]", "a[/]b", "[/red]",
    "9" * 5000, "-" + "9" * 4400, '"' + "9" * 5000 + '"', "1" + "0" * 400 + ".5",
    '"１２"', '"٣"', '"1_5"', "1_5", '"nan"', '"inf"', '"-inf"', '"1e999"', '"0x10"', '""',
]
SMALL = ["--set", 'grain.size_class="6-9"', "--set", "packing.spheres=50"]


def invoke(*args: str, **kw):
    result = CliRunner().invoke(app, [str(a) for a in args], **kw)
    return result, result.output


def assert_error_line(result, text: str, code: int = 2, *needles: str) -> None:
    assert result.exit_code == code, text
    assert text.startswith("error: ") or "\nerror: " in text, text
    assert "Traceback" not in text and not isinstance(result.exception, (ValueError, OSError, KeyError)), text
    for needle in needles:
        assert needle in text.replace("\n", ""), (needle, text)


@pytest.mark.parametrize("payload", PAYLOADS, ids=range(len(PAYLOADS)))
def test_every_field_refuses_markup_huge_integers_and_odd_digits(payload):
    """Each of the configuration's fields, each payload: an error line naming the field, the text as given."""
    for leaf in LEAVES:
        result, text = invoke("show-config", "--set", f"{leaf.path}={payload}")
        assert_error_line(result, text, 2, leaf.path)
        if payload.startswith("[") and leaf.kind != "enum":
            assert payload[:8] in text  # printed literally, not read as markup


@CI
@given(text=st.text(alphabet=st.sampled_from("[]/red bold0123456789.e-_ MPa\u0663\uff11\"'=\\"), max_size=30))
def test_any_bracketed_text_in_a_value_is_printed_not_interpreted(text):
    for field in ("bonds.weibull_scale", "grain.seating", "packing.spheres"):
        result, out = invoke("show-config", "--set", f"{field}={text}")
        assert result.exit_code in (0, 2), out
        assert "Traceback" not in out and result.exception is None or isinstance(result.exception, SystemExit), out


def test_a_false_unit_message_is_not_printed():
    result, text = invoke("show-config", "--set", 'bonds.weibull_scale="[red]8 MPa"')
    assert_error_line(result, text, 2, "'[red]8 MPa'", "bonds.weibull_scale")


@pytest.mark.parametrize("value, reason", [("1_5", "without '_'"), ('"1_5"', "'1_5'"), ('"１"', "ASCII digits"),
                                           ('"nan"', "nan, inf"), ("nan", "finite")])
def test_numbers_are_read_as_written(value, reason):
    result, text = invoke("show-config", "--set", f"bonds.weibull_shape={value}")
    assert_error_line(result, text, 2, "bonds.weibull_shape", reason)
    assert "≤ 50" not in text and "less than or equal to 50" not in text


@pytest.fixture
def odd_files(tmp_path):
    """A file, a folder, a non-UTF-8 file, a device, a path under a file."""
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00weibull")
    return {"file": plain, "folder": folder, "binary": binary, "device": Path("/dev/zero"),
            "under-a-file": plain / "below", "markup": tmp_path / "[/]nothing[red]"}


@pytest.mark.parametrize("kind", ["folder", "binary", "device", "under-a-file", "markup"])
def test_bad_configuration_and_profile_files(odd_files, kind):
    path = odd_files[kind]
    for command in ("show-config", "render"):
        start = time.monotonic()
        result, text = invoke(command, "--config", path)
        assert_error_line(result, text, 2, str(path))
        assert time.monotonic() - start < 30  # /dev/zero is refused, not read for ever
    result, text = invoke("render", "--profile", path, *SMALL)
    assert_error_line(result, text, 2)


@pytest.mark.parametrize("kind", ["file", "under-a-file", "unwritable"])
def test_sweep_out_that_cannot_be_a_folder(odd_files, kind, tmp_path):
    out = Path("/proc/crushgen-cannot-write-here") if kind == "unwritable" else odd_files[kind]
    result, text = invoke("sweep", "--out", out, "--sizes", "6-9", "--grains", "1", *SMALL)
    assert_error_line(result, text, 2, str(out))


@pytest.mark.parametrize("kind", ["file", "under-a-file", "markup"])
def test_render_and_crush_out_that_cannot_be_written(odd_files, kind):
    out = odd_files[kind]
    for command in ("render", "crush"):
        result, text = invoke(command, "--out", out, *SMALL)
        if kind == "markup":  # a strange but valid folder name: written, and printed as it is
            assert result.exit_code == 0 if command == "render" else True, text
            assert str(out) in text.replace("\n", "")
            break
        assert_error_line(result, text, 2, str(out))


@pytest.mark.parametrize("damage", ["corrupt", "no run_dir"])
def test_a_damaged_results_table_is_refused_before_anything_is_written(tmp_path, damage):
    out = tmp_path / "sweep"
    out.mkdir()
    if damage == "corrupt":
        (out / RESULTS).write_bytes(b"PAR1" + os.urandom(200))
    else:
        pd.DataFrame({"digest": ["a"], "size_class": ["6-9"], "sigma": [1.0]}).to_parquet(out / RESULTS)
    result, text = invoke("sweep", "--out", out, "--sizes", "6-9", "--grains", "1", *SMALL)
    assert_error_line(result, text, 2, str(out / RESULTS))
    assert not (out / SPEC).exists() and not (out / "runs").exists()
    result, text = invoke("report", out)
    assert_error_line(result, text, 2, str(out / RESULTS))


def test_an_unreachable_scheduler_is_an_engine_error(tmp_path):
    start = time.monotonic()
    result, text = invoke("sweep", "--out", tmp_path / "s", "--sizes", "6-9", "--grains", "1",
                          "--scheduler", "tcp://127.0.0.1:1", *SMALL)
    assert_error_line(result, text, 3, "tcp://127.0.0.1:1", "no Dask scheduler answered")
    assert time.monotonic() - start < 60


def test_paths_that_are_not_what_a_command_reads(odd_files, tmp_path):
    dump = tmp_path / "dump.atoms"
    dump.write_text("ITEM: TIMESTEP\n0\n")
    folder, markup, binary = odd_files["folder"], odd_files["markup"], odd_files["binary"]
    for args, named in ((["export", dump], dump), (["export", folder], folder), (["run", dump], dump),
                        (["run", markup], markup), (["upgrade", markup], markup), (["upgrade", folder], folder),
                        (["report", odd_files["file"]], odd_files["file"]), (["report", markup], markup),
                        (["inspect", markup], markup), (["diagnose", "gap", folder, "qiu2023"], folder),
                        (["diagnose", "gap", markup, binary], binary)):
        result, text = invoke(*args)
        assert_error_line(result, text, 2, str(named))


@pytest.mark.lammps
def test_a_frame_the_dump_does_not_have(small_dumped_crush):
    run_dir = small_dumped_crush
    for frame in ("99", "-99"):
        for extra in ([], ["--json"]):
            result, text = invoke("inspect", run_dir, "--frame", frame, *extra)
            assert_error_line(result, text, 2, f"frame {frame}: out of range", "valid: 0 to")


@pytest.fixture(scope="module")
def small_dumped_crush(tmp_path_factory):
    from crushgen.config import load_config
    from crushgen.generator.deck import render
    from crushgen.runs.launch import run_lammps

    cfg = load_config(overrides=['grain.size_class="6-9"', "packing.spheres=100", "bonds.strength_scale=20",
                                 "loading.dump_interval=1e-4"])
    run_dir = render(cfg, tmp_path_factory.mktemp("dumped"))
    run_lammps(run_dir)
    return run_dir


def test_an_engine_given_as_a_relative_path_keeps_it(tmp_path, monkeypatch):
    fake = tmp_path / "fake.sh"
    fake.write_text("#!/bin/sh\necho fake\n")
    fake.chmod(0o755)
    monkeypatch.chdir(tmp_path)
    assert candidates("./fake.sh")[0].path == fake
    result, text = invoke("doctor", "--lmp", "./fake.sh")
    assert_error_line(result, text, 3, str(fake))
    if shutil.which("lmp") is None:  # a bare name is looked up on PATH, else taken from here
        assert candidates("fake.sh")[0].path == fake


def test_inspect_on_a_foreign_dump_without_radius_names_the_missing_column(tmp_path):
    """LAMMPS's default `dump atom` (id type xs ys zs) has no radius: the CLI says so, not just the header."""
    dump = tmp_path / "atomDump"
    dump.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\n"
                    "ITEM: ATOMS id type xs ys zs\n1 1 0.1 0.1 0.1\n2 1 0.5 0.5 0.5\n")
    for extra in ([], ["--json"]):
        result, text = invoke("inspect", dump, *extra)
        assert_error_line(result, text, 2, "missing required column(s): radius (or diameter)", "id type xs ys zs")
    ok = tmp_path / "good.dump"
    ok.write_text(dump.read_text().replace("id type xs ys zs", "id type xs ys zs radius")
                  .replace("0.1 0.1 0.1", "0.1 0.1 0.1 0.01").replace("0.5 0.5 0.5", "0.5 0.5 0.5 0.01"))
    result, text = invoke("inspect", ok, "--json")
    assert result.exit_code == 0 and '"coordinates": "scaled"' in text, text


@pytest.mark.parametrize("start, message", [("strength_scale=1e9", "valid range 0.001-10000"),
                                            ("youngs=3", "one of the fitted parameters (strength_scale)"),
                                            ("strength_scale=nan", "cannot read 'nan' as a number"),
                                            ("strength_scale", "expected NAME=VALUE")])
def test_a_bad_calibration_start_is_refused_before_anything_runs(tmp_path, start, message):
    out = tmp_path / "cal"
    result, text = invoke("calibrate", "--start", start, "--out", out)
    assert_error_line(result, text, 2, f"--start", message)
    assert not out.exists()


def test_calibration_start_values_are_read_for_the_fit():
    from crushgen.calibrate.fit import start_values

    assert start_values(["strength_scale=14.542"], ["strength_scale", "stiffness_scale"]) == {"strength_scale": 14.542}
    assert start_values([], ["strength_scale"]) == {}
