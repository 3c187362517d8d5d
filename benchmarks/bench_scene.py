"""Steps per second and wall seconds per simulated second of a built-in scene, JIT warm.

usage: python benchmarks/bench_scene.py heat-drop [--warm 0.3] [--window 0.05] [--reps 5] [--override JSON]

--override merges scene keys, e.g. '{"snow": {"viscosity": {"warm_start": true}}}'.

Runs the scene for --warm simulated seconds (JIT compile and the first
impact), then times --reps consecutive windows of --window simulated seconds
and reports the medians (steps/s, wall s per simulated s, CPU ms per step of
all threads, mean dt, CG iterations per step).  CPU time is less disturbed by
other tenants of a shared machine than wall time (benchmarks/ab.py shows both).
"""

import argparse
import json
import statistics
import time

import snowsim


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--warm", type=float, default=0.3)
    ap.add_argument("--window", type=float, default=0.05)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--override", type=json.loads, default=None, help="scene keys to merge (JSON)")
    a = ap.parse_args()
    sim = snowsim.Simulation(snowsim.load_scene(a.scene, a.override))
    sim.advance(a.warm)
    rows = []
    for _ in range(a.reps):
        s0, it0 = sim.stats.steps, sim.stats.cg_iterations
        t, c = time.perf_counter(), time.process_time()
        sim.advance(a.window)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        steps = sim.stats.steps - s0
        rows.append({"steps_per_s": steps / wall, "wall_s_per_sim_s": wall / a.window,
                     "cpu_ms_per_step": 1e3 * cpu / steps,
                     "dt_mean_s": a.window / steps, "cg_per_step": (sim.stats.cg_iterations - it0) / steps})
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    print(json.dumps({"scene": a.scene, "override": a.override, "particles": sim.state.n, "median": med,
                      "min_steps_per_s": min(r["steps_per_s"] for r in rows),
                      "max_steps_per_s": max(r["steps_per_s"] for r in rows)}, indent=2))


if __name__ == "__main__":
    main()
