"""Build the shoe mesh shipped as ``src/snowsim/data/shoe.obj``.

The shoe is a union of closed, outward-oriented parts made from primitives:

* sole  - the footprint outline (rounded heel, narrow waist, wide ball, round
          toe) extruded 14 mm;
* heel  - the rear of the outline extruded 12 mm below the sole (the heel
          meets the snow first when the shoe comes down toe-up);
* tread - the forefoot extruded 6 mm below the sole (toe spring: thinner
          than the heel);
* upper - the outline narrowed to 80 % of the width and cut behind the toe,
          extruded up to the instep;
* toe cap - an ellipsoid over the front of the upper;
* collar - an elliptic cylinder around the ankle at the back.

The parts overlap (no two share a vertex), so every edge of the file belongs
to exactly two triangles and the mesh is watertight; snowsim's voxeliser fills
it as the union of the parts (winding number > 1/2).  Units: metres, x points
from heel to toe, z up, the heel's bottom at z = 0.  At the default snow
spacing of 1 cm it voxelises to about 287 particles (the paper's shoe).

    python scripts/make_shoe.py            # rewrites src/snowsim/data/shoe.obj
    python scripts/make_shoe.py --check    # prints the particle count only
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

LENGTH = 0.165  # heel to toe of the drawing [m]
SCALE = 0.93  # the drawing is scaled by this on export: 15.3 cm long, 290 particles at 1 cm (287 in the paper)
OUT = Path(__file__).resolve().parents[1] / "src" / "snowsim" / "data" / "shoe.obj"


def half_width(x):
    """Half-width [m] of the footprint at distance x from the heel (0 <= x <= LENGTH)."""
    u = np.clip(np.asarray(x) / LENGTH, 0.0, 1.0)
    # heel 30 mm, waist 25 mm at 40 %, ball 35 mm at 70 %, 31 mm where the toe's rounding begins
    w = np.interp(u, [0.0, 0.2, 0.4, 0.7, 0.8, 1.0], [0.030, 0.031, 0.025, 0.035, 0.031, 0.031])
    heel = np.sqrt(np.clip(1 - ((0.16 - u) / 0.16) ** 2, 0, 1))  # circular heel over the last 16 %
    toe = np.sqrt(np.clip(1 - ((u - 0.80) / 0.20) ** 2, 0, 1))  # circular toe over the first 20 %
    return w * np.where(u < 0.16, heel, 1.0) * np.where(u > 0.8, toe, 1.0)


def outline(x0: float, x1: float, width_factor: float = 1.0, n: int = 40) -> np.ndarray:
    """Counter-clockwise (seen from +z) polygon of the footprint between x0 and x1, shape (2n, 2)."""
    # cosine spacing so the rounded ends are well resolved
    xs = x0 + (x1 - x0) * 0.5 * (1 - np.cos(np.linspace(0, np.pi, n)))
    w = np.maximum(half_width(xs) * width_factor, 1e-4)
    right = np.stack([xs, -w], 1)  # heel -> toe along y < 0
    left = np.stack([xs[::-1], w[::-1]], 1)  # toe -> heel along y > 0
    return np.concatenate([right, left])


def prism(poly: np.ndarray, z0: float, z1: float):
    """Closed prism over a star-shaped CCW polygon (fan-triangulated caps)."""
    m = len(poly)
    c = poly.mean(0)
    verts = np.concatenate([np.c_[poly, np.full(m, z0)], np.c_[poly, np.full(m, z1)], [[*c, z0], [*c, z1]]])
    bc, tc = 2 * m, 2 * m + 1
    faces = []
    for i in range(m):
        j = (i + 1) % m
        faces += [(bc, j, i), (tc, m + i, m + j), (i, j, m + j), (i, m + j, m + i)]
    return verts, np.array(faces)


def ellipsoid(centre, radii, n_lat: int = 12, n_lon: int = 24):
    """Closed UV ellipsoid, outward oriented."""
    verts = [[0, 0, -1]]
    for k in range(1, n_lat):
        th = np.pi * k / n_lat - np.pi / 2
        for j in range(n_lon):
            ph = 2 * np.pi * j / n_lon
            verts.append([np.cos(th) * np.cos(ph), np.cos(th) * np.sin(ph), np.sin(th)])
    verts.append([0, 0, 1])
    verts = np.asarray(verts) * radii + centre
    faces = []
    top = len(verts) - 1

    def ring(k, j):
        return 1 + (k - 1) * n_lon + j % n_lon

    for j in range(n_lon):
        faces.append((0, ring(1, j + 1), ring(1, j)))
        faces.append((top, ring(n_lat - 1, j), ring(n_lat - 1, j + 1)))
    for k in range(1, n_lat - 1):
        for j in range(n_lon):
            a, b, c, d = ring(k, j), ring(k, j + 1), ring(k + 1, j + 1), ring(k + 1, j)
            faces += [(a, b, c), (a, c, d)]
    return verts, np.array(faces)


def elliptic_cylinder(cx, cy, rx, ry, z0, z1, n: int = 32):
    ph = 2 * np.pi * np.arange(n) / n
    return prism(np.stack([cx + rx * np.cos(ph), cy + ry * np.sin(ph)], 1), z0, z1)


def shoe_parts():
    L = LENGTH
    return {
        "sole": prism(outline(0.0, L), 0.0115, 0.0255),
        "heel": prism(outline(0.0015, 0.30 * L, 0.97, 24), 0.0, 0.0125),
        "tread": prism(outline(0.55 * L, 0.985 * L, 0.97, 24), 0.0055, 0.0125),
        "upper": prism(outline(0.01, 0.78 * L, 0.80, 30), 0.0245, 0.047),
        "toe cap": ellipsoid(np.array([0.74 * L, 0.0, 0.026]), np.array([0.25 * L, 0.026, 0.020])),
        "collar": elliptic_cylinder(0.2 * L, 0.0, 0.030, 0.022, 0.046, 0.066),
    }


def write_obj(path: Path, parts: dict):
    lines = ["# snowsim shoe: union of closed parts, metres, x heel->toe, z up (made by scripts/make_shoe.py)"]
    base = 1
    for name, (v, f) in parts.items():
        lines.append(f"o {name.replace(' ', '_')}")
        lines += [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in np.asarray(v) * SCALE]
        lines += [f"f {a + base} {b + base} {c + base}" for a, b, c in f]
        base += len(v)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="only print the voxel count at 1 cm")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    from snowsim.meshes import load_mesh, voxelise

    if not args.check:
        write_obj(args.out, shoe_parts())
    v, f = load_mesh(args.out)
    for s in (0.01, 0.005):
        print(f"spacing {s:g} m: {len(voxelise(v, f, s))} particles")


if __name__ == "__main__":
    main()
