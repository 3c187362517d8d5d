"""Parameter sweeps on ``dask.distributed``: the same scene over a grid of values, one run per point.

``sweep("stomp", {"snow.temperature": "-20:0:6"}, out="out/sweep")`` runs every
combination of the swept keys (``plan.make_points``) as an ordinary run folder
``out/runs/<key=value,...>/`` (its own ``scene.resolved.toml``, ``metrics.csv``,
``summary.json``, frames unless ``frames=False``), on a Dask ``LocalCluster``
or an existing scheduler (``dask_distributed``), and collects one row per point
into ``out/sweep.csv`` and the main metric into ``out/sweep.png`` (``table``).

Re-running a sweep skips the points that completed with the same resolved
scene and runs the failed, interrupted and missing ones; ``out/sweep.jsonl``
records every point's end (completed, failed, skipped, interrupted) across
re-runs.  Layout and columns: docs/output-format.md, "Sweeps".
"""

from __future__ import annotations

import datetime
import json
from pathlib import Path

from .plan import DEFAULT_SEED_KEY, Axis, Point, SweepError, make_axis, make_points, parse_set, seed_axis

__all__ = ["Axis", "Point", "SweepError", "make_axis", "make_points", "parse_set", "sweep", "DEFAULT_SEED_KEY"]

LOCK = ".sweep.lock"


def axes_from(settings) -> list[Axis]:
    """Axes from ``["key=values", ...]`` (the command line's ``--set``) or ``{key: values}`` where
    values is a list or a ``"start:stop:count"`` / ``"a,b,c"`` string."""
    if isinstance(settings, dict):
        return [parse_set(f"{key}={values}") if isinstance(values, str) else make_axis(key, values)
                for key, values in settings.items()]
    if isinstance(settings, str):
        settings = [settings]
    return [parse_set(s) for s in settings]


def sweep(scene: str, settings, out: str | Path, seeds: int = 1, seed_key: str = DEFAULT_SEED_KEY,
          workers: int | None = None, threads_per_worker: int | None = None, scheduler: str | None = None,
          frames: bool = True, duration: float | None = None, fps: float | None = None,
          metric: str | None = None, progress: bool = True, checkpoint_every: int = 10,
          plot: bool = True) -> list[dict]:
    """Run ``scene`` (a built-in name or a scene file) at every combination of ``settings``.

    settings: ``{key: values}`` or ``["key=values", ...]`` (see :func:`axes_from`); seeds: replicates of
    each point with ``seed_key`` = 0 .. seeds-1; workers, threads_per_worker: the LocalCluster's
    processes and each point's Numba threads (default: one single-threaded worker per core);
    scheduler: the address of an existing Dask scheduler instead; frames: write each point's frames;
    duration, fps: override the scene's; metric: the column plotted (default: the first body's
    max attached mass).

    Returns the table, one dict per point (the rows of ``sweep.csv``).  Raises SweepError, before
    anything runs, for a bad key, value, option or scheduler; KeyboardInterrupt (Ctrl-C, SIGTERM)
    after recording the points that finished.
    """
    from ..runner import raise_on_sigterm, restore_sigterm
    from . import table
    from .dask_distributed import Cluster, cores, execute, split
    from .worker import done_before

    axes = axes_from(settings)
    if seeds > 1 or seed_key != DEFAULT_SEED_KEY:
        axes.append(seed_axis(seeds, seed_key))
    over = {"simulation": {k: v for k, v in (("duration", duration), ("fps", fps)) if v is not None}}
    for name, v in (("duration", duration), ("fps", fps)):
        if v is not None and not v > 0:
            raise SweepError(f"--{name} must be > 0, got {v}")
    if checkpoint_every < 0:
        raise SweepError(f"--checkpoint-every must be >= 0, got {checkpoint_every}")
    if scheduler:
        nworkers, nthreads = 0, threads_per_worker or 1
        if nthreads < 1:
            raise SweepError(f"--threads-per-worker must be >= 1, got {nthreads}")
    else:
        nworkers, nthreads = split(workers, threads_per_worker, cores())
    points = make_points(scene, axes, over)
    if metric is not None:
        _check_metric(metric, points)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SweepError(f"{out}: exists and is not a folder")
    runs = out / "runs"
    # the summaries of points completed before; one another sweep completes after this check is
    # still not run twice: its worker takes the result under the point's lock (worker.run_point)
    earlier = {p.name: done_before(runs / p.name, p.scene_toml, frames) for p in points}
    todo = [p for p in points if earlier[p.name] is None]
    cluster = None
    if todo:
        cluster = Cluster(scheduler, min(nworkers, len(todo)) or 1, nthreads)
    lock = None
    try:
        lock = _lock(out)
        journal = _Journal(out / "sweep.jsonl")
        _write_definition(out, scene, axes, points, frames, over, nworkers, nthreads, scheduler)
        rows = {}
        for p in points:
            if earlier[p.name] is None:
                rows[p.name] = table.row(p, "pending", "", None)
            else:
                rows[p.name] = table.row(p, "completed", "", earlier[p.name])
                journal.write(p.name, "skipped", "completed before with the same resolved scene")
        by_name = {p.name: p for p in points}

        def write_table():
            table.write_csv(out / "sweep.csv", axes, [rows[p.name] for p in points])

        write_table()
        if progress:
            import sys

            if todo:
                sys.stderr.write(f"snowsim: sweep of {len(points)} points ({len(points) - len(todo)} completed "
                                 f"before) on {cluster.describe()}, {nthreads} Numba thread(s) a point -> {out}\n")
            else:
                sys.stderr.write(f"snowsim: sweep of {len(points)} points: all completed before, nothing to run "
                                 f"-> {out}\n")

        def on_result(r):
            p = by_name[r["name"]]
            rows[p.name] = table.row(p, r["status"], r["reason"], r.get("summary"))
            journal.write(p.name, r["status"], r["reason"], r.get("wall_time_s"))
            write_table()

        specs = [{"name": p.name, "dir": str((runs / p.name).resolve()), "scene_toml": p.scene_toml,
                  "source": p.source, "frames": frames, "threads": nthreads,
                  "checkpoint_every": checkpoint_every} for p in todo]
        if specs:
            old = raise_on_sigterm()
            try:
                execute(cluster, specs, on_result, progress=progress, total=len(points),
                        skipped=len(points) - len(todo))
            except KeyboardInterrupt as e:
                cluster.close()  # the LocalCluster's workers stop; a point may have completed meanwhile
                cluster = None
                reason = str(e) or "interrupted by the user"
                for p in todo:
                    if rows[p.name]["status"] != "pending":
                        continue
                    finished = done_before(runs / p.name, p.scene_toml, frames)
                    if finished is not None:
                        rows[p.name] = table.row(p, "completed", "", finished)
                        journal.write(p.name, "completed", "", finished.get("wall_time_s"))
                    else:
                        rows[p.name] = table.row(p, "interrupted", reason, None)
                        journal.write(p.name, "interrupted", reason)
                write_table()
                raise
            finally:
                restore_sigterm(old)
        result = [rows[p.name] for p in points]
        if plot:
            _plot(out, axes, result, metric or table.default_metric(result), points[0].config["name"], progress)
        return result
    finally:
        if cluster is not None:
            cluster.close()
        if lock is not None:
            lock.close()


def _check_metric(metric: str, points: list[Point]) -> None:
    from . import table

    bodies = [b["name"] for b in points[0].config["bodies"]]
    allowed = (table.FINAL_METRICS + table.PEAK_METRICS + ["wall_time_s", "steps", "wall_s_per_simulated_s"]
               + [f"{k}[{b}]" for b in bodies for k in ("max_attached_mass", "attached_mass")])
    if metric not in allowed:
        raise SweepError(f"--metric {metric!r}: not a column of sweep.csv; allowed: {', '.join(allowed)}")


def _plot(out: Path, axes, rows, metric, name, progress):
    import sys

    from . import table

    try:
        import matplotlib  # noqa: F401
    except ImportError:
        if progress:
            sys.stderr.write("snowsim: sweep: no plot (matplotlib is missing: pip install -e \".[render]\")\n")
        return
    if metric is not None and any(r["status"] == "completed" for r in rows):
        table.plot(out / "sweep.png", axes, rows, metric, f"{name}: {metric}")


def _lock(out: Path):
    """An exclusive lock on ``out/.sweep.lock`` (SweepError if another sweep holds it)."""
    import fcntl

    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
        f = open(out / LOCK, "a+")
    except OSError as e:
        raise SweepError(f"{out}: cannot create the sweep folder ({e.strerror or e})") from None
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise SweepError(f"{out}: another sweep is running in this folder; wait for it or choose another --out")\
            from None
    return f


class _Journal:
    """``sweep.jsonl``: one JSON line per point that ended (or was skipped), appended across re-runs."""

    def __init__(self, path: Path):
        self.path = path

    def write(self, point: str, event: str, reason: str = "", wall_time_s: float | None = None):
        line = {"time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                "point": point, "event": event, "reason": reason}
        if wall_time_s is not None:
            line["wall_time_s"] = round(wall_time_s, 3)
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(line) + "\n")


def _write_definition(out, scene, axes, points, frames, over, workers, threads, scheduler):
    """``sweep.json``: what was swept and how, so the sweep can be read and repeated."""
    from ..fileio import write_atomic
    from .plan import format_value

    d = {"scene": scene, "source": points[0].source,
         "axes": [{"key": a.key, "values": [format_value(v) if isinstance(v, list) else v for v in a.values],
                   "seed": a.seed} for a in axes],
         "points": len(points), "frames": frames, "overrides": over.get("simulation", {}),
         "scheduler": scheduler, "workers": workers or None, "threads_per_worker": threads}
    write_atomic(out / "sweep.json", (json.dumps(d, indent=2) + "\n").encode())

