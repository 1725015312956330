"""Sweep report: files, tables against the study, figures, and the damaged sweeps it must survive.

One real sweep (2 classes x 4 tiny grains, ~1 min of LAMMPS) is built once for
the module; every damaged variant is a copy of its tables, so LAMMPS runs once.
"""

from __future__ import annotations

import json
import re
import shutil
import struct
from pathlib import Path

import pandas as pd
import pytest

from crushgen.analysis.report import FIGURES, GRAINS_CSV, write_report
from crushgen.analysis.weibull import class_table

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SIZES = ["6-9", "12-15"]
GRAINS = 4


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    from crushgen.runs.sweep import SweepSpec, run_sweep

    root = tmp_path_factory.mktemp("report_sweep")
    spec = SweepSpec(sizes=SIZES, grains=GRAINS, seed=2, overrides=["packing.spheres=150", "bonds.strength_scale=20"])
    run_sweep(root, spec, workers=2)
    return root


@pytest.fixture(scope="module")
def report(sweep) -> Path:
    return write_report(sweep)


def results_of(root: Path) -> pd.DataFrame:
    return pd.read_parquet(root / "results.parquet")


def derived_sweep(sweep: Path, dest: Path, results: pd.DataFrame, failures: pd.DataFrame | None = None) -> Path:
    """A sweep directory with the real definition and a doctored results table (run dirs stay where they are)."""
    dest.mkdir()
    shutil.copy(sweep / "sweep.json", dest / "sweep.json")
    results.to_parquet(dest / "results.parquet", index=False)
    if failures is not None:
        failures.to_parquet(dest / "failures.parquet", index=False)
    return dest


def table_rows(markdown: str, label: str) -> list[list[str]]:
    """Cells of every Markdown table row of class ``label``."""
    rows = []
    for line in markdown.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0] == label:
            rows.append(cells)
    return rows


def referenced_pngs(index: Path) -> set[str]:
    html = index.read_text()
    md = (index.parent / "report.md").read_text()
    return set(re.findall(r'src="([^"]+\.png)"', html)) | set(re.findall(r"\]\(([^)]+\.png)\)", md))


def assert_valid_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path.name} is not a PNG"
    width, height = struct.unpack(">II", data[16:24])  # IHDR follows the signature
    assert width > 100 and height > 100, f"{path.name}: {width}x{height}"


def tree(root: Path, skip: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in root.rglob("*") if p.is_file() and skip not in p.parents}


# ----------------------------------------------------------------- the real sweep


@pytest.mark.lammps
def test_report_writes_html_markdown_and_every_figure(report):
    assert report.name == "index.html" and report.parent.name == "report"
    md = report.parent / "report.md"
    assert report.stat().st_size > 0 and md.stat().st_size > 0
    pngs = referenced_pngs(report)
    assert pngs == set(FIGURES.values())  # every figure is referenced, by both renderings
    for name in pngs:
        assert_valid_png(report.parent / name)
    assert not list(report.parent.glob(".*tmp*"))  # atomic writes leave no temporary file


@pytest.mark.lammps
def test_class_table_rows_carry_the_study_values(report):
    md = (report.parent / "report.md").read_text()
    small, large = table_rows(md, "6-9"), table_rows(md, "12-15")
    assert any("36.90" in r and "39.82" in r for r in small)  # σ0: experiment, simulation
    assert any("3.09" in r and "3.15" in r for r in small)  # m
    assert any("28.94" in r and "29.90" in r for r in large)
    html = report.read_text()
    assert "<td>36.90</td>" in html and "<td>28.94</td>" in html


@pytest.mark.lammps
@pytest.mark.filterwarnings("ignore::crushgen.analysis.weibull.DroppedValues")  # 4 grains: some resamples tie
def test_reported_numbers_are_those_of_the_results_table(sweep, report):
    md = (report.parent / "report.md").read_text()
    expected = class_table(results_of(sweep), n_boot=2000, seed=0).set_index("size_class")
    for label in SIZES:
        row = expected.loc[label]
        ours = next(r for r in table_rows(md, label) if len(r) == 14)  # the per-class statistics table
        assert ours[1] == str(GRAINS)
        assert ours[3] == f"{row['mean_mpa']:.2f}"
        assert ours[11] == f"{row['sigma0_mle_mpa']:.2f}"
        assert ours[12] == f"[{row['sigma0_mle_lo_mpa']:.2f}, {row['sigma0_mle_hi_mpa']:.2f}]"
        # "exp in our CI" agrees with the interval itself
        exp = {"6-9": 36.90, "12-15": 28.94}[label]
        cmp = next(r for r in table_rows(md, label) if len(r) == 11 and r[2] == ours[11])
        assert cmp[9] == ("yes" if row["sigma0_mle_lo_mpa"] <= exp <= row["sigma0_mle_hi_mpa"] else "no")


@pytest.mark.lammps
def test_provenance_names_definition_engine_and_seeds(sweep, report):
    md = (report.parent / "report.md").read_text()
    results = results_of(sweep)
    assert "`packing.spheres=150`" in md and "4 grains per class" in md and "sweep seed 2" in md
    assert f"LAMMPS {results['engine_version'].iloc[0]}" in md
    assert "8 finished (results.parquet), 0 failed" in md
    for label in SIZES:
        seeds = results.loc[results["size_class"] == label, "seed"]
        row = next(r for r in table_rows(md, label) if len(r) == 9)
        assert row[3] == f"{seeds.min()} – {seeds.max()}"
        assert row[5] == f"{GRAINS} / {GRAINS}"  # every run directory found
        spheres = results.loc[results["size_class"] == label, "spheres"]
        assert row[8] == (str(spheres.min()) if spheres.nunique() == 1 else f"{spheres.min()} – {spheres.max()}")


@pytest.mark.lammps
def test_every_crush_gets_a_mode_and_a_size_effect_is_fitted(report):
    grains = pd.read_csv(report.parent / GRAINS_CSV)
    assert len(grains) == len(SIZES) * GRAINS
    assert set(grains["mode"]) <= {"I", "II", "III"} and grains["mode"].notna().all()
    md = (report.parent / "report.md").read_text()
    for label in SIZES:
        mode_row = next(r for r in table_rows(md, label) if len(r) == 6)
        assert sum(int(c) for c in mode_row[1:4]) == GRAINS and mode_row[4] == "0"
    assert re.search(r"gives α = -?\d+\.\d\d \(95 % CI \[", md)
    assert "α = 3/m̄ = " in md


@pytest.mark.lammps
def test_report_writes_nothing_outside_out_dir(sweep, tmp_path):
    out = tmp_path / "elsewhere"
    before = tree(sweep, sweep / "report")
    index = write_report(sweep, out_dir=out, n_boot=200)
    assert index == out / "index.html"
    assert tree(sweep, sweep / "report") == before
    assert {p.name for p in out.iterdir()} == {"index.html", "report.md", GRAINS_CSV, *FIGURES.values()}


@pytest.mark.lammps
def test_report_is_reproducible(sweep, report, tmp_path):
    again = write_report(sweep, out_dir=tmp_path / "again")
    strip = lambda p: [l for l in p.read_text().splitlines() if "report written" not in l]  # noqa: E731
    assert strip(again.parent / "report.md") == strip(report.parent / "report.md")


# ---------------------------------------------------------------- damaged sweeps


@pytest.mark.lammps
def test_missing_column_is_a_value_error_naming_it(sweep, tmp_path):
    bad = derived_sweep(sweep, tmp_path / "bad", results_of(sweep).drop(columns=["psi_peak"]))
    with pytest.raises(ValueError, match="psi_peak") as info:
        write_report(bad)
    assert "run_dir" in str(info.value) and "sigma" in str(info.value)  # lists the columns present
    assert not (bad / "report").exists() or not any((bad / "report").iterdir())


@pytest.mark.lammps
def test_one_class_of_two_grains_gives_notes_not_a_crash(sweep, tmp_path):
    results = results_of(sweep)
    two = derived_sweep(sweep, tmp_path / "two", results[results["size_class"] == "6-9"].head(2))
    index = write_report(two)
    md = (index.parent / "report.md").read_text()
    assert "Class 6-9: only 2 valid strength(s); a Weibull fit needs at least 3." in md
    assert "Class 12-15: no finished crush." in md
    assert "No size-effect fit" in md and "No Eq. 23 fit" in md
    assert table_rows(md, "6-9")[1][1] == "2"  # statistics row: n = 2, no fit
    for name in referenced_pngs(index):
        assert_valid_png(index.parent / name)


@pytest.mark.lammps
def test_all_failed_class_and_vanished_run_dir_are_reported(sweep, tmp_path):
    results = results_of(sweep)
    kept = results[results["size_class"] == "6-9"].copy()
    kept.loc[kept.index[0], "run_dir"] = str(tmp_path / "gone" / "crush-6-9-seed0-0")
    failures = pd.DataFrame([{"digest": f"d{i}", "size_class": "12-15", "grain_index": i, "seed": i,
                              "error": "Traceback ...\nLAMMPS ERROR: Lost atoms", "time": 0.0} for i in range(GRAINS)])
    index = write_report(derived_sweep(sweep, tmp_path / "failed", kept, failures))
    md = (index.parent / "report.md").read_text()
    assert f"Class 12-15: all {GRAINS} crush(es) failed (see failures.parquet)." in md
    assert "crush-6-9-seed0-0 no longer exists" in md
    assert md.count("LAMMPS ERROR: Lost atoms") == GRAINS
    grains = pd.read_csv(index.parent / GRAINS_CSV)
    assert grains["mode"].isna().sum() == 1
    assert next(r for r in table_rows(md, "6-9") if len(r) == 6)[4] == "1"  # one unclassified crush


@pytest.mark.lammps
def test_a_grain_that_was_not_crushed_is_left_out_of_every_statistic(sweep, tmp_path):
    """A grain that topples or slides under the platen reaches the travel limit with its bonds whole: its
    peak force is no strength.  The report leaves it out and says so; rows summarised before crushgen
    recorded ``crushed`` are judged by the same rule from their manifests."""
    from crushgen.store import Sweep

    results = results_of(sweep)
    assert results["crushed"].all() and Sweep(sweep).crushed(results).all()
    doctored = results.copy()
    doctored["crushed"] = doctored["crushed"].astype(object)
    first = doctored.index[doctored["size_class"] == "6-9"][0]
    doctored.loc[first, "crushed"] = False
    md = (write_report(derived_sweep(sweep, tmp_path / "toppled", doctored), n_boot=200).parent / "report.md").read_text()
    assert "1 finished crush(es) left out of every statistic: the grain was not crushed" in md and "1 in 6-9" in md
    assert table_rows(md, "6-9")[1][1] == str(GRAINS - 1) and table_rows(md, "12-15")[1][1] == str(GRAINS)
    # an older table without the column: the rule on each run's manifest (loading.stop_broken of the bonds)
    old = results.drop(columns=["crushed"])
    old.loc[first, "broken_end"] = 0
    kept, left_out = Sweep(derived_sweep(sweep, tmp_path / "old", old)).strength_results()
    assert list(left_out["run_dir"]) == [results.loc[first, "run_dir"]] and len(kept) == len(results) - 1


@pytest.mark.lammps
def test_moved_sweep_finds_its_run_dirs_under_runs(sweep, tmp_path):
    moved = tmp_path / "moved"
    shutil.copytree(sweep, moved, ignore=shutil.ignore_patterns("report"))
    results = results_of(moved)
    # the recorded paths are those of another machine
    results["run_dir"] = [str(tmp_path / "cluster" / Path(p).name) for p in results["run_dir"]]
    results.to_parquet(moved / "results.parquet", index=False)
    index = write_report(moved, n_boot=200)
    grains = pd.read_csv(index.parent / GRAINS_CSV)
    assert grains["mode"].notna().all()


def test_nonexistent_sweep_dir_is_a_clear_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such sweep directory"):
        write_report(tmp_path / "nope")
    assert not (tmp_path / "nope").exists()


def test_directory_that_is_not_a_sweep_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("not a sweep")
    with pytest.raises(FileNotFoundError, match="not a crushgen sweep directory"):
        write_report(tmp_path)


def test_sweep_with_no_finished_crush_reports_empty_classes(tmp_path):
    (tmp_path / "sweep.json").write_text(json.dumps({"sizes": SIZES, "grains": 3, "seed": 1, "overrides": []}))
    index = write_report(tmp_path, n_boot=100)
    md = (index.parent / "report.md").read_text()
    assert "Class 6-9: no finished crush." in md and "Class 12-15: no finished crush." in md
    assert "0 finished (results.parquet)" in md
    for name in referenced_pngs(index):
        assert_valid_png(index.parent / name)



#: a page that loads the report in a frame and writes what the browser made of it into its own DOM
BROWSER_HARNESS = """<!DOCTYPE html><html><body><iframe id="report" src="{src}" width="1200" height="900"></iframe>
<script>
document.getElementById("report").onload = function () {{
  var doc = this.contentDocument;
  var images = Array.prototype.map.call(doc.images, function (i) {{
    return {{src: i.getAttribute("src"), loaded: i.complete && i.naturalWidth > 0, width: i.naturalWidth}};
  }});
  var links = Array.prototype.map.call(doc.querySelectorAll("a[href]"), function (a) {{ return a.getAttribute("href"); }});
  var out = document.createElement("pre");
  out.id = "verdict";
  out.textContent = JSON.stringify({{title: doc.title, images: images, links: links}});
  document.body.appendChild(out);
}};
</script></body></html>"""


@pytest.mark.lammps
def test_the_report_opens_in_a_real_browser_with_every_figure_and_link(report, tmp_path):
    """Headless Chromium (Debian's `chromium`) loads index.html: every figure decodes, every local link
    points at a file that exists."""
    import html
    import subprocess

    browser = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if browser is None:
        pytest.skip("no headless browser: apt-get install chromium")
    harness = tmp_path / "harness.html"
    harness.write_text(BROWSER_HARNESS.format(src=report.resolve().as_uri()))
    done = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--allow-file-access-from-files",
                           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=15000", "--dump-dom",
                           harness.as_uri()], capture_output=True, text=True, timeout=180)
    found = re.search(r'<pre id="verdict">(.*?)</pre>', done.stdout, re.S)
    assert found, (done.stdout[-2000:], done.stderr[-2000:])
    verdict = json.loads(html.unescape(found.group(1)))
    images = verdict["images"]
    assert {i["src"] for i in images} == referenced_pngs(report) and len(images) >= len(FIGURES)
    assert all(i["loaded"] and i["width"] > 100 for i in images), [i for i in images if not i["loaded"]]
    local = [h for h in verdict["links"] if not re.match(r"^[a-z]+:|^#", h)]
    missing = [h for h in local if not (report.parent / h.split("#")[0]).exists()]
    assert not missing, missing
