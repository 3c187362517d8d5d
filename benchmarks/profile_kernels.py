"""Where the time of a step goes: wall time per compiled kernel, JIT warm.

usage: python benchmarks/profile_kernels.py stomp [--warm 0.6] [--steps 200] [--override JSON]
       python benchmarks/profile_kernels.py --block 16

Wraps every kernel the stages call (the module-level functions of ``snowsim.stages.*``
and of the physics modules, the implicit solvers' included) in a timer, runs ``--steps``
steps after ``--warm`` simulated seconds, and prints each kernel's share of the step time,
calls per step and time per call, then the wall time of every stage of the step.  The
wrappers add a few microseconds per call; the total is compared with an unwrapped run of
the same steps so the overhead is visible.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
import time
from collections import defaultdict
from pathlib import Path

import snowsim
import snowsim.physics
import snowsim.stages


def _modules():
    """The stage modules and the physics modules (kernels called through either)."""
    out = []
    for pkg in (snowsim.stages, snowsim.physics):
        for info in pkgutil.iter_modules(pkg.__path__):
            out.append(importlib.import_module(f"{pkg.__name__}.{info.name}"))
    return out


def _instrument(modules, totals, counts):
    originals = []
    for mod in modules:
        for name in dir(mod):
            fn = getattr(mod, name)
            if not callable(fn) or name.startswith("_") or isinstance(fn, type):
                continue
            if not (hasattr(fn, "py_func") or hasattr(fn, "__wrapped__") or name in ("air_temperature",)):
                continue

            def wrap(f, key):
                def timed(*a, **k):
                    t = time.perf_counter()
                    out = f(*a, **k)
                    totals[key] += time.perf_counter() - t
                    counts[key] += 1
                    return out
                return timed

            originals.append((mod, name, fn))
            setattr(mod, name, wrap(fn, name))
    return originals


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default=None)
    ap.add_argument("--block", type=int, help="profile an n^3 snow block instead of a scene")
    ap.add_argument("--warm", type=float, default=0.3)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--override", type=json.loads, default=None, help="scene keys to merge (JSON)")
    a = ap.parse_args()
    if a.block:
        sys.path.insert(0, str(Path(__file__).parent))
        from bench_block import block_scene

        sim = snowsim.Simulation(block_scene(a.block))
        for _ in range(20):
            sim.step()
    else:
        sim = snowsim.Simulation(snowsim.load_scene(a.scene or "stomp", a.override))
        sim.advance(a.warm)
    t = time.perf_counter()
    for _ in range(a.steps):
        sim.step()
    plain = (time.perf_counter() - t) / a.steps
    totals, counts = defaultdict(float), defaultdict(int)
    originals = _instrument(_modules(), totals, counts)
    stage_time = defaultdict(float)
    for stage in sim.stages:  # time every stage's launcher too
        def timed(state, step, _apply=stage.apply, _name=stage.name):
            t = time.perf_counter()
            _apply(state, step)
            stage_time[_name] += time.perf_counter() - t
        stage.apply = timed
    t = time.perf_counter()
    for _ in range(a.steps):
        sim.step()
    wrapped = (time.perf_counter() - t) / a.steps
    for mod, name, fn in originals:
        setattr(mod, name, fn)
    for stage in sim.stages:
        del stage.apply  # back to the class's method
    print(f"{sim.state.n:,} particles, {a.steps} steps: {1e3 * plain:.2f} ms/step unwrapped, "
          f"{1e3 * wrapped:.2f} ms/step wrapped")
    print(f"{'kernel':<36} {'share':>6} {'ms/step':>8} {'calls/step':>10} {'us/call':>8}")
    rest = wrapped
    for name, tot in sorted(totals.items(), key=lambda kv: -kv[1]):
        per = tot / a.steps
        rest -= per
        print(f"{name:<36} {100 * per / wrapped:5.1f}% {1e3 * per:8.3f} {counts[name] / a.steps:10.1f} "
              f"{1e6 * tot / counts[name]:8.1f}")
    print(f"{'(not in a wrapped kernel)':<36} {100 * rest / wrapped:5.1f}% {1e3 * rest:8.3f}")
    print(f"\n{'stage':<36} {'share':>6} {'ms/step':>8}")
    for name, tot in stage_time.items():
        print(f"{name:<36} {100 * tot / a.steps / wrapped:5.1f}% {1e3 * tot / a.steps:8.3f}")


if __name__ == "__main__":
    main()
