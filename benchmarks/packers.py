"""crushgen's own packer against LIGGGHTS: porosity, coordination and wall time of the same grains.

For each sphere count and seed, the same polyhedron (same seed, same geometry
stream) is packed by both engines (``packing.packer = "crushgen"`` and
``"liggghts"``), then bonded as ``build_grain`` does.  Reported per packing:

* porosity: 1 - sphere volume / polyhedron volume, as packed (both engines aim at
  ``packing.solid_fraction``, so it differs only by the random radii drawn);
* porosity after the contact-free shrink (``build_grain`` shrinks all radii by the
  worst bonded overlap, so a packing with larger overlaps loses more solid);
* core porosity: the void fraction of the interior, more than two mean radii from
  the surface (Monte Carlo), which shows how the engines distribute the spheres
  between the wall layer and the core;
* mean coordination number: bonds per sphere (gap < bonds.gap_tolerance × (ri + rj))
  and contacts per sphere (gap < 0.5 % of ri + rj);
* largest pair overlap, largest wall penetration, rattlers, and the packing's wall time.

    python benchmarks/packers.py [--size 9-12] [--spheres 400 2500] [--seeds 1 2 3] [--set key=value ...]

Writes ``benchmarks/results/packers.json`` and ``.md``.  Needs LIGGGHTS (``apt-get install liggghts``).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from crushgen.config import load_config
from crushgen.generator.bonds import find_bonds, largest_cluster
from crushgen.generator.geometry import make_polyhedron
from crushgen.generator.grain import contact_free_factor, streams
from crushgen.generator.liggghts_packer import find_liggghts, pack_spheres_liggghts
from crushgen.generator.packing import pack_spheres
from provenance import write_record, write_page

PACKERS = {"crushgen": pack_spheres, "liggghts": pack_spheres_liggghts}


def core_porosity(poly, x, r, depth: float, rng: np.random.Generator, samples: int = 400_000) -> float:
    """Void fraction of the points more than ``depth`` inside the surface (Monte Carlo)."""
    lo, hi = poly.vertices.min(axis=0), poly.vertices.max(axis=0)
    p = rng.uniform(lo, hi, size=(samples, 3))
    p = p[poly.signed_distance(p) < -depth]
    dist, idx = cKDTree(x).query(p, k=12)
    solid = (dist < r[idx]).any(axis=1)
    return float(1.0 - solid.mean())


def measure(overrides: list[str], packer: str) -> dict:
    cfg = load_config(overrides=[*overrides, f"packing.packer={packer}"])
    rng = streams(cfg.seed)
    poly = make_polyhedron(cfg.grain, rng["geometry"])
    t0 = time.perf_counter()
    pk = PACKERS[packer](poly, cfg.packing, rng["packing"])
    wall = time.perf_counter() - t0
    x, r = pk.positions, pk.radii
    # bonding exactly as build_grain does it
    pairs = find_bonds(x, r, cfg.bonds.gap_tolerance)
    keep = largest_cluster(len(r), pairs)
    new_index = np.cumsum(keep) - 1
    bonded = new_index[pairs[keep[pairs[:, 0]]]]
    factor = contact_free_factor(x[keep], r[keep], bonded)
    contacts = find_bonds(x, r, 0.005)
    solid_shrunk = float((4.0 / 3.0 * np.pi * (r[keep] * factor) ** 3).sum())
    return {
        "packer": packer,
        "seed": cfg.seed,
        "spheres": len(r),
        "size_mm": poly.sieve_size * 1e3,
        "porosity": pk.porosity,
        "porosity_shrunk": 1.0 - solid_shrunk / pk.volume,
        "core_porosity": core_porosity(poly, x, r, 2.0 * float(r.mean()), np.random.default_rng(0)),
        "coordination": 2.0 * len(bonded) / int(keep.sum()),
        "contacts_per_sphere": 2.0 * len(contacts) / len(r),
        "max_overlap": pk.max_overlap,
        "max_wall_penetration": float(((poly.signed_distance(x) + r) / r).max()),
        "rattlers": int((~keep).sum()),
        "radius_factor": factor,
        "wall_time": wall,
    }


def _liggghts_version(binary: str) -> str:
    with tempfile.TemporaryDirectory() as tmp:  # LIGGGHTS writes log.liggghts into its working directory
        out = subprocess.run([binary, "-h"], capture_output=True, text=True, stdin=subprocess.DEVNULL, cwd=tmp).stdout
    return out.splitlines()[0].strip() if out else "?"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="9-12")
    ap.add_argument("--spheres", type=int, nargs="+", default=[400, 2500])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    ap.add_argument("--markdown-only", action="store_true", help="rewrite the .md from the existing .json")
    args = ap.parse_args()
    if args.markdown_only:
        saved = json.loads((args.out / "packers.json").read_text())
        write_page(args.out / "packers.md", markdown(saved["meta"], saved["rows"]))
        return
    binary = find_liggghts()
    rows = []
    for n in args.spheres:
        for seed in args.seeds:
            base = [f'grain.size_class="{args.size}"', f"packing.spheres={n}", f"seed={seed}", *args.overrides]
            for packer in PACKERS:
                row = measure(base, packer)
                rows.append(row)
                print(json.dumps(row), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {"size_class": args.size, "overrides": args.overrides, "liggghts": _liggghts_version(binary),
            "machine": f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}"}
    write_record(args.out / "packers.json", {"meta": meta, "rows": rows})
    write_page(args.out / "packers.md", markdown(meta, rows))


def markdown(meta: dict, rows: list[dict]) -> str:
    cols = [("porosity", "porosity", "{:.4f}"), ("porosity_shrunk", "porosity after shrink", "{:.4f}"),
            ("core_porosity", "core porosity", "{:.4f}"), ("coordination", "coordination (bonds)", "{:.2f}"),
            ("contacts_per_sphere", "contacts/sphere", "{:.2f}"), ("max_overlap", "max overlap / r", "{:.4f}"),
            ("max_wall_penetration", "wall penetration / r", "{:.4f}"), ("rattlers", "rattlers", "{:d}"),
            ("wall_time", "packing time (s)", "{:.1f}")]
    out = [f"# Packers: crushgen vs LIGGGHTS ({meta['size_class']} mm)", "",
           f"LIGGGHTS: {meta['liggghts']}; {meta['machine']}; overrides: {meta['overrides'] or 'none'}. "
           "Written by `benchmarks/packers.py`.", "",
           "| spheres | seed | d (mm) | packer | " + " | ".join(c[1] for c in cols) + " |",
           "|---" * (4 + len(cols)) + "|"]
    for r in rows:
        out.append(f"| {r['spheres']} | {r['seed']} | {r['size_mm']:.2f} | {r['packer']} | "
                   + " | ".join(fmt.format(r[k]) for k, _, fmt in cols) + " |")
    out += ["", "Means over seeds:", "",
            "| spheres | packer | " + " | ".join(c[1] for c in cols) + " |", "|---" * (2 + len(cols)) + "|"]
    for n in sorted({r["spheres"] for r in rows}):
        for packer in PACKERS:
            sel = [r for r in rows if r["spheres"] == n and r["packer"] == packer]
            if sel:
                out.append(f"| {n} | {packer} | " + " | ".join(
                    (fmt if fmt != "{:d}" else "{:.1f}").format(float(np.mean([r[k] for r in sel])))
                    for k, _, fmt in cols) + " |")
    out += ["", "porosity: as packed; after shrink: after build_grain's contact-free radius factor; core: more "
            "than two mean radii inside the surface. Coordination: bonds per sphere of the bonded grain "
            "(gap < bonds.gap_tolerance × (ri + rj)); contacts: gap < 0.5 % of ri + rj.", "",
            "Porosity as packed is set by `packing.solid_fraction` for both engines: crushgen draws continuous "
            "random radii (their total volume scatters around the target), LIGGGHTS equal-number bins (on target). "
            "Packing times are wall-clock seconds on the machine above, which may be shared.", ""]
    return "\n".join(out)


if __name__ == "__main__":
    main()
