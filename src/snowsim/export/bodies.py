"""The rigid bodies as surface meshes in their own frame, and their placement per frame.

A body's particles sit at ``x_j = X + R(q) r_local_j`` with ``r_local`` the lattice points
relative to their centre of mass (``state.initial_particles``).  Its surface mesh is
therefore taken in the same frame: the shape the lattice was sampled from (``scene.body_points``:
a box of its ``size``, a sphere of its ``radius``, a mesh file scaled and centred on its
bounding box) minus the lattice's mean.  Placed by a frame's ``body_position`` X and
``body_orientation`` q (w, x, y, z), it covers that frame's body particles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BodyMesh:
    """name: the body's name; vertices: body frame [m], shape (nv, 3), relative to its centre of
    mass; faces: vertex indices, shape (nf, 3), outward oriented."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray


def body_meshes(config: dict) -> list[BodyMesh]:
    """Surface meshes of the bodies of a resolved scene (``scene.resolved.toml`` as a dict)."""
    import trimesh

    from ..meshes import load_mesh, resolve_data_path
    from ..scene import body_points

    s = config["snow"]["spacing"]
    out = []
    for i, b in enumerate(config["bodies"]):
        name = b.get("name") or (f"body_{i}" if i else "body")
        if b["shape"] == "box":
            tm = trimesh.creation.box(extents=b["size"])
            v, f = np.asarray(tm.vertices), np.asarray(tm.faces)
        elif b["shape"] == "sphere":
            tm = trimesh.creation.icosphere(subdivisions=3, radius=b["radius"])
            v, f = np.asarray(tm.vertices), np.asarray(tm.faces)
        else:
            v, f = load_mesh(resolve_data_path(b["mesh"], None))
            v = v * np.asarray(b["scale"])
            v = v - 0.5 * (v.min(0) + v.max(0))  # centred on the scaled bounding box, as voxelised
        com = body_points(b, s).mean(0)
        out.append(BodyMesh(name, np.ascontiguousarray(v - com, dtype=np.float64), np.asarray(f, dtype=np.int64)))
    return out


def rotation_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices, shape (n, 3, 3), of unit quaternions (w, x, y, z), shape (n, 4)."""
    w, x, y, z = (q[:, k] for k in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def place(mesh: BodyMesh, position: np.ndarray, orientation: np.ndarray) -> np.ndarray:
    """World vertices [m], shape (nv, 3), of a body mesh at centre of mass ``position`` (3,)
    and orientation ``orientation`` (w, x, y, z)."""
    R = rotation_matrices(np.asarray(orientation, dtype=np.float64)[None])[0]
    return np.asarray(position, dtype=np.float64) + mesh.vertices @ R.T
