"""The benchmark suite: both paper scenes, snow blocks up to 1 M particles, start-up times, memory.

usage: python benchmarks/suite.py [--out benchmarks/results.json] [--blocks 33 65 100] [--quick]
                                 [--splish /tmp/splish-venv] [--plot docs/performance.png]

Every measurement runs in a fresh process (``python benchmarks/suite.py --child ...``) so that
peak memory and start-up are per case:

* scenes ``heat-drop`` and ``stomp``: JIT warmed by the first ``--warm`` simulated seconds,
  then the median over ``--reps`` windows of steps/s, particle-steps/s, wall s per simulated s
  (quiet phases: 0.3-0.55 s, 0.6-0.85 s);
* the same scenes' first ``--run-seconds`` simulated seconds (default 1; 2 runs both scenes to their
  end), impacts included, run as ``snowsim run`` runs them (``Simulation.run``: steps to each frame
  time of the scene's fps, adhesion metrics per frame) but without writing frames, timed from the
  end of the first step as SPlisHSPlasH's runs are (median of ``--reps`` fresh processes;
  SPlisHSPlasH runs as long): what a user waits for;
* snow blocks of n^3 particles (33^3 = 35,937; 65^3 = 274,625; 100^3 = 1,000,000), full
  model (heat and sintering on): warm-up steps, then the median over ``--reps`` batches;
* cold JIT: time from process start to the end of the first step of a small block with an
  empty Numba cache (``NUMBA_CACHE_DIR`` set to a new folder);
* warm start: the same with the cache filled (a second process);
* peak memory per particle: the child's peak resident set size / particles;
* with ``--splish VENV`` (made by ``../shared/peers/setup.sh``): SPlisHSPlasH 2.19 in the same run -
  ``restbox`` and ``pushsphere`` with DFSPH against ``heat-drop`` and ``stomp`` (wall s per simulated
  s; against both the windows and the whole-run case, one SPlisHSPlasH process right after each
  of snowsim's whole-run processes and the ratio the median of those pairs), and a WCSPH dam
  break of about the first block's size against that block (particle-steps/s); the ratios are
  reported.

Results go to ``--out`` as JSON (one record per case, with the machine's CPU count) and are
summarised on stdout; ``--plot FILE`` also draws particle-steps/s against particle count
(matplotlib).  Speed is measured here, never in the test suite.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

T_START = time.perf_counter()


def _child(args) -> dict:
    import snowsim

    if args.case == "run":  # the first args.duration simulated seconds, from the end of the first step
        sim = snowsim.Simulation(snowsim.load_scene(args.name))
        fps = sim.model.time.fps
        sim.step(1.0 / fps)
        first_step = time.perf_counter() - T_START
        t0, s0 = sim.state.time, sim.stats.steps
        t = time.perf_counter()
        sim.run(None, progress=False, duration=args.duration)  # to each frame time, metrics, no output
        wall = time.perf_counter() - t
        steps = sim.stats.steps - s0
        n = sim.state.n
        rec = {"steps_per_s": steps / wall, "particle_steps_per_s": steps / wall * n,
               "wall_s_per_sim_s": wall / (args.duration - t0), "dt_mean_s": (args.duration - t0) / steps,
               "simulated_s": args.duration - t0}
    elif args.case == "scene":
        sim = snowsim.Simulation(snowsim.load_scene(args.name))
        sim.step()
        first_step = time.perf_counter() - T_START
        sim.advance(args.warm)
        rows = []
        for _ in range(args.reps):
            s0 = sim.stats.steps
            t = time.perf_counter()
            sim.advance(args.window)
            wall = time.perf_counter() - t
            steps = sim.stats.steps - s0
            rows.append((steps / wall, wall / args.window, args.window / steps))
        n = sim.state.n
        sps = statistics.median(r[0] for r in rows)
        rec = {"steps_per_s": sps, "particle_steps_per_s": sps * n,
               "wall_s_per_sim_s": statistics.median(r[1] for r in rows),
               "dt_mean_s": statistics.median(r[2] for r in rows),
               "steps_per_s_min": min(r[0] for r in rows), "steps_per_s_max": max(r[0] for r in rows)}
    else:
        sys.path.insert(0, str(Path(__file__).parent))
        from bench_block import block_scene

        sim = snowsim.Simulation(block_scene(args.n))
        sim.step()
        first_step = time.perf_counter() - T_START
        for _ in range(args.settle):
            sim.step()
        rows = []
        for _ in range(args.reps):
            t = time.perf_counter()
            for _ in range(args.steps):
                sim.step()
            rows.append(args.steps / (time.perf_counter() - t))
        n = sim.state.n
        sps = statistics.median(rows)
        rec = {"steps_per_s": sps, "particle_steps_per_s": sps * n, "steps_per_s_min": min(rows),
               "steps_per_s_max": max(rows)}
    rec.update(particles=n, first_step_s=first_step,
               peak_rss_bytes_per_particle=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / n)
    return rec


def _spawn(argv: list[str], env=None, timeout=3600) -> dict:
    p = subprocess.run([sys.executable, __file__, "--child", *argv], capture_output=True, text=True,
                       env=env, timeout=timeout)
    if p.returncode != 0:
        raise RuntimeError(f"benchmark child {argv} failed:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results.json")
    ap.add_argument("--blocks", type=int, nargs="*", default=[33, 65, 100], help="block sides n (n^3 particles)")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run of the suite)")
    ap.add_argument("--run-seconds", type=float, default=1.0,
                    help="simulated seconds of each paper scene's whole-run case (and of SPlisHSPlasH's runs); "
                         "2 covers both scenes to their end")
    ap.add_argument("--plot", type=Path, help="also write a PNG of particle-steps/s against particle count")
    ap.add_argument("--splish", type=Path, help="SPlisHSPlasH venv (../shared/peers/setup.sh): compare in the same run")
    ap.add_argument("--peers", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "peers",
                    help="folder of splish_bench.py")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--case", choices=["scene", "run", "block"], help=argparse.SUPPRESS)
    ap.add_argument("--duration", type=float, default=1.0, help=argparse.SUPPRESS)
    ap.add_argument("--name", help=argparse.SUPPRESS)
    ap.add_argument("--n", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--warm", type=float, default=0.3, help=argparse.SUPPRESS)
    ap.add_argument("--window", type=float, default=0.05, help=argparse.SUPPRESS)
    ap.add_argument("--steps", type=int, default=10, help=argparse.SUPPRESS)
    ap.add_argument("--settle", type=int, default=5, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(_child(a)))
        return
    if a.quick:
        a.run_seconds = min(a.run_seconds, 0.1)

    results = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                           "platform": platform.platform()}, "cases": []}

    def record(name, rec):
        rec = {"case": name, **rec}
        results["cases"].append(rec)
        print(f"{name:>22}: {rec.get('particles', 0):>9,} particles  "
              + (f"{rec['steps_per_s']:8.1f} steps/s  {rec['particle_steps_per_s'] / 1e6:6.3f} M particle-steps/s"
                 if "steps_per_s" in rec else f"{rec['first_step_s']:6.1f} s to the first step")
              + (f"  {rec['wall_s_per_sim_s']:7.1f} wall s / sim s" if "wall_s_per_sim_s" in rec else ""),
              flush=True)

    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        small = ["--case", "block", "--n", "8", "--steps", "1", "--reps", "1", "--settle", "0"]
        rec = _spawn(small, env=env)
        record("cold JIT (512 block)", {"first_step_s": rec["first_step_s"], "particles": rec["particles"]})
        rec = _spawn(small, env=env)
        record("warm start (512 block)", {"first_step_s": rec["first_step_s"], "particles": rec["particles"]})
    # the scenes and blocks below use the default cache (warm after their first run)
    for scene, warm in (("heat-drop", 0.3), ("stomp", 0.6)):
        window = 0.02 if a.quick else 0.05
        record(scene, _spawn(["--case", "scene", "--name", scene, "--warm", str(0.05 if a.quick else warm),
                              "--window", str(window), "--reps", str(a.reps)]))
    peers = {}  # scene -> SPlisHSPlasH runs, each made right after one of snowsim's (pairs share the hour)
    for scene in ("heat-drop", "stomp"):  # median of fresh processes, as SPlisHSPlasH's runs
        duration = a.run_seconds
        recs = []
        for _ in range(a.reps):
            recs.append(_spawn(["--case", "run", "--name", scene, "--duration", str(duration)]))
            if a.splish:
                peers.setdefault(scene, []).append(_splish(a, [*PEER_SCENES[scene], "--stop", f"{duration:g}",
                                                               "--reps", "1"]))
        rec = _median_of(recs, "wall_s_per_sim_s")
        rec["wall_s_per_sim_s_all"] = [r["wall_s_per_sim_s"] for r in recs]
        if a.splish:
            rec["splish_wall_s_per_sim_s_all"] = [p["wall_per_sim_s"] for p in peers[scene]]
        record(f"{scene} first {duration:g} s", rec)
    for n in a.blocks:
        steps = 2 if a.quick else max(3, int(2e6 / n**3))  # about 2 M particle-steps a batch
        record(f"block {n}^3", _spawn(["--case", "block", "--n", str(n), "--steps", str(steps),
                                       "--reps", str(a.reps), "--settle", "2"]))
    if a.splish:
        results["splish"] = splish_comparison(a, results, peers, record)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"results: {a.out}")
    if a.plot:
        plot(results, a.plot)
        print(f"plot: {a.plot}")


def _splish(a, argv: list[str]) -> dict:
    """Run ../shared/peers/splish_bench.py and parse its MEDIAN line."""
    import re

    py = a.splish / "bin" / "python"
    bench = a.peers / "splish_bench.py"
    if not py.exists() or not bench.exists():
        raise SystemExit(f"--splish: need {py} and {bench} (run ../shared/peers/setup.sh first)")
    p = subprocess.run([str(py), str(bench), *argv], capture_output=True, text=True, timeout=3600)
    line = next((ln for ln in p.stdout.splitlines() if ln.startswith("MEDIAN")), None)
    if p.returncode != 0 or line is None:
        raise RuntimeError(f"splish_bench {argv} failed:\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    num = r"([0-9.eE+-]+)"
    out = {"N": int(re.search(r" N=(\d+)", line).group(1)), "raw": line}
    for key in ("wall_per_sim_s", "steps_per_wall_s", "particle_steps_per_s", "dt_mean"):
        out[key] = float(re.search(key + "=" + num, line).group(1))
    return out


# SPlisHSPlasH's scene comparable to each paper scene (../shared/peers/splish_scenes.py), DFSPH
PEER_SCENES = {"heat-drop": ["--scene", "restbox", "--n", "16", "8", "16", "--method", "dfsph"],
               "stomp": ["--scene", "pushsphere", "--n", "16", "16", "16", "--method", "dfsph"]}


def _median_of(runs: list[dict], key: str) -> dict:
    """The run with the median value of key (an odd count: the middle one)."""
    return dict(sorted(runs, key=lambda r: r[key])[len(runs) // 2])


def splish_comparison(a, results: dict, peers: dict, record) -> list:
    """SPlisHSPlasH cases beside the snowsim ones measured above; ratios snowsim / SPlisHSPlasH.

    peers: the SPlisHSPlasH runs made between snowsim's whole-run processes (one after each); the
    wall-time ratio of the whole run is the median of those pairs' ratios, each pair measured
    within a minute, so a change of the machine's speed between the two programs' runs matters less.
    """
    by_case = {c["case"]: c for c in results["cases"]}
    rows = []
    for ours in ("heat-drop", "stomp"):
        scene = PEER_SCENES[ours][1]
        peer = _median_of(peers[ours], "wall_per_sim_s")
        mine = by_case[ours]
        first = by_case[f"{ours} first {a.run_seconds:g} s"]  # its processes alternated with peers[ours]
        pairs = [w / p["wall_per_sim_s"] for w, p in zip(first["wall_s_per_sim_s_all"], peers[ours], strict=False)]
        # per step (steps/s) and per time step (mean dt): where the wall-time ratio comes from
        rows.append({"snowsim": ours, "splish": f"{scene} dfsph", "splish_particles": peer["N"],
                     "splish_wall_s_per_sim_s": peer["wall_per_sim_s"], "splish_steps_per_s": peer["steps_per_wall_s"],
                     "splish_dt_mean_s": peer["dt_mean"],
                     "snowsim_wall_s_per_sim_s": mine["wall_s_per_sim_s"],
                     "ratio_wall_s_per_sim_s": mine["wall_s_per_sim_s"] / peer["wall_per_sim_s"],
                     "snowsim_first_wall_s_per_sim_s": first["wall_s_per_sim_s"],
                     "ratio_first_wall_s_per_sim_s": statistics.median(pairs), "ratio_first_pairs": pairs,
                     "snowsim_first_steps_per_s": first["steps_per_s"], "snowsim_first_dt_mean_s": first["dt_mean_s"],
                     "ratio_first_steps_per_s": first["steps_per_s"] / peer["steps_per_wall_s"]})
        print(f"{scene + ' dfsph':>22}: {peer['N']:>9,} particles  {peer['steps_per_wall_s']:8.1f} steps/s  "
              f"{peer['wall_per_sim_s']:7.2f} wall s / sim s  -> snowsim {ours} is "
              f"{rows[-1]['ratio_wall_s_per_sim_s']:.1f}x the wall time (quiet window), "
              f"{rows[-1]['ratio_first_wall_s_per_sim_s']:.1f}x over its first {a.run_seconds:g} s "
              f"({rows[-1]['ratio_first_steps_per_s']:.2f}x the steps/s at "
              f"{first['dt_mean_s'] * 1e3:.2f} ms against {peer['dt_mean'] * 1e3:.2f} ms steps)",
              flush=True)
    if a.blocks:
        n = a.blocks[0]
        mine = by_case[f"block {n}^3"]
        nx = max(2, round(n * 0.97))
        peer = _splish(a, ["--scene", "dambreak", "--n", str(nx), str(n + 1), str(nx), "--method", "wcsph",
                           "--stop", "0.05", "--reps", "1"])
        rows.append({"snowsim": f"block {n}^3", "splish": "dambreak wcsph", "splish_particles": peer["N"],
                     "splish_particle_steps_per_s": peer["particle_steps_per_s"],
                     "snowsim_particle_steps_per_s": mine["particle_steps_per_s"],
                     "ratio_particle_steps_per_s": mine["particle_steps_per_s"] / peer["particle_steps_per_s"]})
        print(f"{'dambreak wcsph':>22}: {peer['N']:>9,} particles  {peer['particle_steps_per_s'] / 1e6:6.3f} M "
              f"particle-steps/s -> snowsim block {n}^3 at {rows[-1]['ratio_particle_steps_per_s']:.2f}x", flush=True)
    return rows


def plot(results: dict, path: Path):
    """Particle-steps/s against particle count (log-log) for every timed case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = [c for c in results["cases"] if "particle_steps_per_s" in c]
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    blocks = [c for c in cases if c["case"].startswith("block")]
    ax.plot([c["particles"] for c in blocks], [c["particle_steps_per_s"] for c in blocks], "o-", label="snow block")
    for c in cases:
        if not c["case"].startswith("block") and " first " not in c["case"]:  # the windows, not the first second
            ax.plot(c["particles"], c["particle_steps_per_s"], "s", label=c["case"])
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("particles")
    ax.set_ylabel("particle-steps / s")
    ax.set_title(f"snowsim, full model, {results['machine']['cpus']} CPU cores")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
