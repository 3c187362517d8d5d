"""Binary PLY (Blender, Houdini, MeshLab, CloudCompare): points or triangles with per-vertex properties.

Written with NumPy structured arrays in the standard's own type names (``float``, ``double``,
``int``, ``uchar`` ...; Blender's and Houdini's readers know no others): a ``vertex`` element
with x, y, z and one property per scalar attribute (a vector attribute ``v`` becomes ``v_x``,
``v_y``, ``v_z``; normals ``nx``, ``ny``, ``nz``, the names Blender and MeshLab read as
normals) and, for a surface, a ``face`` element of ``uchar``-counted ``int`` index lists.
A point cloud has no face element.  Reference: Paul Bourke, "PLY - Polygon File Format".
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..fileio import write_atomic

_PLY_TYPES = {np.dtype("float32"): "float", np.dtype("float64"): "double", np.dtype("int8"): "char",
              np.dtype("uint8"): "uchar", np.dtype("int16"): "short", np.dtype("uint16"): "ushort",
              np.dtype("int32"): "int", np.dtype("uint32"): "uint"}


def _ply_dtype(a: np.ndarray) -> np.dtype:
    """The PLY-representable type of an attribute: 64-bit integers become int32, bool uint8."""
    d = a.dtype
    if d == np.bool_:
        return np.dtype("uint8")
    if d.kind in "iu" and d.itemsize == 8:
        return np.dtype("int32")
    if d.kind == "f" and d not in _PLY_TYPES:
        return np.dtype("float32")
    return d


def write_ply(path: str | os.PathLike, vertices: np.ndarray, attributes: dict | None = None,
              faces: np.ndarray | None = None, comment: str = "") -> Path:
    """Write a binary little-endian PLY: ``vertices`` [m] (n, 3) as float (double for float64
    input), ``attributes`` name -> array (n,) or (n, 3), ``faces`` (nf, 3) vertex indices."""
    path = Path(path)
    vertices = np.asarray(vertices)
    n = len(vertices)
    vt = np.dtype("float64") if vertices.dtype == np.float64 else np.dtype("float32")
    fields = [("x", vt), ("y", vt), ("z", vt)]
    columns = [vertices[:, 0], vertices[:, 1], vertices[:, 2]]
    for name, a in (attributes or {}).items():
        a = np.asarray(a)
        if len(a) != n:
            raise ValueError(f"attribute {name!r} has {len(a)} values for {n} vertices")
        if a.ndim == 2:
            sub = ("nx", "ny", "nz") if name == "normal" else tuple(f"{name}_{c}" for c in "xyz")
            for k, sname in enumerate(sub):
                fields.append((sname, _ply_dtype(a)))
                columns.append(a[:, k])
        else:
            fields.append((name, _ply_dtype(a)))
            columns.append(a)
    vdt = np.dtype([(nm, t.newbyteorder("<")) for nm, t in fields])
    rows = np.empty(n, dtype=vdt)
    for (nm, _), c in zip(fields, columns, strict=True):
        rows[nm] = c
    head = ["ply", "format binary_little_endian 1.0"]
    if comment:
        head.append(f"comment {comment}")
    head.append(f"element vertex {n}")
    head += [f"property {_PLY_TYPES[t]} {nm}" for nm, t in fields]
    body = [rows.tobytes()]
    if faces is not None:
        faces = np.asarray(faces)
        fdt = np.dtype([("n", "u1"), ("i", "<i4", (3,))])
        frows = np.empty(len(faces), dtype=fdt)
        frows["n"] = 3
        frows["i"] = faces
        head += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
        body.append(frows.tobytes())
    head.append("end_header")
    return write_atomic(path, b"".join([("\n".join(head) + "\n").encode("ascii"), *body]))
