"""Export a crush frame by frame as VTK PolyData (``.vtp``) and UnstructuredGrid (``.vtu``), with ``.pvd``
time series of each.

One ``grain_NNNN.vtp`` and one ``grain_NNNN.vtu`` per atom-dump frame (VTK XML, written here with
numpy and the standard library, no VTK dependency), in SI units (m).  The two hold the same data:
ParaView and pyvista open either, meshio and OVITO's mesh import the ``.vtu``:

* points: the sphere centres (one vertex cell each), with point data ``id``, ``radius``,
  ``fragment`` (label as in
  :func:`~crushgen.postproc.inspect.fragments_of_frame`), ``fragment_mass``
  (mass fraction of the sphere's piece), ``counted`` (1 when the piece counts
  as a fragment, 0 for debris) and ``velocity`` (m/s) when dumped;
* lines: every bond of the initial grain, with cell data ``state`` (1 intact,
  0 broken at or before the frame's step), ``tensile_strength`` (Pa),
  ``weak`` (1 below the manifest's Φ) and ``bond`` (id in ``bonds.csv``).

Cell data covers the vertex cells too (``cell_kind`` 0) with -1 or NaN in the bond arrays.
``grain.pvd`` (the ``.vtp``) and ``grain_vtu.pvd`` list the frames with their simulation time (s).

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
from .crush import bond_breaks, weak_bonds
from .fragments import MIN_MASS, MIN_SPHERES, fragment_labels, fragment_table
from .dumps import read_frame, scan_dump

_VTK_TYPES = {np.dtype(np.float64): "Float64", np.dtype(np.int64): "Int64", np.dtype(np.int32): "Int32",
              np.dtype(np.uint8): "UInt8"}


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
    n = len(points)
    # one vertex cell per sphere, so that readers which draw cells (not bare points) show the spheres;
    # VTK orders a PolyData's cell data verts first, then lines
    topology = (
        f"<Verts>{_data_array('connectivity', np.arange(n, dtype=np.int64), binary)}"
        f"{_data_array('offsets', np.arange(1, n + 1, dtype=np.int64), binary)}</Verts>\n"
        f"<Lines>{_data_array('connectivity', lines.ravel(), binary)}"
        f"{_data_array('offsets', np.arange(2, 2 * len(lines) + 1, 2, dtype=np.int64), binary)}</Lines>\n"
    )
    sizes = f'NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="{len(lines)}" NumberOfStrips="0" NumberOfPolys="0"'
    return write_text(path, _vtk_xml("PolyData", sizes, points, lines, point_data, cell_data, topology, binary))


def write_vtu(path: str | Path, points: np.ndarray, lines: np.ndarray, point_data: dict, cell_data: dict,
              binary: bool = True) -> Path:
    """The same frame as an UnstructuredGrid (``.vtu``): a vertex cell per sphere, then a line per bond.

    Readers without PolyData (meshio, and OVITO's mesh import) open this form. Cell arrays hold one
    value per cell: the bonds' arrays are -1 (integers) or NaN on the sphere cells, and ``cell_kind``
    tells them apart (0 sphere, 1 bond).
    """
    lines = np.asarray(lines, dtype=np.int64).reshape(-1, 2)
    n, m = len(points), len(lines)
    connectivity = np.concatenate([np.arange(n, dtype=np.int64), lines.ravel()])
    offsets = np.concatenate([np.arange(1, n + 1), n + np.arange(2, 2 * m + 1, 2)]).astype(np.int64)
    types = np.concatenate([np.full(n, VTK_VERTEX), np.full(m, VTK_LINE)]).astype(np.uint8)
    topology = (f"<Cells>{_data_array('connectivity', connectivity, binary)}{_data_array('offsets', offsets, binary)}"
                f"{_data_array('types', types, binary)}</Cells>\n")
    sizes = f'NumberOfPoints="{n}" NumberOfCells="{n + m}"'
    return write_text(path, _vtk_xml("UnstructuredGrid", sizes, points, lines, point_data, cell_data, topology, binary))


def _vtk_xml(kind: str, sizes: str, points, lines, point_data: dict, cell_data: dict, topology: str,
             binary: bool) -> str:
    """One VTK XML file of a single piece: its data arrays, points and the kind's cell topology."""
    cells = _cell_arrays(len(points), len(lines), cell_data)
    pd_xml = "".join(_data_array(k, np.asarray(v), binary) for k, v in point_data.items())
    cd_xml = "".join(_data_array(k, v, binary) for k, v in cells.items())
    return (
        '<?xml version="1.0"?>\n'
        f'<VTKFile type="{kind}" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        f"<{kind}>\n<Piece {sizes}>\n"
        f"<PointData>{pd_xml}</PointData>\n<CellData>{cd_xml}</CellData>\n"
        f"<Points>{_points(points, binary)}</Points>\n{topology}"
        f"</Piece>\n</{kind}>\n</VTKFile>\n"
    )


#: VTK cell type numbers
VTK_VERTEX, VTK_LINE = 1, 3


def _points(points: np.ndarray, binary: bool) -> str:
    return _data_array("Points", np.asarray(points, dtype=np.float64).reshape(-1, 3), binary)


def _cell_arrays(n_spheres: int, n_bonds: int, bond_data: dict) -> dict[str, np.ndarray]:
    """Per-cell arrays over the sphere (vertex) cells then the bond (line) cells: each bond array padded
    with -1 or NaN on the spheres, and ``cell_kind`` (0 sphere, 1 bond)."""
    out = {"cell_kind": np.concatenate([np.zeros(n_spheres), np.ones(n_bonds)]).astype(np.int32)}
    for name, values in bond_data.items():
        values = np.asarray(values)
        fill = np.full(n_spheres, np.nan) if values.dtype.kind == "f" else np.full(n_spheres, -1, dtype=values.dtype)
        out[name] = np.concatenate([fill, values])
    return out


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
    weak = weak_bonds(bonds, manifest).astype(np.int32)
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
        xyz = atoms[["x", "y", "z"]].to_numpy(dtype=float)
        path = out / f"grain_{i:04d}.vtp"
        write_vtp(path, xyz, ends[keep], point_data, cell_data, binary)
        write_vtu(path.with_suffix(".vtu"), xyz, ends[keep], point_data, cell_data, binary)
        files.append(path)
        times.append(step * manifest["deck"]["dt"])
    write_pvd(out / "grain_vtu.pvd", [f.with_suffix(".vtu") for f in files], times)
    return [*files, write_pvd(out / "grain.pvd", files, times)]
