"""Triangle meshes (OBJ, STL, PLY, GLB/GLTF, OFF) voxelised into object particles.

A mesh body is sampled on the snow lattice: the cell centres of a cubic
lattice of spacing ``s`` laid over the (scaled) mesh's bounding box, centred on
it as a box region is, are kept where the point lies inside the mesh.  Inside
is decided by the generalised winding number

    w(p) = 1/(4 pi) sum_t Omega_t(p),
    tan(Omega_t / 2) = a.(b x c) / (|a||b||c| + (a.b)|c| + (b.c)|a| + (c.a)|b|)

(Van Oosterom & Strackee 1983; Jacobson et al. 2013), with a, b, c the
triangle's corners relative to p: w = 1 inside a closed, outward-oriented
surface and 0 outside.  A point is inside when w > 1/2, so a mesh made of
several overlapping closed parts (a union the exporter did not merge) is
filled as their union.

``fill = "solid"`` keeps every inside point; ``fill = "shell"`` keeps the
inside points with at least one of their six lattice neighbours outside
(a one-particle-thick surface layer).

Loading uses trimesh (a core dependency); the files are read once per
(path, modification time) and the voxelisation is cached per spacing and scale.
"""

from __future__ import annotations

import functools
import math
from importlib import resources
from pathlib import Path

import numba as nb
import numpy as np

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
"""File types a mesh body may be read from."""

PACKAGE_PREFIX = "snowsim:"
"""A mesh path starting with this names a file shipped in the package's data folder."""

MAX_LATTICE_POINTS = 50_000_000
"""Largest bounding-box lattice a mesh may be voxelised on."""

MAX_WINDING_PAIRS = 5e10
"""Most (lattice point, triangle) pairs a voxelisation may evaluate: about 10 minutes on the
2-core development machine (8e7 pairs/s; the shoe's 1,600 triangles on 110,000 points: 2 s)."""


class MeshError(ValueError):
    """A mesh file cannot be used as a body (missing, unreadable, open, empty)."""


def data_path(name: str) -> Path:
    """Path of a file shipped in ``snowsim/data``.

    name: a plain file name (no folder part); anything else, ``..`` included, is a
    :class:`MeshError` listing the shipped files, so ``snowsim:`` cannot reach outside the folder.
    """
    folder = resources.files("snowsim").joinpath("data")
    shipped = sorted(p.name for p in folder.iterdir() if p.is_file() and not p.name.startswith("_"))
    if not name or name != Path(name).name or name in (".", "..") or "\\" in name or name not in shipped:
        raise MeshError(f"{PACKAGE_PREFIX}{name}: not a file shipped with snowsim; shipped files: {', '.join(shipped)}")
    return Path(str(folder.joinpath(name)))


def resolve_data_path(path: str, base: Path | None) -> Path:
    """Absolute path of a file named in a scene (a mesh, a height map).

    ``snowsim:NAME`` is a file shipped with the package (e.g. ``snowsim:shoe.obj``);
    a relative path is relative to the scene file's folder ``base`` (or the
    working directory for a scene that did not come from a file).
    """
    if path.startswith(PACKAGE_PREFIX):
        return data_path(path[len(PACKAGE_PREFIX):])
    p = Path(path).expanduser()
    if not p.is_absolute():
        p = (base if base is not None else Path.cwd()) / p
    return p.resolve()


def load_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices [m] (nv, 3) float64 and triangles (nt, 3) int64 of a closed mesh file.

    Raises :class:`MeshError` (one line, naming the problem) for a missing,
    unreadable, empty or not watertight mesh.
    """
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"mesh file not found: {path}")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"unsupported mesh type '{path.suffix}' ({path}); allowed: {', '.join(MESH_SUFFIXES)}")
    try:
        stat = path.stat()
    except OSError as e:
        raise MeshError(f"cannot read the mesh file {path} ({e})") from None
    return _load_cached(str(path), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=16)
def _load_cached(path: str, mtime_ns: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    if path.lower().endswith(".stl"):
        _check_stl(path)
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as e:  # trimesh raises many kinds of errors on bad files
        raise MeshError(f"cannot read {path} as a mesh ({type(e).__name__}: {e})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"cannot read {path} as a mesh: no triangles found in it")
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if not np.all(np.isfinite(v)):
        raise MeshError(f"{path} has non-finite vertex coordinates")
    if not mesh.is_watertight:
        edges = mesh.edges_sorted
        _, counts = np.unique(edges, axis=0, return_counts=True)
        open_edges = int(np.sum(counts != 2))
        raise MeshError(f"{path} is not watertight ({open_edges} edges not shared by exactly two triangles): "
                        "a body needs a closed surface to know its inside")
    if mesh.volume < 0:  # inward-facing normals: flip so the winding number is +1 inside
        f = f[:, ::-1].copy()
    return v, f


def _check_stl(path: str):
    """MeshError for an STL file that is neither a complete binary STL nor ASCII text.

    A binary STL is an 80-byte header, a uint32 triangle count N and N records of 50 bytes
    (file size 84 + 50 N); an ASCII STL starts with ``solid`` and is plain text.  Without this
    check trimesh falls back to guessing a text encoding and fails with an unrelated message.
    """
    import os

    size = os.path.getsize(path)
    with open(path, "rb") as fh:
        head = fh.read(84)
        if head[:5].lower() == b"solid":
            text = head + fh.read(1 << 20)
            try:
                text.decode("ascii")
                return
            except UnicodeDecodeError:
                pass  # a binary STL may start with "solid" too: check its size below
    if size >= 84:
        count = int.from_bytes(head[80:84], "little")
        if size == 84 + 50 * count:
            return
        raise MeshError(f"{path}: not a valid STL file: as binary STL its header declares {count} triangles "
                        f"({84 + 50 * count} bytes) but the file has {size} bytes, and it is not ASCII STL text "
                        "(truncated or corrupt?)")
    raise MeshError(f"{path}: not a valid STL file ({size} bytes: too short for a binary STL, not ASCII STL text)")


@nb.njit(parallel=True, cache=True)
def winding_numbers(p, tri):
    """Generalised winding number of each point with respect to a triangle soup.

    p: query points [m], shape (n, 3); tri: triangle corners [m], shape (nt, 3, 3).
    Returns w, shape (n,): ~1 inside a closed outward-oriented surface, ~0 outside.
    """
    n = p.shape[0]
    w = np.zeros(n)
    for i in nb.prange(n):
        acc = 0.0
        for t in range(tri.shape[0]):
            ax = tri[t, 0, 0] - p[i, 0]
            ay = tri[t, 0, 1] - p[i, 1]
            az = tri[t, 0, 2] - p[i, 2]
            bx = tri[t, 1, 0] - p[i, 0]
            by = tri[t, 1, 1] - p[i, 1]
            bz = tri[t, 1, 2] - p[i, 2]
            cx = tri[t, 2, 0] - p[i, 0]
            cy = tri[t, 2, 1] - p[i, 1]
            cz = tri[t, 2, 2] - p[i, 2]
            la = math.sqrt(ax * ax + ay * ay + az * az)
            lb = math.sqrt(bx * bx + by * by + bz * bz)
            lc = math.sqrt(cx * cx + cy * cy + cz * cz)
            det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
            den = la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (bx * cx + by * cy + bz * cz) * la \
                + (cx * ax + cy * ay + cz * az) * lb
            acc += 2.0 * math.atan2(det, den)
        w[i] = acc / (4.0 * math.pi)
    return w


def voxelise(vertices: np.ndarray, faces: np.ndarray, spacing: float, scale=(1.0, 1.0, 1.0),
             fill: str = "solid") -> np.ndarray:
    """Lattice points inside a closed mesh, centred on its bounding box.

    vertices: [m] (nv, 3) before scaling; faces: (nt, 3) vertex indices;
    spacing: lattice spacing s [m]; scale: factors per axis applied to the
    vertices first; fill: ``"solid"`` or ``"shell"``.
    Returns points [m], shape (n, 3), relative to the centre of the scaled
    mesh's bounding box.  A box of side L gives floor(L/s + 1e-6) points a side.
    """
    v = np.asarray(vertices, dtype=np.float64) * np.asarray(scale, dtype=np.float64)
    lo, hi = v.min(0), v.max(0)
    centre = 0.5 * (lo + hi)
    size = hi - lo
    nf = np.floor(size / spacing + 1e-6)  # in floating point: a huge scale must not overflow int64
    if np.any(nf <= 0):
        return np.zeros((0, 3))
    if float(np.prod(nf + 2)) > MAX_LATTICE_POINTS:
        raise MeshError(f"the mesh's bounding box {size.tolist()} m spans more than {MAX_LATTICE_POINTS} lattice "
                        f"points at spacing {spacing:g} m: check its units (scale)")
    pairs = float(np.prod(nf + 2)) * len(faces)
    if pairs > MAX_WINDING_PAIRS:
        raise MeshError(f"voxelising {len(faces)} triangles on a {'x'.join(str(int(c) + 2) for c in nf)} lattice "
                        f"at spacing {spacing:g} m means {pairs:.3g} point-triangle tests (at most "
                        f"{MAX_WINDING_PAIRS:.0e}, about 10 minutes): simplify the mesh or raise snow.spacing")
    n = nf.astype(np.int64)
    off = -0.5 * n * spacing + 0.5 * spacing
    # one extra layer around the box so a shell's outer neighbours are known
    axes = [off[a] + spacing * np.arange(-1, n[a] + 1) for a in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    tri = np.ascontiguousarray((v - centre)[np.asarray(faces)])
    from .threads import apply_pending

    apply_pending()  # $SNOWSIM_THREADS, when this runs before the first Simulation (Scene.particle_count)
    inside = (winding_numbers(np.ascontiguousarray(g), tri) > 0.5).reshape(n[0] + 2, n[1] + 2, n[2] + 2)
    inside[0, :, :] = inside[-1, :, :] = False
    inside[:, 0, :] = inside[:, -1, :] = False
    inside[:, :, 0] = inside[:, :, -1] = False
    if fill == "shell":
        core = inside.copy()  # the border layer is outside, so np.roll never wraps an inside point in
        for a in range(3):
            core &= np.roll(inside, 1, axis=a) & np.roll(inside, -1, axis=a)
        inside &= ~core
    elif fill != "solid":
        raise ValueError(f"fill must be 'solid' or 'shell', got {fill!r}")
    return g.reshape(n[0] + 2, n[1] + 2, n[2] + 2, 3)[inside]


@functools.lru_cache(maxsize=32)
def _voxelise_file_cached(path: str, mtime_ns: int, spacing: float, scale: tuple, fill: str) -> np.ndarray:
    v, f = load_mesh(Path(path))
    pts = voxelise(v, f, spacing, scale, fill)
    pts.setflags(write=False)
    return pts


def mesh_points(path: Path, spacing: float, scale=(1.0, 1.0, 1.0), fill: str = "solid") -> np.ndarray:
    """Voxelised particles of a mesh file (cached); see :func:`voxelise`."""
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"mesh file not found: {path}")
    return _voxelise_file_cached(str(path), path.stat().st_mtime_ns, float(spacing),
                                 tuple(float(c) for c in scale), fill)
