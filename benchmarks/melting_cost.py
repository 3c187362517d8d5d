"""What the phase change costs per step of ``stomp``: the same scene with and without melting.enabled.

usage: python benchmarks/melting_cost.py [--warm 0.3] [--window 0.05] [--reps 5]

The difference is the melting family: the volume-fraction density and the energy-conserving
pressure on the Wendland kernel (in place of poly6, docs/physics.md#meltwater), the enthalpy rate
and update (phase, rest density, contact radius), the wet yield law and sintering activity, the
scaled pressure mobility.  Each run is warmed (JIT and the first impact) for --warm simulated
seconds, then the runs alternate over --reps windows of --window simulated seconds (so a
disturbance of a shared machine hits all); medians of CPU ms per step (all threads), wall ms
per step, viscosity CG iterations and pressure sweeps per step are reported, and the ratio.
``wet-stomp`` (0 °C, melting under a +30 °C sole) is timed the same way: its steps differ (other
physics), so it is a reference, not the overhead.
"""

import argparse
import json
import statistics
import time

import snowsim
from snowsim import threads


def _sim(name, melting):
    return snowsim.Simulation(snowsim.load_scene(name, {"melting": {"enabled": True}} if melting else None))


def _window(sim, window):
    s0, cg0, p0 = sim.stats.steps, sim.stats.cg_iterations, sim.stats.pressure_iterations
    t, c = time.perf_counter(), time.process_time()
    sim.advance(window)
    steps = sim.stats.steps - s0
    return {"cpu_ms_per_step": 1e3 * (time.process_time() - c) / steps,
            "wall_ms_per_step": 1e3 * (time.perf_counter() - t) / steps, "steps": steps,
            "cg_per_step": (sim.stats.cg_iterations - cg0) / steps,
            "pressure_sweeps_per_step": (sim.stats.pressure_iterations - p0) / steps}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--warm", type=float, default=0.3)
    ap.add_argument("--window", type=float, default=0.05)
    ap.add_argument("--reps", type=int, default=5)
    a = ap.parse_args()
    sims = {"stomp": _sim("stomp", False), "stomp + melting": _sim("stomp", True),
            "wet-stomp": snowsim.Simulation("wet-stomp")}
    for sim in sims.values():
        sim.advance(a.warm)
    rows = {k: [] for k in sims}
    for _ in range(a.reps):
        for k, sim in sims.items():
            rows[k].append(_window(sim, a.window))
    med = {k: {m: statistics.median(r[m] for r in v) for m in ("cpu_ms_per_step", "wall_ms_per_step", "cg_per_step",
                                                                  "pressure_sweeps_per_step")}
           for k, v in rows.items()}
    base = med["stomp"]
    out = {"particles": sims["stomp + melting"].state.n, "median": med,
           "melting_overhead_cpu": med["stomp + melting"]["cpu_ms_per_step"] / base["cpu_ms_per_step"] - 1.0,
           "melting_overhead_wall": med["stomp + melting"]["wall_ms_per_step"] / base["wall_ms_per_step"] - 1.0,
           "threading": threads.report()}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
