"""Whole runs of one scene in two configurations, advanced in turn in one process: wall s per simulated s.

usage: python benchmarks/paired_runs.py stomp --a '{}' --b '{"snow": {"viscosity": {"hourglass_control": 0}}}'
                                        [--b-set "bodies[0].sintering=9e8"] [--chunk 0.05] [--until 2.0]

Both simulations are built, compiled by a 0.02 s run of each (the JIT is not timed), then
advanced ``--chunk`` simulated seconds at a time, A then B, to ``--until`` (the scene's
duration by default).  Alternating in short chunks puts both under the same machine load,
which drifts within minutes on a shared machine; the ratio is what to quote.  No frames are
written (``Simulation.advance``).  Reports per configuration the wall and CPU seconds, the
wall seconds per simulated second, steps, mean dt and CG iterations per step, and the ratio
B / A of the wall time.  ``--a-set`` / ``--b-set KEY=VALUE`` (repeatable, the value in TOML
syntax) set one key path as ``snowsim sweep --set`` does, e.g. a list entry, which an override
cannot (it replaces lists whole).
"""

import argparse
import json
import time
import tomllib

import snowsim


def _setting(text):
    """KEY=VALUE -> (key path, the value read as TOML, or the text itself)."""
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key.strip(), tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        return key.strip(), value


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--a", type=json.loads, default={}, help="scene keys to merge for A (JSON)")
    ap.add_argument("--b", type=json.loads, default={}, help="scene keys to merge for B (JSON)")
    ap.add_argument("--a-set", action="append", default=[], type=_setting, help="KEY=VALUE for A (repeatable)")
    ap.add_argument("--b-set", action="append", default=[], type=_setting, help="KEY=VALUE for B (repeatable)")
    ap.add_argument("--chunk", type=float, default=0.05, help="simulated seconds per turn")
    ap.add_argument("--until", type=float, default=None, help="simulated end time (default: the scene's duration)")
    a = ap.parse_args()
    configs = (("A", a.a, a.a_set), ("B", a.b, a.b_set))
    sims = {k: snowsim.Simulation(snowsim.load_scene(a.scene, o or None, sets)) for k, o, sets in configs}
    until = a.until if a.until is not None else sims["A"].scene.config["simulation"]["duration"]
    for s in sims.values():  # compile; the timed run starts from this state
        s.advance(0.02)
    wall = {k: 0.0 for k in sims}
    cpu = {k: 0.0 for k in sims}
    s0 = {k: (s.stats.steps, s.stats.cg_iterations, s.state.time) for k, s in sims.items()}
    while any(s.state.time < until - 1e-9 for s in sims.values()):
        for k, s in sims.items():
            step = min(a.chunk, until - s.state.time)
            if step <= 1e-9:
                continue
            t, c = time.perf_counter(), time.process_time()
            s.advance(step)
            wall[k] += time.perf_counter() - t
            cpu[k] += time.process_time() - c
    out = {"scene": a.scene, "until_s": until, "A": a.a, "B": a.b, "A_set": a.a_set, "B_set": a.b_set}
    for k, s in sims.items():
        steps = s.stats.steps - s0[k][0]
        span = s.state.time - s0[k][2]
        out[k + "_result"] = {"wall_s": wall[k], "cpu_s": cpu[k], "wall_s_per_sim_s": wall[k] / span,
                              "steps": steps, "dt_mean_s": span / steps,
                              "cg_per_step": (s.stats.cg_iterations - s0[k][1]) / steps}
    out["wall_ratio_B_over_A"] = wall["B"] / wall["A"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
