"""A/B speed of the working tree against a baseline commit, in the same run.

usage: python benchmarks/ab.py --baseline HEAD~1 [--scene stomp] [--rounds 3] [-- bench_scene options]

The machine's speed drifts (the same code measured 22-46 steps/s within one
session), so a number from yesterday says little.  This script exports the
baseline commit to a temporary folder (``git archive``), then alternates
baseline and working-tree runs of ``benchmarks/bench_scene.py`` (each a fresh
process, JIT warmed inside it) ``--rounds`` times and reports each pair's
ratio (steps/s; CPU time per step of all threads, less disturbed by other
tenants of the machine; wall seconds per simulated second, which also counts
a change of the time step) and the median ratios.  Options after ``--`` go to bench_scene.py
(default ``--warm 0.6 --window 0.05 --reps 5``).  A whole run (what the speed targets are about:
the impact and the settling included) is ``-- --warm 0.002 --window 1.998 --reps 1``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def export(rev: str, dest: Path) -> Path:
    """Write the tree of ``rev`` to dest (git archive); returns its src folder."""
    tar = dest / "tree.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o", str(tar), rev], check=True)
    with tarfile.open(tar) as t:
        t.extractall(dest / "tree", filter="data")
    return dest / "tree" / "src"


def bench(src: Path, scene: str, extra: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src))
    cmd = [sys.executable, str(ROOT / "benchmarks" / "bench_scene.py"), scene, *extra]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = ["--warm", "0.6", "--window", "0.05", "--reps", "5"]
    if "--" in argv:
        k = argv.index("--")
        argv, extra = argv[:k], argv[k + 1:]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="commit to compare against (e.g. HEAD~1, a hash)")
    ap.add_argument("--scene", default="stomp")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="snowsim-ab-") as tmp:
        base_src = export(a.baseline, Path(tmp))
        rows = []
        for r in range(a.rounds):
            b = bench(base_src, a.scene, extra)["median"]
            w = bench(ROOT / "src", a.scene, extra)["median"]
            ratio = w["steps_per_s"] / b["steps_per_s"]
            cpu_ratio = b["cpu_ms_per_step"] / w["cpu_ms_per_step"]
            sim_ratio = b["wall_s_per_sim_s"] / w["wall_s_per_sim_s"]  # counts a larger time step too
            rows.append({"baseline_steps_per_s": b["steps_per_s"], "work_steps_per_s": w["steps_per_s"],
                         "ratio": ratio, "cpu_ratio": cpu_ratio, "sim_time_ratio": sim_ratio,
                         "baseline_wall_s_per_sim_s": b["wall_s_per_sim_s"],
                         "work_wall_s_per_sim_s": w["wall_s_per_sim_s"],
                         "baseline_cpu_ms_per_step": b["cpu_ms_per_step"], "work_cpu_ms_per_step": w["cpu_ms_per_step"],
                         "baseline_dt_s": b["dt_mean_s"], "work_dt_s": w["dt_mean_s"],
                         "baseline_cg": b["cg_per_step"], "work_cg": w["cg_per_step"]})
            print(f"round {r + 1}: baseline {b['steps_per_s']:.1f} steps/s, working tree "
                  f"{w['steps_per_s']:.1f} steps/s, ratio {ratio:.3f}; CPU {b['cpu_ms_per_step']:.2f} vs "
                  f"{w['cpu_ms_per_step']:.2f} ms/step, ratio {cpu_ratio:.3f}; wall s / sim s "
                  f"{b['wall_s_per_sim_s']:.1f} vs {w['wall_s_per_sim_s']:.1f}, ratio {sim_ratio:.3f}", flush=True)
    med = statistics.median(r["ratio"] for r in rows)
    cpu_med = statistics.median(r["cpu_ratio"] for r in rows)
    sim_med = statistics.median(r["sim_time_ratio"] for r in rows)
    print(json.dumps({"scene": a.scene, "baseline": a.baseline, "bench_args": extra, "rounds": rows,
                      "median_ratio": med, "median_cpu_ratio": cpu_med,
                      "median_sim_time_ratio": sim_med}, indent=2))


if __name__ == "__main__":
    main()
