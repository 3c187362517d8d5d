"""Shared test helpers: small scenes built in code, the settled hydrostatic column.

Imported by ``conftest`` (the ``make_scene`` fixture) and by test modules
(``from helpers import ...``; pytest puts this folder on the import path).
"""

import copy

import numpy as np

import snowsim
from snowsim.physics.neighbours_grid import NeighbourGrid
from snowsim.physics.sph_kernels_mueller2003 import pair_gradients

BASE = {
    "name": "test",
    "simulation": {"duration": 0.1, "fps": 20},
    "domain": {"min": [0.0, 0.0, 0.0], "max": [0.2, 0.2, 0.2]},
    "snow": {"density": 400.0, "spacing": 0.01},
    "regions": [{"shape": "box", "min": [0.05, 0.05, 0.0], "max": [0.15, 0.15, 0.1]}],
}


def read_frames(run):
    """Every frame of a run folder as a dict of arrays, in frame order."""
    out = []
    for f in sorted((run / "frames").glob("frame_*.npz")):
        with np.load(f) as z:
            out.append({k: z[k] for k in z.files})
    return out


def deep_merge(base, over):
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def scene(over=None, base=BASE):
    """A validated Scene from BASE with ``over`` merged in."""
    cfg = deep_merge(base, over or {})
    return snowsim.Scene(snowsim.scene.validate(cfg, "<test>"), "<test>")


# The hydrostatic column of test_settling (also run with the implicit solvers by test_implicit);
# see test_settling's module doc for the reference equations and tolerances.

G = 9.81
ETA = 30.0  # Pa s, see the module doc


def gradient_moment(st, sph, sel):
    """Mean over the selected particles of M_i = sum_j V_j (z_j - z_i) (grad W_ij)_z."""
    x = st.x.astype(np.float64)
    grid = NeighbourGrid(sph.lo, sph.hi, sph.h, st.n, np.float64)
    perm = grid.sort(x).copy()
    xs, ms, rs = x[perm], st.m[perm].astype(np.float64), st.rho[perm].astype(np.float64)
    nbr_start, nbr = grid.build(xs)
    nbr = nbr[: nbr_start[-1]]
    gw = np.zeros((nbr.shape[0], 3))
    pair_gradients(xs, ms, rs, np.zeros(st.n, np.int8), nbr_start, nbr, sph.h, sph.grad_coef, False, gw, gw)
    owner = np.repeat(np.arange(st.n), np.diff(nbr_start))
    moment = np.bincount(owner, weights=(xs[nbr, 2] - xs[owner, 2]) * gw[:, 2], minlength=st.n)
    inverse = np.empty_like(perm)
    inverse[perm] = np.arange(st.n)
    return float(moment[inverse][sel].mean())


def settled_column(make_scene=scene, pressure_force="symmetric", simulation=None):
    """The column settled for 1 s, then 25 samples in 1.0-1.5 s (mean_slope, mean_moment);
    ``simulation`` adds keys to the scene's [simulation] (test_implicit: the implicit solvers)."""
    # a Newtonian, frictionless column that fills the footprint of the box
    sc = make_scene({
        "simulation": {"duration": 1.5, **(simulation or {})},
        "domain": {"min": [0, 0, 0], "max": [0.12, 0.12, 0.4], "wall": {"friction": 0.0}},
        "sintering": {"enabled": False},  # cohesion would add to the pressure: test pressure alone
        "snow": {"stiffness": 400.0, "pressure_force": pressure_force,
                 "viscosity": {"yield_stress": 0.0, "flow_index": 1.0, "consistency": ETA}},
        "regions": [{"shape": "box", "min": [0, 0, 0], "max": [0.12, 0.12, 0.25]}],
    })
    sim = snowsim.Simulation(sc)
    sim.advance(1.0)
    slopes, moments = [], []
    for _ in range(25):
        sim.advance(0.02)
        st = sim.state
        sel = interior(st, sim.model.sph.h, np.percentile(st.x[:, 2], 99.5))
        slopes.append(np.polyfit(st.x[sel, 2], st.p[sel], 1)[0])
        moments.append(gradient_moment(st, sim.model.sph, sel))
    sim.mean_slope = float(np.mean(slopes))
    sim.mean_moment = float(np.mean(moments))
    return sim


def interior(st, h, top):
    x = st.x
    return (np.all((x[:, :2] > 2 * h) & (x[:, :2] < 0.12 - 2 * h), axis=1)
            & (x[:, 2] > 2 * h) & (x[:, 2] < top - 2 * h))
