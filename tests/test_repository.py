"""The repository itself: documentation links that resolve, results out of the documentation, tests
with reference data of their own, and records that name no machine's absolute paths."""

from __future__ import annotations

import functools
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent

#: a Markdown link or image: [text](target) or ![alt](target), the target up to a space or ")"
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
#: an absolute path of a machine: /work/..., /home/..., /tmp/..., /root/... (what a record must not name)
MACHINE_PATH = re.compile(r"(?<![\w.:/-])/(?:work|home|root|tmp|scratch|Users|mnt|data)/[\w.+-][\w.+/-]*")
#: absolute paths named on purpose: the files the deck-injection tests try to create
ALLOWED = {"/tmp/x", "/tmp/crushgen-pwned"}


def tracked(*patterns: str) -> list[Path]:
    """The repository's tracked files matching ``patterns`` (git pathspecs); the working tree's files when
    the tests run outside a git checkout (an sdist)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--", *patterns], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the repository's files cannot be listed")
    return [ROOT / p for p in out.stdout.decode().split("\0") if p and (ROOT / p).is_file()]


def slug(heading: str) -> str:
    """The anchor GitHub gives a Markdown heading: lower case, punctuation dropped, spaces as hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def prose(markdown: Path) -> str:
    """The text of a Markdown file without its fenced code blocks (no link or heading lives there)."""
    return re.sub(r"```.*?```", "", markdown.read_text(encoding="utf-8"), flags=re.S)


@functools.lru_cache(maxsize=None)
def anchors(markdown: Path) -> set[str]:
    text = prose(markdown)
    found = {slug(m.group(1).replace("`", "")) for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*\s*$", text, flags=re.M)}
    found |= set(re.findall(r"<a\s+(?:name|id)=\"([^\"]+)\"", text))
    return found


def broken_links(markdown: Path) -> list[str]:
    """The relative links of ``markdown`` whose file, or whose heading in a Markdown file, is not there."""
    text = re.sub(r"`[^`\n]*`", "", prose(markdown))  # code spans are not links
    broken = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z+.-]*:", target):  # https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        resolved = (markdown.parent / path).resolve() if path else markdown
        if not resolved.exists():
            broken.append(f"{target} (no such file)")
        elif anchor and resolved.suffix == ".md" and anchor not in anchors(resolved):
            broken.append(f"{target} (no heading #{anchor})")
    return broken


def test_every_relative_link_of_the_documentation_resolves():
    """README, docs/, results/ and benchmarks/ link to files and headings that exist."""
    pages = tracked("*.md")
    assert any(p.name == "README.md" and p.parent == ROOT for p in pages)
    problems = {str(p.relative_to(ROOT)): broken_links(p) for p in pages}
    problems = {page: links for page, links in problems.items() if links}
    assert not problems, "\n".join(f"{page}: {', '.join(links)}" for page, links in problems.items())


def test_the_link_check_sees_a_broken_link(tmp_path):
    page = tmp_path / "page.md"
    (tmp_path / "other.md").write_text("# A heading, with `code`\n")
    page.write_text("[ok](other.md#a-heading-with-code) [gone](missing.md) [bad](other.md#nowhere) "
                    "`[not a link](x.md)` [web](https://example.org)\n")
    assert broken_links(page) == ["missing.md (no such file)", "other.md#nowhere (no heading #nowhere)"]


def test_the_quickstart_is_two_commands_that_install_and_run():
    """The README's Quickstart holds exactly two commands: one installs and runs the main job, one
    installs and runs the tests (the command CI runs)."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```bash\n(.*?)```", section, flags=re.S).group(1)
    commands = [line for line in block.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    assert len(commands) == 2
    assert commands[0].startswith("pip install . && crushgen ")
    assert commands[1].startswith("pip install '.[test]' && python -m pytest")
    assert "python -m pytest" in (ROOT / ".ci" / "run").read_text()


def test_results_live_outside_the_documentation_and_tests_read_neither():
    """docs/ holds prose and figures; shipped campaigns live in results/, each with a README; no test
    reads results/ or docs/ (their data are in tests/data/)."""
    assert not (ROOT / "docs" / "results").exists()
    campaigns = [p for p in (ROOT / "results").iterdir() if p.is_dir()]
    assert campaigns and all((p / "README.md").is_file() for p in campaigns)
    assert (ROOT / "results" / "README.md").is_file()
    # the repository's root joined with docs or results, or a path string starting with either
    readers = re.compile(r"""(?:parents\[1\]|ROOT)\s*/\s*["'](?:docs|results)["']|["'](?:docs|results)/""")
    offenders = [p.name for p in TESTS.glob("*.py") if p.name != Path(__file__).name and readers.search(p.read_text())]
    assert not offenders, f"tests that read docs/ or results/: {offenders}"


def test_the_test_data_are_small():
    size = sum(p.stat().st_size for p in (TESTS / "data").rglob("*") if p.is_file())
    assert 0 < size < 10e6


def test_no_committed_record_names_an_absolute_path_of_the_machine_that_wrote_it():
    """Records name paths relative to their campaign or the repository; a text file that names /work/…,
    /home/… or /tmp/… would point at a folder no reader has."""
    text_like = {".md", ".json", ".csv", ".txt", ".toml", ".py", ".html", ".j2", ".cfg", ".yaml", ".yml", ""}
    found = {}
    for path in tracked():
        if path.suffix not in text_like or path.stat().st_size > 5e6:
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        if path == Path(__file__).resolve():
            continue  # the pattern's own examples
        hits = [hit for hit in MACHINE_PATH.findall(text) if hit not in ALLOWED]
        if hits:
            found[str(path.relative_to(ROOT))] = len(hits)
    assert not found, f"{sum(found.values())} absolute paths in {len(found)} files, e.g. {sorted(found)[:5]}"


def test_the_path_scan_sees_an_absolute_path():
    assert MACHINE_PATH.findall('{"run_dir": "/work/venv/lib/x", "ok": "results/a", "url": "https://x.org/tmp/a"}') \
        == ["/work/venv/lib/x"]
