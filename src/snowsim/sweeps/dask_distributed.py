"""Running the points on ``dask.distributed``: a ``LocalCluster`` by default, or an existing scheduler.

A LocalCluster has ``workers`` processes, each running one point at a time
with ``threads`` Numba threads (Dask's own ``threads_per_worker`` is 1: the
parallelism inside a point is Numba's).  The workers stay up for the whole
sweep, so each loads the compiled kernels from Numba's cache once.  On an
existing cluster (``--scheduler tcp://...``, e.g. dask-jobqueue or Kubernetes)
the workers are the cluster's; each point still sets its own Numba thread count.
Points are submitted all at once; Dask re-runs a point whose worker died on
another worker, and reports it failed after its ``allowed-failures``.
"""

from __future__ import annotations

import logging
import os
import sys
import time
import uuid

from .plan import SweepError

CONNECT_TIMEOUT_S = 10.0
"""How long ``--scheduler ADDRESS`` is tried before the sweep is refused."""


def cores() -> int:
    """CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def split(workers: int | None, threads: int | None, ncores: int) -> tuple[int, int]:
    """(workers, Numba threads per worker) for a LocalCluster on ``ncores`` cores.

    Neither given: one single-threaded worker per core (on the 2-core development machine 2 x 1
    ran 8 short points 1.6 x faster than 1 x 2: docs/performance.md, "Sweeps").  One given: the
    other fills the cores.  Their product may not exceed the cores (each worker would be slower
    than one thread, and results would depend on the machine's load).
    """
    for name, v in (("--workers", workers), ("--threads-per-worker", threads)):
        if v is not None and v < 1:
            raise SweepError(f"{name} must be >= 1, got {v}")
    if workers is None and threads is None:
        workers, threads = ncores, 1
    elif workers is None:
        workers = max(1, ncores // threads)
    elif threads is None:
        threads = max(1, ncores // workers)
    if workers * threads > ncores:
        raise SweepError(f"--workers {workers} x --threads-per-worker {threads} = {workers * threads} threads, "
                         f"more than this machine's {ncores} cores; choose fewer")
    return workers, threads


class Cluster:
    """A Dask client on a new LocalCluster or an existing scheduler; ``close()`` ends what it started."""

    def __init__(self, scheduler: str | None, workers: int, threads: int, timeout_s: float | None = None):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise SweepError("snowsim sweep needs dask.distributed: pip install -e \".[sweep]\"") from None
        self.local = None
        self.address = scheduler
        timeout_s = CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
        logging.getLogger("distributed").setLevel(logging.ERROR)
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=f"{timeout_s}s")
            except (OSError, TimeoutError, ValueError) as e:
                raise SweepError(f"--scheduler {scheduler}: cannot reach the scheduler ({type(e).__name__}: "
                                 f"{e or 'no answer'}); is it running and is the address right?") from None
            if not self.client.nthreads():
                self.client.wait_for_workers(1, timeout=timeout_s * 6)
        else:
            env = {k: str(threads) for k in ("SNOWSIM_THREADS", "NUMBA_NUM_THREADS", "OMP_NUM_THREADS")}
            # dashboard_address ":0": the scheduler's HTTP endpoint on a free port (its default 8787 may be
            # another cluster's); the Bokeh dashboard itself only where bokeh is installed
            self.local = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                      dashboard_address=":0", silence_logs=logging.ERROR, env=env)
            self.client = Client(self.local)
            self.address = self.local.scheduler_address

    def slots(self) -> int:
        """Points that can run at once (the workers' task threads)."""
        return max(1, sum(self.client.nthreads().values()))

    def describe(self) -> str:
        n = len(self.client.nthreads())
        return f"a LocalCluster of {n} worker(s)" if self.local else f"the cluster at {self.address} ({n} workers)"

    def close(self):
        try:
            self.client.close()
        finally:
            if self.local is not None:
                self.local.close()


def execute(cluster: Cluster, specs: list[dict], on_result, progress: bool = True, total: int | None = None,
            skipped: int = 0) -> None:
    """Run ``specs`` (``worker.run_point`` tasks) on the cluster, calling ``on_result(result)`` as each
    ends (failed ones included).  On Ctrl-C / SIGTERM the points still running are cancelled (the
    LocalCluster's workers stop with it) and the interrupt is raised after ``on_result`` has been
    told of every point that finished."""
    from distributed import wait

    from .worker import run_point

    futures = {cluster.client.submit(run_point, s, key=f"snowsim-point-{uuid.uuid4().hex}", pure=False): s
               for s in specs}
    bar = _Progress(total or len(specs), skipped, cluster.slots(), progress)
    pending = set(futures)
    try:
        while pending:
            try:
                done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            for f in done:
                r = _result(f, futures[f])
                bar.finished(r)
                on_result(r)
            bar.draw(len(pending))
    finally:
        bar.close()
        if pending:
            cluster.client.cancel(list(pending), force=True)


def _result(future, spec: dict) -> dict:
    """A finished future as a point result; a task that raised (a worker killed every time it ran
    the point: KilledWorker) as a failed point."""
    if future.status == "finished":
        return future.result()
    try:
        exc = future.exception()
    except Exception as e:  # noqa: BLE001 - cancelled futures raise here
        exc = e
    reason = f"{type(exc).__name__}: {exc}"
    if type(exc).__name__ == "KilledWorker":
        reason = f"the worker running it died every time (KilledWorker: {exc})"
    return {"name": spec["name"], "status": "failed", "reason": reason, "wall_time_s": 0.0, "summary": None}


class _Progress:
    """``sweep: 3/8 done (1 failed, 0 from before), 2 running, elapsed 0:00:12, ETA 0:00:30`` on stderr:
    redrawn on a terminal; in a log, a line when a point ends and at least once a minute."""

    def __init__(self, total: int, skipped: int, slots: int, enabled: bool):
        self.total, self.skipped, self.slots, self.enabled = total, skipped, slots, enabled
        self.done = skipped
        self.failed = 0
        self.walls: list[float] = []
        self.t0 = time.perf_counter()
        self.tty = enabled and sys.stderr.isatty()
        self.drawn = False
        self._last = (-1, 0.0)  # (points done, elapsed) at the last line written to a log

    def finished(self, r: dict):
        self.done += 1
        self.failed += r["status"] != "completed"
        if r.get("wall_time_s"):
            self.walls.append(r["wall_time_s"])
        if self.enabled and not self.tty:
            sys.stderr.write(f"snowsim: sweep: {r['status']}: {r['name']}"
                             + (f" ({r['reason']})" if r["status"] != "completed" else "") + "\n")

    def draw(self, pending: int):
        if not self.enabled:
            return
        from ..progress import _hms

        elapsed = time.perf_counter() - self.t0
        running = min(pending, self.slots)
        if self.walls:
            eta = _hms(sum(self.walls) / len(self.walls) * pending / self.slots)
        else:
            eta = "?"
        line = (f"sweep: {self.done}/{self.total} done ({self.failed} failed, {self.skipped} from before), "
                f"{running} running, elapsed {_hms(elapsed)}, ETA {eta}")
        if self.tty:
            sys.stderr.write("\r" + line + "  ")
            self.drawn = True
        elif self.done != self._last[0] or elapsed - self._last[1] >= 60.0:  # a point ended, or a minute passed
            self._last = (self.done, elapsed)
            sys.stderr.write("snowsim: " + line + "\n")
        sys.stderr.flush()

    def close(self):
        if self.tty and self.drawn:
            sys.stderr.write("\n")
