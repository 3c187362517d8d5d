"""What the time step costs in accuracy: a paper scene at several acoustic Courant numbers.

usage: python benchmarks/timestep_study.py heat-drop [--courant 0.75 1.5 3.0] [--until 2.0]
       python benchmarks/timestep_study.py stomp --courant 1.0 1.5 2.0 --until 0.95 --fps 60 50
       python benchmarks/timestep_study.py heat-drop --override '{"snow": {"viscosity": {"eta_updates": 0}}}'

For each Courant number (``simulation.implicit_courant``, the step bound ``C h / c``) and frame
rate, one fresh simulation runs to ``--until`` simulated seconds in frame-sized advances (the
frame times clip steps, as in ``snowsim run``) and prints one JSON line: the first body's
centre height [cm], the snow's mean temperature [°C], the count of snow particles attached to
each body at the frame nearest ``--attached-at`` and at the end (the adhesion metric of ``snowsim run``), the
steps, the CG iterations, eta updates and pressure sweeps per step, which limit set the steps,
and the wall time. docs/performance.md, *What bounds the time step*, was measured with it.
"""

from __future__ import annotations

import argparse
import copy
import json
import time

import snowsim
from snowsim.metrics import AdhesionMetrics


def one_run(scene: str, courant: float, fps: float, until: float, attached_at: float, override: dict,
            rest_from: float) -> dict:
    ov = copy.deepcopy(override)
    ov.setdefault("simulation", {})["implicit_courant"] = courant
    sim = snowsim.Simulation(snowsim.load_scene(scene, ov))
    st = sim.state
    names = list(st.bodies.names)
    metrics = AdhesionMetrics(sim.model.metrics, names)
    attached, k, heights = None, 0, []
    t0 = time.perf_counter()
    while st.time < until - 1e-9:
        k += 1
        sim.advance(min(k / fps, until) - st.time)
        if names and st.time >= rest_from - 1e-9:
            heights.append(float(st.bodies.X[0, 2]))
        if attached is None and st.time >= attached_at - 0.5 / fps:
            row = metrics.measure(st, k)
            attached = {b: int(row[f"attached_count[{b}]"]) for b in names}
    wall = time.perf_counter() - t0
    end = metrics.measure(st, k + 1) if names else {}
    s = sim.stats
    return {"scene": scene, "courant": courant, "fps": fps, "until_s": until, "override": override,
            "body_z_cm": round(float(st.bodies.X[0, 2]) * 100.0, 3) if names else None,
            f"body_z_mean_from_{rest_from:g}_s_cm": round(sum(heights) / len(heights) * 100.0, 4) if heights else None,
            "snow_T_mean_C": round(float(st.T[st.body < 0].mean()), 4),
            f"attached_at_{attached_at:g}_s": attached,
            "attached_at_end": {b: int(end[f"attached_count[{b}]"]) for b in names}, "steps": s.steps,
            "cg_per_step": round(s.cg_iterations / s.steps, 2),
            "eta_updates_per_step": round(s.eta_updates / s.steps, 2),
            "pressure_sweeps_per_step": round(s.pressure_iterations / s.steps, 2),
            "limiters": s.limiter_counts, "wall_s": round(wall, 1)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--courant", type=float, nargs="+", default=[0.75, 1.5, 3.0])
    ap.add_argument("--fps", type=float, nargs="+", default=[60.0])
    ap.add_argument("--until", type=float, default=2.0, help="simulated seconds")
    ap.add_argument("--attached-at", type=float, default=0.9, help="when to count the attached snow [s]")
    ap.add_argument("--override", type=json.loads, default={}, help="scene keys to merge (JSON)")
    ap.add_argument("--rest-from", type=float, default=1.0,
                    help="the first body's mean height over the frames from this time on [s] (at rest)")
    a = ap.parse_args()
    for c in a.courant:
        for fps in a.fps:
            print(json.dumps(one_run(a.scene, c, fps, a.until, a.attached_at, a.override, a.rest_from)), flush=True)


if __name__ == "__main__":
    main()
