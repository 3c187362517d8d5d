"""One point of a sweep, run on a Dask worker: an ordinary ``snowsim run`` into ``DIR/runs/NAME``.

The task takes plain data (the resolved scene as TOML text, the folder, the
options) and returns plain data (status, reason, wall time, the summary), so
it runs the same on a ``LocalCluster`` and on a remote cluster whose workers
see the same file system.  A point that blows up or raises is returned as
failed with its reason; it never raises into Dask, so one bad point does not
stop the others.  While it runs, the point's folder holds an exclusive lock
(``.sweep-lock``), so two sweeps never write one point at once: a point whose
folder is locked waits, and takes the earlier run's result if that completed.
"""

from __future__ import annotations

import json
import os
import time
import tomllib
from pathlib import Path

LOCK = ".sweep-lock"


def run_point(spec: dict) -> dict:
    """Run one point.  spec: name, dir, scene_toml, source, frames (bool), threads (Numba threads of
    this point), checkpoint_every.  Returns {name, status, reason, wall_time_s, summary, pid, host}."""
    import fcntl
    import socket

    t0 = time.perf_counter()
    out = Path(spec["dir"])
    result = {"name": spec["name"], "status": "failed", "reason": "", "wall_time_s": 0.0, "summary": None,
              "pid": os.getpid(), "host": socket.gethostname()}
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = open(out / LOCK, "w")
    except OSError as e:
        result["reason"] = f"{out}: cannot be written ({e.strerror or e})"
        return result
    try:
        # a point still running from an earlier, stopped sweep (a remote worker goes on with a
        # cancelled task) holds the lock: wait for it, then take its result if it completed
        fcntl.flock(lock, fcntl.LOCK_EX)
        earlier = done_before(out, spec["scene_toml"], spec["frames"])
        if earlier is not None:
            result.update(status="completed", summary=earlier)
            return result
        result.update(_run(spec, out))
    finally:
        lock.close()
        result["wall_time_s"] = time.perf_counter() - t0
    return result


def _run(spec: dict, out: Path) -> dict:
    from .. import threads
    from ..output import OutputError
    from ..scene import SceneError, parse_scene
    from ..simulation import Simulation, SimulationError

    try:
        threads.configure(threads=spec["threads"])
        scene = parse_scene(spec["scene_toml"], label=f"{out}/scene.resolved.toml", origin=spec["source"])
        sim = Simulation(scene)
        summary = sim.run(out=str(out), progress=False, overwrite=True, frames=spec["frames"],
                          checkpoint_every=spec["checkpoint_every"])
        return {"status": summary["status"], "reason": summary["reason"], "summary": summary}
    except SimulationError as e:  # blew up: the runner kept its frames and a failed summary.json
        return {"status": "failed", "reason": str(e), "summary": read_summary(out)}
    except (SceneError, OutputError, threads.ThreadingError) as e:
        return {"status": "failed", "reason": str(e), "summary": None}
    except Exception as e:  # noqa: BLE001 - one point's error is its result, not the sweep's end
        return {"status": "failed", "reason": f"{type(e).__name__}: {e}", "summary": read_summary(out)}


def read_summary(out: Path) -> dict | None:
    """``out/summary.json``, or None where it is missing or unreadable."""
    try:
        return json.loads((out / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def done_before(out: Path, scene_toml: str, frames: bool) -> dict | None:
    """The summary of a completed earlier run of this point in ``out``, or None if it must run
    (no run, a failed or interrupted one, another resolved scene, or frames wanted and not written)."""
    s = read_summary(out)
    if not s or s.get("status") != "completed":
        return None
    try:
        same = tomllib.loads((out / "scene.resolved.toml").read_text(encoding="utf-8")) == tomllib.loads(scene_toml)
    except (OSError, ValueError):
        return None
    if not same:
        return None
    if frames and not s.get("frame_files", True):
        return None
    return s
