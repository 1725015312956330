"""Optional packing engine: LIGGGHTS packs the spheres into the polyhedron (``packing.packer = "liggghts"``).

An alternative to :func:`crushgen.generator.packing.pack_spheres`, using DEM
dynamics instead of geometric relaxation.  The polyhedron becomes a triangle
mesh wall (ASCII STL of its convex hull, outward normals); LIGGGHTS inserts
``n`` random non-overlapping spheres wholly inside it at 70 % of their final
radii, grows them to their final size (frictionless, damped Hertz contacts,
no gravity: a convex container filled from inside is packed homogeneously, not
piled at the bottom), lets the assembly come to rest and dumps it.  The radii
follow crushgen's law r(1 ± spread) in equal-number bins (LIGGGHTS draws sizes
from a discrete distribution); their mean is set so that the expected solid
fraction is ``packing.solid_fraction`` as with crushgen's own packer.

The result is a :class:`~crushgen.generator.packing.Packing`, so bonding,
rendering and crushing are unchanged.  Only numbers computed here go into the
deck (the template environment refuses anything else).  LIGGGHTS runs in a
temporary directory with a timeout; a failure raises :class:`LiggghtsError`
with the last lines of its log.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, cKDTree

from ..config import ConfigError, PackingConfig
from ..templates import DECKS
from .geometry import Polyhedron
from .packing import Packing, sphere_count_and_radius

#: the executable of Debian's ``liggghts`` package
BINARY = "liggghts"
#: environment variable naming another LIGGGHTS executable
ENV_VAR = "CRUSHGEN_LIGGGHTS"
INSTALL_ADVICE = (
    "LIGGGHTS is not installed (no `liggghts` on PATH). Install it with `apt-get install liggghts` "
    "(Debian/Ubuntu), or set $CRUSHGEN_LIGGGHTS to its executable; or use crushgen's own packer, "
    'packing.packer = "crushgen" (the default).'
)
#: wall-clock limit of one LIGGGHTS packing, s
DEFAULT_TIMEOUT = 1800.0

# DEM settings of the packing run (not of the crush: the packing only has to be dense and at rest)
START_FRACTION = 0.7  # insertion radii / final radii
SIZE_BINS = 10  # equal-number radius bins of the uniform law
YOUNGS_MODULUS = 5e7  # Pa: soft and fast; residual overlaps at rest stay far below 1 % of r
POISSON = 0.25
RESTITUTION = 0.1
GROW_STEPS = 30_000
RELAX_STEPS = 15_000
ADAPT_EVERY = 10
DENSITY = 2650.0  # kg/m3 (only sets the time scale of the packing run)


class LiggghtsNotFound(ConfigError):
    """``packing.packer = "liggghts"`` but no LIGGGHTS executable; the message says how to install it.

    A :class:`~crushgen.config.ConfigError`: the configuration asks for what this machine lacks.
    """


class LiggghtsError(RuntimeError):
    """LIGGGHTS failed, timed out or wrote no packing; the message ends with its log's last lines."""


def find_liggghts() -> str:
    """Path of the LIGGGHTS executable ($CRUSHGEN_LIGGGHTS, else ``liggghts`` on PATH)."""
    explicit = os.environ.get(ENV_VAR)
    if explicit:
        found = shutil.which(explicit)
        if found is None:
            raise LiggghtsNotFound(f"${ENV_VAR} = {explicit!r} is not an executable. {INSTALL_ADVICE}")
        return found
    found = shutil.which(BINARY)
    if found is None:
        raise LiggghtsNotFound(INSTALL_ADVICE)
    return found


_ENV = DECKS  # numbers only, StrictUndefined (see crushgen.templates)


def write_stl(poly: Polyhedron, path: Path) -> None:
    """The convex hull of ``poly`` as an ASCII STL: triangles counter-clockwise seen from outside."""
    hull = ConvexHull(poly.vertices)
    lines = ["solid grain"]
    for simplex, eq in zip(hull.simplices, hull.equations):
        a, b, c = hull.points[simplex]
        if np.cross(b - a, c - a) @ eq[:3] < 0:
            b, c = c, b
        lines.append(f"  facet normal {eq[0]:.12e} {eq[1]:.12e} {eq[2]:.12e}")
        lines.append("    outer loop")
        lines += [f"      vertex {v[0]:.12e} {v[1]:.12e} {v[2]:.12e}" for v in (a, b, c)]
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append("endsolid grain")
    path.write_text("\n".join(lines) + "\n")


def _is_prime(n: int) -> bool:
    if n < 2:
        return False
    return all(n % p for p in range(2, math.isqrt(n) + 1))


def _prime_seeds(rng: np.random.Generator, k: int) -> list[int]:
    """``k`` distinct primes > 10000 (LIGGGHTS refuses other seeds), drawn from ``rng``."""
    out: list[int] = []
    while len(out) < k:
        p = int(rng.integers(100_000, 10_000_000))
        while not _is_prime(p):
            p += 1
        if p not in out:
            out.append(p)
    return out


def size_bins(cfg: PackingConfig, volume: float) -> tuple[int, np.ndarray]:
    """Sphere count and the radii of equal-number bins of r(1 ± spread), keeping the solid fraction."""
    n, r_mean = sphere_count_and_radius(cfg, volume)
    s = cfg.radius_spread
    k = SIZE_BINS if s > 0 else 1
    u = 1.0 - s + s * (2.0 * np.arange(k) + 1.0) / k  # bin centres of U(1-s, 1+s)
    u *= ((1.0 + s**2) / np.mean(u**3)) ** (1.0 / 3.0)  # same E[u^3] as the continuous law
    return n, r_mean * u


def deck_values(poly: Polyhedron, cfg: PackingConfig, rng: np.random.Generator) -> dict[str, Any]:
    """Every number of the LIGGGHTS deck."""
    n, radii = size_bins(cfg, poly.volume)
    lo, hi = poly.vertices.min(axis=0), poly.vertices.max(axis=0)
    margin = 0.1 * float((hi - lo).max())
    # Rayleigh time step of the smallest sphere (Hertz), a tenth of it
    shear = YOUNGS_MODULUS / (2.0 * (1.0 + POISSON))
    r_min = START_FRACTION * radii.min()
    rayleigh = math.pi * r_min * math.sqrt(DENSITY / shear) / (0.1631 * POISSON + 0.8766)
    dt = 0.1 * rayleigh
    # viscous damping: velocity relaxation time of a mean sphere ~ 200 steps
    mass = DENSITY * 4.0 / 3.0 * math.pi * float(np.mean(radii)) ** 3
    points = -poly.offsets[:, None] * poly.normals  # a point on each face plane
    planes = [(*p, *(-nrm)) for p, nrm in zip(points, poly.normals)]  # inward normals: inside is kept
    seeds = _prime_seeds(rng, len(radii) + 2)
    return {
        "box": [lo[0] - margin, hi[0] + margin, lo[1] - margin, hi[1] + margin, lo[2] - margin, hi[2] + margin],
        "hull_box": [lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]],
        "planes": [tuple(float(v) for v in p) for p in planes],
        "skin": 0.5 * float(radii.mean()),
        "youngs_modulus": YOUNGS_MODULUS,
        "poisson": POISSON,
        "restitution": RESTITUTION,
        "friction": 0.0,
        "dt": dt,
        "density": DENSITY,
        "templates": [
            {"seed": sd, "radius": START_FRACTION * float(r), "weight": 1.0 / len(radii)}
            for sd, r in zip(seeds[2:], radii)
        ],
        "distribution_seed": seeds[0],
        "insertion_seed": seeds[1],
        "spheres": int(n),
        "ntry": 100_000,
        "damping": mass / (200.0 * dt),
        "start_fraction": START_FRACTION,
        "grow_steps": GROW_STEPS,
        "relax_steps": RELAX_STEPS,
        "adapt_every": ADAPT_EVERY,
        "thermo_every": 5000,
    }


def render_deck(values: dict[str, Any]) -> str:
    return _ENV.get_template("pack.liggghts.j2").render(**values)


def read_dump(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Positions (sorted by atom id) and radii of a ``write_dump ... custom id x y z radius`` file."""
    lines = path.read_text().splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.startswith("ITEM: ATOMS")) + 1
    except StopIteration:
        raise LiggghtsError(f"{path.name}: no ITEM: ATOMS section") from None
    header = lines[start - 1].split()[2:]
    if header != ["id", "x", "y", "z", "radius"]:
        raise LiggghtsError(f"{path.name}: unexpected columns {header}")
    data = np.loadtxt(lines[start:], ndmin=2)
    data = data[np.argsort(data[:, 0])]
    return data[:, 1:4].copy(), data[:, 4].copy()


def max_pair_overlap(x: np.ndarray, r: np.ndarray) -> float:
    """Largest overlap of two spheres, over the smaller radius (0 when none touch)."""
    pairs = cKDTree(x).query_pairs(2.0 * r.max(), output_type="ndarray")
    if len(pairs) == 0:
        return 0.0
    i, j = pairs[:, 0], pairs[:, 1]
    overlap = r[i] + r[j] - np.linalg.norm(x[i] - x[j], axis=1)
    return float(max(0.0, (overlap / np.minimum(r[i], r[j])).max()))


def _tail(text: str, lines: int = 25) -> str:
    return "\n".join(text.splitlines()[-lines:])


def pack_spheres_liggghts(
    poly: Polyhedron,
    cfg: PackingConfig,
    rng: np.random.Generator,
    *,
    timeout: float = DEFAULT_TIMEOUT,
    keep: str | os.PathLike | None = None,
) -> Packing:
    """Fill ``poly`` with spheres using LIGGGHTS; the same result type as crushgen's own packer.

    ``keep``: a directory to copy the LIGGGHTS working files into (deck, mesh, log, dump).
    """
    binary = find_liggghts()
    n, _ = sphere_count_and_radius(cfg, poly.volume)
    if n < 50:
        raise ConfigError(
            f"packing would hold only {n} spheres (fewer than 50): lower packing.sphere_radius "
            f"or use packing.resolution = 'count'"
        )
    values = deck_values(poly, cfg, rng)
    with tempfile.TemporaryDirectory(prefix="crushgen-liggghts-") as tmp:
        work = Path(tmp)
        write_stl(poly, work / "grain.stl")
        (work / "in.pack").write_text(render_deck(values))
        try:
            # -screen none crashes LIGGGHTS 3.8 while it reads the mesh: the screen goes to a file
            proc = subprocess.run(
                [binary, "-in", "in.pack", "-log", "log.pack", "-screen", "screen.txt", "-nocite"],
                cwd=work, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=timeout,
            )
            failure = None if proc.returncode == 0 else f"exited with status {proc.returncode}"
        except subprocess.TimeoutExpired:
            failure = f"timed out after {timeout:g} s"
        if keep is not None:
            shutil.copytree(work, keep, dirs_exist_ok=True)
        log = work / "log.pack"
        if failure is None and not (work / "packing.dump").exists():
            failure = "wrote no packing.dump"
        if failure is not None:
            text = log.read_text(errors="replace") if log.exists() else ""
            if not text.strip() and (work / "screen.txt").exists():
                text = (work / "screen.txt").read_text(errors="replace")
            raise LiggghtsError(f"LIGGGHTS ({binary}) {failure}; last lines of its log:\n{_tail(text)}")
        x, r = read_dump(work / "packing.dump")
    if len(r) != values["spheres"]:
        raise LiggghtsError(f"LIGGGHTS packed {len(r)} spheres instead of {values['spheres']} (insertion failed)")
    steps = 1 + values["grow_steps"] + values["relax_steps"]
    return Packing(x, r, steps, max_pair_overlap(x, r), poly.volume)
