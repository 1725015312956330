"""The floors of crushgen stay in place: each package imports only the floors below it.

Data flows one way (configuration → grain → run directory → LAMMPS → parsed tables → statistics
→ calibration and diagnosis → command line); an import that runs back up, or a private name
(``_x``) taken from another module, fails here with the file and line.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

import crushgen

ROOT = Path(crushgen.__file__).parent

#: floor of each top-level module or package of crushgen (lower numbers are lower floors)
FLOORS = {
    "__init__": 0, "errors": 0, "units": 0, "config": 0, "studies": 0, "store": 0, "data": 0, "templates": 0,
    "structure": 0, "canvas": 0,
    "postproc": 1,
    "generator": 2,
    "runs": 3,
    "analysis": 4,
    "calibrate": 5,
    "diagnose": 6,
    "cli": 7,
}
#: floor 0 is ordered too: units < errors < store < config (config reads files through the store)
BASE = {"units": 0, "errors": 0, "store": 1, "config": 2, "studies": 2, "templates": 0, "data": 0, "__init__": 0,
        "structure": 0, "canvas": 2}
#: what parsing may import: the store and errors, and the floor-0 helpers that compute from a grain's
#: tables (structure) or draw a figure (canvas); never the configuration, the generator or LAMMPS
POSTPROC_MAY_IMPORT = {"store", "errors", "structure", "canvas"}


def _modules():
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        yield path, rel.parts


def _target(parts: tuple[str, ...], node: ast.ImportFrom) -> tuple[str, ...] | None:
    """The crushgen module an import names, as parts below the package (None: not crushgen)."""
    if node.level == 0:
        name = (node.module or "").split(".")
        return tuple(name[1:]) if name[0] == "crushgen" else None
    package = parts[:-1]  # the importing module's package
    base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
    return tuple(base) + tuple((node.module or "").split(".")) if node.module else tuple(base)


def _imports():
    for path, parts in _modules():
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                target = _target(parts, node)
                if target is not None:
                    yield path, node, parts, target, [a.name for a in node.names]
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    name = alias.name.split(".")
                    if name[0] == "crushgen":
                        yield path, node, parts, tuple(name[1:]), []


def _floor(parts: tuple[str, ...]) -> int:
    return FLOORS[parts[0]] if parts else 0


def test_every_module_has_a_floor():
    tops = {parts[0] for _, parts in _modules()}
    assert tops <= set(FLOORS), f"give these a floor in FLOORS: {sorted(tops - set(FLOORS))}"


def test_no_import_runs_back_up():
    wrong = []
    for path, node, parts, target, _ in _imports():
        if not target or target[0] == parts[0]:
            continue
        src, dst = _floor(parts), _floor(target)
        if dst > src or (src == dst == 0 and BASE.get(target[0], 0) > BASE.get(parts[0], 0)):
            wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {'.'.join(target)} (floor {dst} above {src})")
    assert not wrong, "\n".join(wrong)


def test_postproc_reads_files_only():
    """Parsing never starts LAMMPS, builds grains or reads a configuration, so it works on runs made
    elsewhere and on foreign dumps: postproc imports only the store, errors and floor-0 helpers."""
    bad = [f"{path.relative_to(ROOT)}:{node.lineno} imports {'.'.join(target)}"
           for path, node, parts, target, _ in _imports()
           if parts[0] == "postproc" and target and target[0] not in POSTPROC_MAY_IMPORT | {"postproc"}]
    assert not bad, bad


def _module_of(target: tuple[str, ...], names: list[str]) -> list[tuple[str, ...]]:
    """The crushgen modules an import reaches: ``from .pkg import mod`` names a module, ``from .mod
    import f`` a function of one."""
    as_module = [(*target, n) for n in names if (ROOT.joinpath(*target, n).with_suffix(".py")).is_file()
                 or (ROOT.joinpath(*target, n) / "__init__.py").is_file()]
    if as_module or not target:
        return as_module
    return [target] if ROOT.joinpath(*target).with_suffix(".py").is_file() or (
        ROOT.joinpath(*target) / "__init__.py").is_file() else []


def import_cycles() -> list[list[str]]:
    """Cycles among the modules of one package (imports inside functions count: a lazy import that
    closes a circle only hides it)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    edges = set()
    for _, _, parts, target, names in _imports():
        for module in _module_of(target, names):
            module = module[:-1] if module[-1] == "__init__" else module
            if module != parts and module[:1] == parts[:1] and parts[-1] != "__init__":
                edges.add((".".join(parts), ".".join(module)))
    nodes = sorted({n for e in edges for n in e})
    index = {n: i for i, n in enumerate(nodes)}
    if not edges:
        return []
    rows, cols = zip(*((index[a], index[b]) for a, b in edges))
    graph = coo_matrix(([1] * len(rows), (rows, cols)), shape=(len(nodes), len(nodes)))
    _, labels = connected_components(graph, directed=True, connection="strong")
    groups = {}
    for node, label in zip(nodes, labels):
        groups.setdefault(label, []).append(node)
    return [sorted(g) for g in groups.values() if len(g) > 1]


def test_no_circle_inside_a_package():
    cycles = import_cycles()
    assert not cycles, "modules that import each other: " + "; ".join(" ↔ ".join(c) for c in cycles)


def test_no_private_name_crosses_modules():
    crossing = []
    for path, node, parts, target, names in _imports():
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        if private and target != parts:
            crossing.append(f"{path.relative_to(ROOT)}:{node.lineno} takes {', '.join(private)} from {'.'.join(target)}")
    assert not crossing, "\n".join(crossing)


def test_only_the_store_renames_files_into_place():
    """One atomic writer: no other module renames a file into place (os.replace, os.rename, shutil.move,
    or ``tmp.replace(path)``)."""
    found = []
    for path, parts in _modules():
        if parts[0] == "store":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
                continue
            owner, attr = node.func.value, node.func.attr
            name = owner.id if isinstance(owner, ast.Name) else ""
            if (name, attr) in {("os", "replace"), ("os", "rename"), ("shutil", "move")} or (
                    "tmp" in name and attr in ("replace", "rename")):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not found, found


def test_the_checks_see_a_violation(tmp_path, monkeypatch):
    """The contract can fail: a module of floor 1 importing floor 3 is reported."""
    pkg = tmp_path / "crushgen"
    (pkg / "postproc").mkdir(parents=True)
    (pkg / "postproc" / "bad.py").write_text("from ..runs.launch import run_lammps\nfrom .crush import _secret\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", pkg)
    rows = list(_imports())
    assert [r[3] for r in rows] == [("runs", "launch"), ("postproc", "crush")]
    with pytest.raises(AssertionError, match="postproc/bad.py:1 imports runs.launch"):
        test_no_import_runs_back_up()
    with pytest.raises(AssertionError, match="takes _secret"):
        test_no_private_name_crosses_modules()
    with pytest.raises(AssertionError, match="postproc/bad.py:1 imports runs.launch"):
        test_postproc_reads_files_only()
    (pkg / "postproc" / "crush.py").write_text("def f():\n    from .bad import g\n")
    (pkg / "postproc" / "bad.py").write_text("from .crush import f\n")
    assert import_cycles() == [["postproc.bad", "postproc.crush"]]
