"""What a sweep costs: 8 short points as 2 workers x 1 thread, 1 worker x 2 threads, and one
``snowsim run`` after another; and the sweep's own overhead per point on warm workers.

usage: python benchmarks/bench_sweep.py [--scene stomp] [--duration 0.2] [--points 8] [--rounds 1]

Each round runs, in turn (the order rotates between rounds so that drift in the machine's speed
falls on all three):
  * sequential: ``snowsim run POINT.toml --out ...`` for each point, one process after another,
    all cores (what a user does by hand);
  * ``snowsim sweep --workers 2 --threads-per-worker 1`` and ``--workers 1 --threads-per-worker 2``:
    whole commands, the cluster's start-up included.
The kernels are compiled (and cached) first.  Then, on a LocalCluster of 1 worker x all cores
already warm (one point run on it first), ``snowsim.sweep`` of the same points: the overhead per
point is its wall time less the points' own task times, divided by the points.  Prints JSON.
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _cli(*args) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "snowsim", *args], check=True, capture_output=True)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="stomp")
    ap.add_argument("--duration", type=float, default=0.2)
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=1)
    a = ap.parse_args()
    import snowsim
    from snowsim.sweeps import dask_distributed, plan

    ncores = dask_distributed.cores()
    spec = f"snow.temperature=-20:0:{a.points}"
    axes = [plan.parse_set(spec)]
    points = plan.make_points(a.scene, axes, {"simulation": {"duration": a.duration}})
    times = {"sequential": [], "sweep_2x1": [], "sweep_1x2": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _cli("run", a.scene, "--out", str(tmp / "warm"), "--duration", "0.02", "--quiet")  # compile / load the cache
        for p in points:
            (tmp / f"{p.name}.toml").write_text(p.scene_toml)

        def sequential(r):
            return sum(_cli("run", str(tmp / f"{p.name}.toml"), "--out", str(tmp / f"seq{r}" / p.name), "--quiet")
                       for p in points)

        def sweep(workers, threads):
            def go(r):
                return _cli("sweep", a.scene, "--set", spec, "--duration", str(a.duration), "--no-frames",
                            "--workers", str(workers), "--threads-per-worker", str(threads), "--quiet",
                            "--out", str(tmp / f"sw{workers}x{threads}-{r}"))
            return go

        runs = [("sequential", sequential), ("sweep_2x1", sweep(2, 1)), ("sweep_1x2", sweep(1, 2))]
        for r in range(a.rounds):
            for name, fn in runs[r % 3:] + runs[:r % 3]:
                times[name].append(fn(r))
                print(f"round {r}: {name} {times[name][-1]:.1f} s", file=sys.stderr)
        # the sweep's own overhead on warm workers
        from distributed import Client, LocalCluster

        env = {k: str(ncores) for k in ("SNOWSIM_THREADS", "NUMBA_NUM_THREADS", "OMP_NUM_THREADS")}
        lc = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0", env=env)
        client = Client(lc)
        try:
            snowsim.sweep(a.scene, {"snow.temperature": [-1.0]}, tmp / "warm-sweep", duration=a.duration,
                          scheduler=lc.scheduler_address, threads_per_worker=ncores, frames=False, progress=False)
            t0 = time.perf_counter()
            rows = snowsim.sweep(a.scene, [spec], tmp / "overhead", duration=a.duration,
                                 scheduler=lc.scheduler_address, threads_per_worker=ncores, frames=False,
                                 progress=False)
            wall = time.perf_counter() - t0
            journal = [json.loads(x) for x in (tmp / "overhead" / "sweep.jsonl").read_text().splitlines()]
        finally:
            client.close()
            lc.close()
    task = sum(e["wall_time_s"] for e in journal if e["event"] == "completed")
    run = sum(r["wall_time_s"] for r in rows)
    n = len(points)
    out = {
        "scene": a.scene, "duration_s": a.duration, "points": n, "cores": ncores, "rounds": a.rounds,
        **{k: {"median_s": statistics.median(v), "all_s": [round(x, 2) for x in v]} for k, v in times.items()},
        "warm_overhead": {
            "sweep_wall_s": wall, "task_s": task, "run_loop_s": run,
            "per_point_s": (wall - task) / n,  # Dask, planning, table, journal, plot
            "per_point_with_setup_s": (wall - run) / n,  # + parsing the scene and building the Simulation
        },
        "snowsim_version": snowsim.__version__,
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
