"""Adhesion metrics of a run: snow attached to bodies, snow scattered, the footprint, snow temperatures.

Contact graph.  Two snow particles are *bonded* when they are within the
sintering break distance d = (1 + sintering.reach) s of each other; a snow
particle is bonded to a body when it is within d of one of the body's
particles and moves with it, |v_i - v_j| < u_tol (``metrics.velocity_tolerance``).
All particles of a body form one node; a snow particle within s of an enabled
wall is bonded to the *ground*.  The components of this graph classify the snow:

* **grounded**: in the ground's component (the snowpack, and anything resting on it);
* **attached to body b**: in b's component but not the ground's - snow carried by
  the body (stuck to the sole after the lift); while the body stands on the snow
  its component is the ground's and it carries nothing;
* **scattered**: in a component with neither ground nor body - pieces in flight.

Footprint.  The snow surface H(ix, iy) is the top (z + s/2) of the highest
grounded snow particle in each column of size s x s (the floor where a column
is empty); H0 is that of the first state measured.  A column belongs to the
footprint when it is lower than at the start by more than s/2:

    footprint depth  = max_c (H0_c - H_c),
    footprint volume = sum_{c in footprint} (H0_c - H_c) s^2,
    footprint area   = (number of footprint columns) s^2.

Temperatures: min / mean / max of the snow particles (meltwater included).

Melting (melting.enabled): ``melted_mass`` = sum m w, the liquid water of the material;
``refrozen_mass`` = sum m r, the ice that was meltwater; ``water_count``: particles that
are all water (phase ``water``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .physics import OBJECT, WATER

WALL_AXES = ((0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1))  # (axis, upper side) of x-, x+, y-, y+, z-, z+


@nb.njit(cache=True)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@nb.njit(cache=True)
def _union(parent, a, b):
    ra = _find(parent, a)
    rb = _find(parent, b)
    if ra != rb:
        if ra < rb:
            parent[rb] = ra
        else:
            parent[ra] = rb


@nb.njit(cache=True)
def bonded_components(x, v, body, n_bodies, d, u_tol, lo, hi, walled, s):
    """Root node of every particle in the bonded contact graph (see the module doc).

    x: positions [m] (n, 3); v: velocities [m/s] (n, 3); body: body index or -1 (n,);
    d: bond distance [m]; u_tol: velocity tolerance of snow-body bonds [m/s]; lo, hi: domain box [m];
    walled: (6,) flags of the wall faces x-, x+, y-, y+, z-, z+; s: spacing [m].
    Returns (root (n,), body_root (n_bodies,), ground_root): node n + b is body b,
    node n + n_bodies the ground.
    """
    n = x.shape[0]
    parent = np.arange(n + n_bodies + 1)
    ground = n + n_bodies
    nx = int((hi[0] - lo[0]) / d) + 3
    ny = int((hi[1] - lo[1]) / d) + 3
    nz = int((hi[2] - lo[2]) / d) + 3
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    cz = np.empty(n, np.int64)
    key = np.empty(n, np.int64)
    for i in range(n):
        cx[i] = min(max(int(math.floor((x[i, 0] - lo[0]) / d)) + 1, 0), nx - 1)
        cy[i] = min(max(int(math.floor((x[i, 1] - lo[1]) / d)) + 1, 0), ny - 1)
        cz[i] = min(max(int(math.floor((x[i, 2] - lo[2]) / d)) + 1, 0), nz - 1)
        key[i] = (cx[i] * ny + cy[i]) * nz + cz[i]
    # counting sort by cell: particles of cell c are order[start[c]:start[c + 1]] (an argsort and
    # a binary search per cell column took 3.2x as long: 9.2 against 2.9 ms on stomp)
    start = np.zeros(nx * ny * nz + 1, np.int64)
    for i in range(n):
        start[key[i] + 1] += 1
    for c in range(nx * ny * nz):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[key[i]]] = i
        fill[key[i]] += 1
    d2 = d * d
    u2 = u_tol * u_tol
    for i in range(n):
        bi = body[i]
        if bi >= 0:
            _union(parent, i, n + bi)
            continue
        for f in range(6):
            if walled[f]:
                a = f // 2
                gap = hi[a] - x[i, a] if f % 2 == 1 else x[i, a] - lo[a]
                if gap < s:
                    _union(parent, i, ground)
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                kx = cx[i] + ox
                ky = cy[i] + oy
                if kx < 0 or kx >= nx or ky < 0 or ky >= ny:
                    continue
                k0 = (kx * ny + ky) * nz + max(cz[i] - 1, 0)
                k1 = (kx * ny + ky) * nz + min(cz[i] + 1, nz - 1)
                for a in range(start[k0], start[k1 + 1]):
                    j = order[a]
                    if j == i or (body[j] < 0 and j < i):
                        continue  # snow-snow pairs once; snow-object pairs from the snow side
                    dx = x[j, 0] - x[i, 0]
                    dy = x[j, 1] - x[i, 1]
                    dz = x[j, 2] - x[i, 2]
                    if dx * dx + dy * dy + dz * dz >= d2:
                        continue
                    if body[j] < 0:
                        _union(parent, i, j)  # snow-snow: contact is enough
                        continue
                    ux = v[j, 0] - v[i, 0]
                    uy = v[j, 1] - v[i, 1]
                    uz = v[j, 2] - v[i, 2]
                    if ux * ux + uy * uy + uz * uz < u2:
                        _union(parent, i, j)  # snow-body: in contact and moving with it
    root = np.empty(n, np.int64)
    for i in range(n):
        root[i] = _find(parent, i)
    body_root = np.empty(n_bodies, np.int64)
    for b in range(n_bodies):
        body_root[b] = _find(parent, n + b)
    return root, body_root, _find(parent, ground)


def melted_and_refrozen(state) -> tuple[float, float]:
    """(sum m w, sum m r) over the snow and meltwater particles [kg] (a state with melting.enabled)."""
    mat = np.asarray(state.phase) != OBJECT
    m = np.asarray(state.m, dtype=np.float64)[mat]
    return float((m * state.w[mat]).sum()), float((m * state.refrozen[mat]).sum())


@dataclass(frozen=True)
class MetricsParams:
    """What the metrics measure with (static).

    spacing: s [m]; bond_distance: d = (1 + sintering.reach) s [m]; velocity_tolerance: u_tol of
    snow-body bonds [m/s] (metrics.velocity_tolerance); lo, hi: domain corners [m], float64 (3,);
    walled: (6,) int8 flags of the wall faces; melting: the melted and refrozen masses are measured.
    """

    spacing: float
    bond_distance: float
    velocity_tolerance: float
    lo: np.ndarray
    hi: np.ndarray
    walled: np.ndarray
    melting: bool = False

    @classmethod
    def from_config(cls, c: dict, sph) -> MetricsParams:
        return cls(spacing=float(sph.spacing), bond_distance=float((1.0 + c["sintering"]["reach"]) * sph.spacing),
                   velocity_tolerance=float(c["metrics"]["velocity_tolerance"]),
                   lo=np.asarray(sph.lo, dtype=np.float64), hi=np.asarray(sph.hi, dtype=np.float64),
                   walled=np.asarray(sph.walled, dtype=np.int8), melting=bool(c["melting"]["enabled"]))


class AdhesionMetrics:
    """Measures the metrics of the module doc on states of one simulation.

    The first state measured sets the initial surface H0.  ``rows`` holds one
    dict per measurement; :meth:`summary` condenses them for ``summary.json``.
    """

    def __init__(self, params: MetricsParams, body_names: list[str]):
        self.s = params.spacing
        self.d = params.bond_distance
        self.u_tol = params.velocity_tolerance
        self.lo, self.hi, self.walled = params.lo, params.hi, params.walled
        self.melting = params.melting
        self.body_names = list(body_names)
        self.ncol = np.maximum(np.ceil((self.hi[:2] - self.lo[:2]) / self.s).astype(np.int64), 1)
        self.H0 = None
        self.rows: list[dict] = []

    def columns(self) -> list[str]:
        """Names of the values of a row, in order."""
        cols = ["frame", "time"]
        for name in self.body_names:
            cols += [f"attached_mass[{name}]", f"attached_count[{name}]"]
        cols += ["scattered_mass", "scattered_count", "grounded_mass", "footprint_depth",
                 "footprint_volume", "footprint_area", "T_snow_min", "T_snow_mean", "T_snow_max"]
        return cols + (["melted_mass", "refrozen_mass", "water_count"] if self.melting else [])

    def _surface(self, x: np.ndarray) -> np.ndarray:
        H = np.full(int(self.ncol[0] * self.ncol[1]), self.lo[2])
        if len(x):
            ij = np.clip(np.floor((x[:, :2] - self.lo[:2]) / self.s).astype(np.int64), 0, self.ncol - 1)
            np.maximum.at(H, ij[:, 0] * self.ncol[1] + ij[:, 1], x[:, 2] + 0.5 * self.s)
        return H

    def measure(self, state, frame: int) -> dict:
        """Metrics of ``state`` (any particle order); appends the row and returns it."""
        x = np.asarray(state.x, dtype=np.float64)
        v = np.asarray(state.v, dtype=np.float64)
        body = np.asarray(state.body, dtype=np.int64)
        m = np.asarray(state.m, dtype=np.float64)
        nb_ = len(self.body_names)
        root, body_root, ground = bonded_components(x, v, body, nb_, self.d, self.u_tol, self.lo, self.hi,
                                                    self.walled, self.s)
        snow = np.asarray(state.phase) != OBJECT  # snow and meltwater
        grounded = snow & (root == ground)
        row = {"frame": int(frame), "time": float(state.time)}
        carried = np.zeros(len(x), dtype=bool)
        for b, name in enumerate(self.body_names):
            if body_root[b] != ground:
                sel = snow & ~grounded & ~carried & (root == body_root[b])
            else:
                sel = np.zeros_like(snow)
            carried |= sel
            row[f"attached_mass[{name}]"] = float(m[sel].sum())
            row[f"attached_count[{name}]"] = int(sel.sum())
        scattered = snow & ~grounded & ~carried
        row["scattered_mass"] = float(m[scattered].sum())
        row["scattered_count"] = int(scattered.sum())
        row["grounded_mass"] = float(m[grounded].sum())
        H = self._surface(x[grounded])
        if self.H0 is None:
            self.H0 = self._surface(x[snow])
        had_snow = self.H0 > self.lo[2]
        depth = np.where(had_snow, self.H0 - H, 0.0)
        foot = depth > 0.5 * self.s
        row["footprint_depth"] = float(depth.max(initial=0.0))
        row["footprint_volume"] = float(depth[foot].sum() * self.s**2)
        row["footprint_area"] = float(foot.sum() * self.s**2)
        T = np.asarray(state.T, dtype=np.float64)[snow]
        row["T_snow_min"] = float(T.min()) if T.size else math.nan
        row["T_snow_mean"] = float(T.mean()) if T.size else math.nan
        row["T_snow_max"] = float(T.max()) if T.size else math.nan
        if self.melting:
            row["melted_mass"], row["refrozen_mass"] = melted_and_refrozen(state)
            row["water_count"] = int((np.asarray(state.phase) == WATER).sum())
        self.rows.append(row)
        return row

    def summary(self) -> dict:
        """Final values, plus the maxima over the run, for ``summary.json``."""
        if not self.rows:
            return {}
        last = self.rows[-1]

        def peak(key):
            k = int(np.argmax([r[key] for r in self.rows]))
            return {"value": self.rows[k][key], "time": self.rows[k]["time"]}

        return {
            "definition": "docs/output-format.md#adhesion-metrics",
            "velocity_tolerance_m_s": self.u_tol,
            "bond_distance_m": self.d,
            "final": last,
            "max_attached_mass": {n: peak(f"attached_mass[{n}]") for n in self.body_names},
            "max_scattered_mass": peak("scattered_mass"),
            "max_footprint_depth": peak("footprint_depth"),
            "max_footprint_volume": peak("footprint_volume"),
            **({"max_melted_mass": peak("melted_mass"), "max_refrozen_mass": peak("refrozen_mass")}
               if self.melting else {}),
        }
