"""What the phase change costs per step of ``stomp``: the same scene with and without melting.enabled.

usage: python benchmarks/melting_cost.py [--duration 2.0] [--window 0.05] [--reps 1]

The difference is the melting family: the volume-fraction density and the energy-conserving
pressure on the Wendland kernel (in place of poly6, docs/physics.md#meltwater), the enthalpy rate
and update (phase, rest density, contact radius), the wet yield law and sintering activity, the
scaled pressure mobility.

Every configuration is first run for 0.02 s to compile its kernels (Numba's cache then serves the
timed runs).  The timed runs cover the whole scene (--duration simulated seconds) from t = 0; they
advance in turn, --window simulated seconds each, so a disturbance of a shared machine hits all of
them.  Reported per run and per part of the stomp (press 0-0.15 s, stand 0.15-0.45 s, lift and
after): CPU ms per step (all threads), wall ms per step, steps, viscosity CG iterations and
pressure sweeps per step; and the overhead of melting on the whole run's mean step.  The whole run
is the figure: an event (a give-way of the snowpack, docs/physics.md#yield-check) can fall inside
a short window in one run and outside it in the other, and the window then measures when it
happens, not what melting costs.  ``wet-stomp`` (0 °C, melting under a +30 °C sole)
is timed the same way: its steps differ (other physics), so it is a reference, not the overhead.
"""

import argparse
import json
import statistics
import time

import snowsim
from snowsim import threads

PARTS = (("press", 0.0, 0.15), ("stand", 0.15, 0.45), ("lift", 0.45, 1e9))
METRICS = ("cpu_ms_per_step", "wall_ms_per_step", "steps", "cg_per_step", "pressure_sweeps_per_step")


def _scene(name, melting, duration):
    over = {"simulation": {"duration": duration}}
    if melting:
        over["melting"] = {"enabled": True}
    return snowsim.load_scene(name, over)


CONFIGS = {"stomp": ("stomp", False), "stomp + melting": ("stomp", True), "wet-stomp": ("wet-stomp", False)}


def _totals(windows):
    steps = sum(w["steps"] for w in windows)
    return {"cpu_ms_per_step": 1e3 * sum(w["cpu"] for w in windows) / steps,
            "wall_ms_per_step": 1e3 * sum(w["wall"] for w in windows) / steps, "steps": steps,
            "cg_per_step": sum(w["cg"] for w in windows) / steps,
            "pressure_sweeps_per_step": sum(w["sweeps"] for w in windows) / steps}


def _timed_run(sims, duration, window):
    """Advance all sims from t = 0 to duration in turns of ``window``; per sim its list of windows."""
    log = {k: [] for k in sims}
    t = 0.0
    while t < duration - 1e-9:
        step = min(window, duration - t)
        for k, sim in sims.items():
            s0, cg0, p0 = sim.stats.steps, sim.stats.cg_iterations, sim.stats.pressure_iterations
            w0, c0 = time.perf_counter(), time.process_time()
            sim.advance(step)
            log[k].append({"t0": t, "cpu": time.process_time() - c0, "wall": time.perf_counter() - w0,
                           "steps": sim.stats.steps - s0, "cg": sim.stats.cg_iterations - cg0,
                           "sweeps": sim.stats.pressure_iterations - p0})
        t += step
    return log


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds of each timed run")
    ap.add_argument("--window", type=float, default=0.05, help="simulated seconds a run advances in its turn")
    ap.add_argument("--reps", type=int, default=1, help="timed runs of each configuration (medians reported)")
    a = ap.parse_args()
    for name, melting in CONFIGS.values():  # compile (or load from Numba's cache)
        snowsim.Simulation(_scene(name, melting, 0.02)).advance(0.02)
    reps = []
    for _ in range(a.reps):
        sims = {k: snowsim.Simulation(_scene(name, melting, a.duration)) for k, (name, melting) in CONFIGS.items()}
        log = _timed_run(sims, a.duration, a.window)
        rep = {}
        for k, windows in log.items():
            rep[k] = {"whole": _totals(windows)}
            for part, lo, hi in PARTS:
                sel = [w for w in windows if lo - 1e-9 <= w["t0"] < hi - 1e-9]
                if sel:
                    rep[k][part] = _totals(sel)
        reps.append(rep)
    med = {k: {part: {m: statistics.median(r[k][part][m] for r in reps) for m in METRICS} for part in reps[0][k]}
           for k in CONFIGS}
    base, melt = med["stomp"], med["stomp + melting"]
    out = {"particles": sims["stomp + melting"].state.n, "duration": a.duration, "reps": a.reps, "median": med,
           "melting_overhead_cpu": {p: melt[p]["cpu_ms_per_step"] / base[p]["cpu_ms_per_step"] - 1.0 for p in base},
           "melting_overhead_wall": {p: melt[p]["wall_ms_per_step"] / base[p]["wall_ms_per_step"] - 1.0 for p in base},
           "threading": threads.report()}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
