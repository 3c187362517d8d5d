"""The snow's surface mesh, reconstructed from the snow particles with splashsurf (``pysplashsurf``).

splashsurf (Löschner et al., "Weighted Laplacian Smoothing for Surface Reconstruction of
Particle-based Fluids", VMV 2023) evaluates the SPH "colour field" of the particles on a
marching-cubes grid and extracts its iso surface; the pipeline here adds its Moore–Warren
mesh clean-up, barnacle decimation, weighted Laplacian smoothing, vertex normals and the SPH
interpolation of the temperature to the vertices, then drops components of fewer than
``min_triangles`` triangles (single flying grains that would render as specks).

Parameters are derived from the particle spacing s: the particle radius is s/2 (so that
splashsurf's particle volume (2r)^3 is the lattice's s^3), the smoothing length 2 r = s (the
kernel support 2 s is the simulation's h at smoothing_ratio 2), the marching-cubes cell r, 10
smoothing passes: 0.10 s a frame for the stomp's 4,091 snow particles on the 2-core machine
(0.13 s at 0.75 r and 25 passes; docs/performance.md).  A lattice block's surface encloses
5.3 % less than its box at 12^3 and 1.7 % at 24^3 (its edges round over about a spacing).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class SurfaceParams:
    """Reconstruction settings; lengths in multiples of the particle radius r = spacing / 2.

    smoothing_length: SPH smoothing length / r (support = 2x this); cube_size: marching-cubes
    cell / r (smaller: finer, slower); iso_threshold: colour-field level of the surface (0..1,
    a fraction of the rest density); smoothing_iterations: weighted Laplacian smoothing passes
    of the vertices; min_triangles: connected components with fewer triangles are removed.
    """

    smoothing_length: float = 2.0
    cube_size: float = 1.0
    iso_threshold: float = 0.6
    smoothing_iterations: int = 10
    min_triangles: int = 40

    @classmethod
    def from_options(cls, options: dict | None) -> SurfaceParams:
        """Defaults with ``options`` (name -> value) over them; ValueError naming a bad one."""
        out = cls()
        known = {f.name: f.type for f in fields(cls)}
        for k, v in (options or {}).items():
            if k not in known:
                raise ValueError(f"unknown surface option {k!r}; known: {', '.join(known)}")
            default = getattr(out, k)
            try:
                v = type(default)(v)
            except (TypeError, ValueError):
                raise ValueError(f"surface option {k} must be a number, got {v!r}") from None
            if not np.isfinite(v) or v < 0 or (k in ("smoothing_length", "cube_size") and v == 0) or (
                    k == "iso_threshold" and not 0 < v < 1):
                raise ValueError(f"surface option {k} out of range: {v!r}")
            out = cls(**{**out.__dict__, k: v})
        return out


@dataclass(frozen=True)
class Surface:
    """vertices [m] (nv, 3) float32; faces (nf, 3) int64; normals (nv, 3) float32 (outward);
    T: temperature [°C] interpolated to the vertices (nv,) float32."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    T: np.ndarray


def reconstruct(x: np.ndarray, T: np.ndarray, spacing: float, rest_density: float,
                params: SurfaceParams = SurfaceParams(), threads: bool = True) -> Surface:
    """Surface of the particles at ``x`` [m] (n, 3) carrying temperatures ``T`` (n,) [°C]."""
    import pysplashsurf

    # float32 frames stay float32: splashsurf's float32 path is 1.5x faster (1 M particles: 4.1 s
    # against 6.1 s on 2 cores); the attribute must have the positions' type
    real = np.float32 if np.asarray(x).dtype == np.float32 else np.float64
    x = np.ascontiguousarray(x, dtype=real)
    if len(x) == 0:
        return _empty()
    r = 0.5 * spacing
    result = pysplashsurf.reconstruction_pipeline(
        x, attributes_to_interpolate={"T": np.ascontiguousarray(T, dtype=real)}, particle_radius=r,
        rest_density=rest_density, smoothing_length=params.smoothing_length, cube_size=params.cube_size,
        iso_surface_threshold=params.iso_threshold, multi_threading=threads, mesh_cleanup=True,
        decimate_barnacles=True, mesh_smoothing_weights=True, mesh_smoothing_iters=params.smoothing_iterations,
        normals_smoothing_iters=5, compute_normals=True, subdomain_grid=True)
    mesh_data = result[0] if isinstance(result, tuple) else result
    mesh = mesh_data.mesh
    v = np.asarray(mesh.vertices, dtype=np.float32)
    f = np.asarray(mesh.triangles, dtype=np.int64)
    attrs = {k: np.asarray(a) for k, a in dict(mesh_data.point_attributes).items()}
    normals = np.asarray(attrs.get("normals", np.zeros_like(v)), dtype=np.float32).reshape(-1, 3)
    temps = np.asarray(attrs.get("T", np.zeros(len(v))), dtype=np.float32).reshape(-1)
    return _drop_small_components(Surface(v, f, normals, temps), params.min_triangles)


def _empty() -> Surface:
    return Surface(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int64), np.zeros((0, 3), np.float32),
                   np.zeros(0, np.float32))


def _drop_small_components(s: Surface, min_triangles: int) -> Surface:
    """The surface without its connected components (by shared vertices) of fewer triangles."""
    if len(s.faces) == 0 or min_triangles <= 1:
        return s
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nv = len(s.vertices)
    a, b, c = s.faces[:, 0], s.faces[:, 1], s.faces[:, 2]
    g = coo_matrix((np.ones(2 * len(a)), (np.concatenate([a, b]), np.concatenate([b, c]))), shape=(nv, nv))
    _, label = connected_components(g, directed=False)
    size = np.bincount(label[a], minlength=label.max() + 1)
    keep_f = size[label[a]] >= min_triangles
    used = np.zeros(nv, bool)
    used[s.faces[keep_f].ravel()] = True
    remap = np.cumsum(used) - 1
    return Surface(s.vertices[used], remap[s.faces[keep_f]], s.normals[used], s.T[used])
