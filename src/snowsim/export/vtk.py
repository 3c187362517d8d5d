"""VTK for ParaView: one ``.vtu`` (unstructured grid, written by meshio) per frame and piece, and a
``.pvd`` collection that lists them with the frames' real times.

Pieces: ``particles`` (every particle as a VTK vertex cell, every frame array as point data),
``body_<name>`` (each body's surface mesh placed at the frame, triangles) and, with surfaces,
``surface`` (the snow surface with point data T and Normals).  The PVD gives each piece its own
``part`` number so ParaView shows them as separate blocks of one time series.
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..fileio import write_atomic


def write_vtu(path: Path, points: np.ndarray, point_data: dict, triangles: np.ndarray | None = None) -> Path:
    """A .vtu of ``points`` (n, 3) as vertex cells, or of ``triangles`` (nf, 3) over them."""
    import meshio

    if triangles is None:
        cells = [("vertex", np.arange(len(points), dtype=np.int64)[:, None])]
    else:
        cells = [("triangle", np.asarray(triangles, dtype=np.int64))]
    mesh = meshio.Mesh(np.asarray(points), cells, point_data=point_data)
    tmp = path.with_name(path.stem + ".tmp.vtu")
    meshio.write(tmp, mesh, file_format="vtu", binary=True, compression="zlib")
    os.replace(tmp, path)
    return path


def write_pvd(path: Path, entries: list[tuple[float, int, str]]) -> Path:
    """A ParaView collection: ``entries`` of (time [s], part, file relative to the .pvd)."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', "  <Collection>"]
    for t, part, file in entries:
        lines.append(f'    <DataSet timestep="{float(t)!r}" group="" part="{part}" file={quoteattr(file)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    return write_atomic(path, "\n".join(lines).encode("utf-8"))
