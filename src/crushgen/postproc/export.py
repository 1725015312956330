"""Export a crush frame by frame as VTK PolyData (``.vtp``) plus a ``.pvd`` time series.

One ``grain_NNNN.vtp`` per atom-dump frame (VTK XML PolyData, written here
with numpy and the standard library, no VTK dependency), in SI units (m):

* points: the sphere centres, with point data ``id``, ``radius``,
  ``fragment`` (label as in
  :func:`~crushgen.postproc.inspect.fragments_of_frame`), ``fragment_mass``
  (mass fraction of the sphere's piece), ``counted`` (1 when the piece counts
  as a fragment, 0 for debris) and ``velocity`` (m/s) when dumped;
* lines: every bond of the initial grain, with cell data ``state`` (1 intact,
  0 broken at or before the frame's step), ``tensile_strength`` (Pa),
  ``weak`` (1 below the manifest's Φ) and ``bond`` (id in ``bonds.csv``).

``grain.pvd`` lists the frames with their simulation time (s).

Viewing in ParaView: File > Open ``grain.pvd`` (the whole series at once,
time = simulation time). For the spheres add a *Glyph* filter: Glyph Type
Sphere, Orientation Array "No orientation array", Scale Array ``radius``,
Scale Factor 2 (ParaView's glyph sphere has radius 0.5), Glyph Mode "All
Points"; colour it by ``fragment`` or ``fragment_mass``. For the cracks, on the
``.pvd`` itself use *Threshold* on ``state`` between 0 and 0 to keep the broken
bonds, coloured by ``weak`` or ``tensile_strength``.

OVITO needs none of this: it opens the LAMMPS dump (``dump.atoms``) directly
(File > Load File; map the ``radius`` column to Radius if it asks).
"""

from __future__ import annotations

import base64
import warnings
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pandas as pd

from ..store import ATOM_DUMP, BOND_TABLE, SPHERES, PARSE_KEYS, read_manifest, write_text
from .crush import bond_breaks
from .fragments import MIN_MASS, MIN_SPHERES, fragment_labels, fragment_table
from .inspect import read_frame, scan_dump

_VTK_TYPES = {np.dtype(np.float64): "Float64", np.dtype(np.int64): "Int64", np.dtype(np.int32): "Int32"}


def _data_array(name: str, values: np.ndarray, binary: bool) -> str:
    values = np.ascontiguousarray(values)
    if values.dtype not in _VTK_TYPES:
        values = values.astype(np.float64 if values.dtype.kind == "f" else np.int64)
    comps = values.shape[1] if values.ndim == 2 else 1
    attrs = f'type="{_VTK_TYPES[values.dtype]}" Name={quoteattr(name)} NumberOfComponents="{comps}"'
    if binary:
        # inline binary: base64 of a UInt64 byte count followed by the little-endian data
        raw = values.astype(values.dtype.newbyteorder("<"), copy=False).tobytes()
        text = base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")
        return f'<DataArray {attrs} format="binary">{text}</DataArray>'
    fmt = "%.9g" if values.dtype.kind == "f" else "%d"
    text = " ".join(fmt % v for v in values.ravel())
    return f'<DataArray {attrs} format="ascii">{text}</DataArray>'


def write_vtp(path: str | Path, points: np.ndarray, lines: np.ndarray, point_data: dict, cell_data: dict,
              binary: bool = True) -> Path:
    """Write one VTK XML PolyData file of points and two-point lines.

    Parameters
    ----------
    path : str or Path
        File to write.
    points : numpy.ndarray
        Shape (n, 3).
    lines : numpy.ndarray of int
        Shape (m, 2), 0-based point indices of each line's ends.
    point_data, cell_data : dict of str to numpy.ndarray
        Arrays of n (per point) and m (per line) values, or (n, 3) vectors.
    binary : bool, default True
        Inline base64 (compact) or ASCII (readable) arrays.
    """
    lines = np.asarray(lines, dtype=np.int64).reshape(-1, 2)
    pd_xml = "".join(_data_array(k, np.asarray(v), binary) for k, v in point_data.items())
    cd_xml = "".join(_data_array(k, np.asarray(v), binary) for k, v in cell_data.items())
    offsets = np.arange(2, 2 * len(lines) + 1, 2, dtype=np.int64)
    text = (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        "<PolyData>\n"
        f'<Piece NumberOfPoints="{len(points)}" NumberOfVerts="0" NumberOfLines="{len(lines)}" '
        'NumberOfStrips="0" NumberOfPolys="0">\n'
        f"<PointData>{pd_xml}</PointData>\n<CellData>{cd_xml}</CellData>\n"
        f"<Points>{_data_array('Points', np.asarray(points, dtype=np.float64).reshape(-1, 3), binary)}</Points>\n"
        f"<Lines>{_data_array('connectivity', lines.ravel(), binary)}"
        f"{_data_array('offsets', offsets, binary)}</Lines>\n"
        "</Piece>\n</PolyData>\n</VTKFile>\n"
    )
    return write_text(path, text)


def write_pvd(path: str | Path, files: list[Path], times: list[float]) -> Path:
    """Write a ParaView collection listing ``files`` (relative to the .pvd) at ``times``."""
    path = Path(path)
    entries = "\n".join(
        f'<DataSet timestep="{t:.9g}" part="0" file={quoteattr(str(Path(f).relative_to(path.parent)))}/>'
        for f, t in zip(files, times)
    )
    return write_text(path, '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
                      f"<Collection>\n{entries}\n</Collection>\n</VTKFile>\n")


def export_vtk(run_dir: str | Path, out_dir: str | Path | None = None, binary: bool = True) -> list[Path]:
    """Write one ``.vtp`` per atom-dump frame of a crushgen run and a ``grain.pvd`` listing them.

    Parameters
    ----------
    run_dir : str or Path
        A crushgen run directory. Without an atom dump only the initial grain
        (``spheres.csv``, every bond intact) is written, with a warning.
    out_dir : str or Path, optional
        Output directory; default ``run_dir/vtk``.
    binary : bool, default True
        Inline base64 arrays (compact); False writes ASCII.

    Returns
    -------
    list of Path
        The ``.vtp`` files in frame order, then the ``.pvd``.
    """
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir, *PARSE_KEYS)  # a clear error for a dump or a folder that is not a run directory
    out = Path(out_dir) if out_dir is not None else run_dir / "vtk"
    out.mkdir(parents=True, exist_ok=True)
    spheres = pd.read_csv(run_dir / SPHERES).sort_values("id").reset_index(drop=True)
    bonds = pd.read_csv(run_dir / BOND_TABLE)
    breaks = bond_breaks(run_dir, manifest)
    dump = run_dir / ATOM_DUMP
    frames = scan_dump(dump) if dump.exists() else []
    if not frames:
        warnings.warn(f"{run_dir}: no atom dump frames; writing the initial grain only", stacklevel=2)
    weak = (bonds["tensile_strength"] < manifest["weak_strong_threshold"]).to_numpy().astype(np.int32)
    files, times = [], []
    for i, step in enumerate([f.step for f in frames] or [0]):
        atoms = read_frame(dump, frames[i]) if frames else spheres
        intact = ~bonds["bond"].isin(breaks.loc[breaks["step"] <= step, "bond"]).to_numpy()
        labels = fragment_labels(len(spheres), bonds["id1"], bonds["id2"], intact)
        table = fragment_table(spheres["radius"].to_numpy(), labels).set_index("fragment")
        ids = atoms["id"].to_numpy(dtype=np.int64)
        # a sphere lost from the box is absent from its frame: index the present ones, drop their bonds
        index = np.full(len(spheres) + 1, -1, dtype=np.int64)
        index[ids] = np.arange(len(ids))
        ends = np.column_stack([index[bonds["id1"]], index[bonds["id2"]]])
        keep = (ends >= 0).all(axis=1)
        lab = labels[ids - 1]
        point_data = {
            "id": ids,
            "radius": atoms["radius"].to_numpy(dtype=float),
            "fragment": lab.astype(np.int64),
            "fragment_mass": table["mass_fraction"].reindex(lab).to_numpy(),
            "counted": ((table["spheres"] >= MIN_SPHERES) & (table["mass_fraction"] >= MIN_MASS))
            .reindex(lab).to_numpy().astype(np.int32),
        }
        if {"vx", "vy", "vz"} <= set(atoms.columns):
            point_data["velocity"] = atoms[["vx", "vy", "vz"]].to_numpy(dtype=float)
        cell_data = {
            "state": intact[keep].astype(np.int32),
            "tensile_strength": bonds["tensile_strength"].to_numpy(dtype=float)[keep],
            "weak": weak[keep],
            "bond": bonds["bond"].to_numpy(dtype=np.int64)[keep],
        }
        path = out / f"grain_{i:04d}.vtp"
        write_vtp(path, atoms[["x", "y", "z"]].to_numpy(dtype=float), ends[keep], point_data, cell_data, binary)
        files.append(path)
        times.append(step * manifest["deck"]["dt"])
    return [*files, write_pvd(out / "grain.pvd", files, times)]
