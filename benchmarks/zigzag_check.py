"""Is a resting scene carrying a period-2 (zigzag) mode, and what removes it?

usage: python benchmarks/zigzag_check.py heat-drop --courant 4.0 --fps 30 --at 1.0
       python benchmarks/zigzag_check.py heat-drop --courant 4.0 --at 1.0 --tolerance 3e-4 1e-4
       python benchmarks/zigzag_check.py stomp --at 0.35 --fps 60

Runs the scene frame by frame (as ``snowsim run`` does) to ``--at`` simulated seconds, then from
that state (``copy.deepcopy`` of the simulation, so each branch starts from the same bits) steps
``--steps`` steps with the scene's viscosity tolerance and with each ``--tolerance``.  For each
branch it prints one JSON line:

* ``corr_v``, ``corr_a_visc``: the median correlation of successive step-to-step changes of the
  snow's velocities and viscous accelerations, ``(d_n . d_n+1) / (|d_n| |d_n+1|)``.  A zigzag
  (every other step the same change, reversed) reads near -1; a steady or slowly drifting flow
  positive;
* ``dv_per_step``: the median norm of the velocity change over the snow [m/s];
* ``cg_per_step``; ``where``: the mean position [m] of the 20 particles whose velocity
  alternates most.

docs/performance.md#corner-zigzag was measured with the scripts this condenses.
"""

from __future__ import annotations

import argparse
import copy
import json

import numpy as np

import snowsim


def branch(sim0, frame, fps, steps, tolerance=None):
    sim = copy.deepcopy(sim0)
    st, stats = sim.state, sim.stats
    if tolerance is not None:
        sim.stage("implicit_viscosity").solver.tol = tolerance
    snow = st.body < 0
    v, a = [], []
    cg0 = stats.cg_iterations
    target = (frame + 1) / fps
    for _ in range(steps):
        if st.time >= target - 1e-9:
            frame += 1
            target = (frame + 1) / fps
        sim.step(target)
        v.append(st.v[snow].astype(np.float64))
        a.append(st.a_visc[snow].astype(np.float64))

    def corr(h):
        d = np.diff(np.array(h), axis=0).reshape(len(h) - 1, -1)
        n = np.linalg.norm(d, axis=1)
        return float(np.median([d[i] @ d[i + 1] / (n[i] * n[i + 1] + 1e-300) for i in range(len(d) - 1)])), d

    cv, dv = corr(v)
    ca, _ = corr(a)
    alt = np.abs(dv.reshape(len(dv), -1, 3)).mean(0).sum(1)
    top = np.argsort(alt)[-20:]
    return {"tolerance": tolerance if tolerance is not None else "scene", "corr_v": round(cv, 3),
            "corr_a_visc": round(ca, 3), "dv_per_step": float(f"{np.median(np.linalg.norm(dv, axis=1)):.3g}"),
            "cg_per_step": round((stats.cg_iterations - cg0) / steps, 2),
            "where": np.round(st.x[snow][top].mean(0), 4).tolist()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--courant", type=float, help="simulation.implicit_courant (default: the scene's)")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--at", type=float, default=1.0, help="branch here [simulated s]")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--tolerance", type=float, nargs="*", default=[], help="viscosity tolerances to branch with")
    a = ap.parse_args()
    ov = {"simulation": {"implicit_courant": a.courant}} if a.courant else {}
    sim = snowsim.Simulation(snowsim.load_scene(a.scene, ov))
    frame = 0
    while sim.state.time < a.at - 1e-9:
        frame += 1
        sim.advance(min(frame / a.fps, a.at) - sim.state.time)
    for tol in [None, *a.tolerance]:
        row = branch(sim, frame, a.fps, a.steps, tol)
        print(json.dumps({"scene": a.scene, "courant": a.courant, "fps": a.fps, "at": a.at, **row}), flush=True)


if __name__ == "__main__":
    main()
