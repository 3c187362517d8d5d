"""Steps per second of a snow block, JIT warm, median over repeats.

usage: python benchmarks/bench_block.py [--n 16] [--steps 50] [--reps 7] [--json out.json]

Builds a cubic block of n^3 particles (default 16^3 = 4,096) of the default
snow, warms the JIT (and lets the block settle for --settle steps), then times
--reps batches of --steps steps and reports the median batch as steps/s and
particle-steps/s, with min and max.  Also reports the mean conjugate-gradient
iterations of the implicit viscosity in the timed steps.
"""

import argparse
import json
import statistics
import time

import snowsim


def block_scene(n: int, spacing: float = 0.01):
    side = n * spacing
    return snowsim.parse_scene(f"""
name = "bench-block-{n}"
[domain]
min = [0.0, 0.0, 0.0]
max = [{2.5 * side}, {2.5 * side}, {1.5 * side}]
[snow]
spacing = {spacing}
[[regions]]
shape = "box"
min = [{0.75 * side}, {0.75 * side}, 0.0]
max = [{1.75 * side}, {1.75 * side}, {side}]
""", "bench")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--settle", type=int, default=100)
    ap.add_argument("--json")
    a = ap.parse_args()
    t0 = time.perf_counter()
    sim = snowsim.Simulation(block_scene(a.n))
    sim.step()
    first = time.perf_counter() - t0
    for _ in range(a.settle):
        sim.step()
    rates, its = [], []
    for _ in range(a.reps):
        it0, s0 = sim.stats.cg_iterations, sim.stats.steps
        t = time.perf_counter()
        for _ in range(a.steps):
            sim.step()
        rates.append(a.steps / (time.perf_counter() - t))
        its.append((sim.stats.cg_iterations - it0) / (sim.stats.steps - s0))
    med = statistics.median(rates)
    res = {"particles": sim.state.n, "steps_per_s_median": med, "steps_per_s_min": min(rates),
           "steps_per_s_max": max(rates), "particle_steps_per_s": med * sim.state.n,
           "cg_iterations_mean": statistics.mean(its), "dt_mean_s": sim.stats.dt_sum / sim.stats.steps,
           "first_step_s": first, "reps": a.reps, "steps_per_rep": a.steps}
    print(json.dumps(res, indent=2))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    main()
