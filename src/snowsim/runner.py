"""The run loop: frames at the scene's frame rate, adhesion metrics, output and the summary.

``run(sim, out=...)`` steps a ``Simulation`` to each frame time, measures the
metrics (``metrics``), writes the frame and the metrics row (``output``),
shows progress and writes ``summary.json`` at the end -- also when the run
blows up, a write fails or the user interrupts it (docs/output-format.md).
"""

from __future__ import annotations

import math
import time as _time

from .physics import SNOW
from .stages import SimulationError


def run(sim, out: str | None = None, progress: bool = True, duration: float | None = None,
        fps: float | None = None, overwrite: bool = False) -> dict:
    """Run ``sim`` to ``duration`` (default: the scene's) writing frames to ``out`` (if given).

    Returns the summary dict (also written to ``out/summary.json``).
    Raises SimulationError if the run blows up; frames written so far and
    a summary with ``status = "failed"`` are kept.
    """
    from .metrics import AdhesionMetrics
    from .output import OutputWriteError, RunWriter
    from .progress import Progress

    duration = sim.model.time.duration if duration is None else duration
    fps = sim.model.time.fps if fps is None else fps
    n_frames = int(math.floor(duration * fps + 1e-9))
    state, stats = sim.state, sim.stats
    writer = RunWriter(out, sim, overwrite=overwrite) if out else None
    metrics = AdhesionMetrics(sim.model.metrics, list(state.bodies.names))
    sim.metrics = metrics
    bar = Progress(n_frames, enabled=progress)
    t0 = _time.perf_counter()
    status, reason = "completed", ""
    frames_written = 0
    steps0 = stats.steps
    try:
        row = metrics.measure(state, 0)
        if writer:
            writer.write_frame(0, state)
            writer.write_metrics(metrics.columns(), row)
            frames_written = 1
        for k in range(1, n_frames + 1):
            if k / fps > state.time:
                sim.advance(k / fps - state.time)
            row = metrics.measure(state, k)
            if writer:
                writer.write_frame(k, state)
                writer.write_metrics(metrics.columns(), row)
                frames_written += 1
            elapsed = _time.perf_counter() - t0
            bar.update(k, state.time, (stats.steps - steps0) / max(elapsed, 1e-9), elapsed)
        # a last partial frame interval (duration not a multiple of 1/fps)
        if state.time < duration - 1e-12 * max(1.0, duration):
            sim.advance(duration - state.time)
    except SimulationError as e:
        status, reason = "failed", str(e)
        raise
    except OutputWriteError as e:
        status, reason = "failed", f"{e}; the run stopped at t = {state.time:.6g} s"
        raise OutputWriteError(f"{reason}; the {frames_written} frames written before are complete") from None
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by the user"
        raise
    finally:
        bar.close()
        wall = _time.perf_counter() - t0
        result = summary(sim, wall, status, reason, frames_written, stats.steps - steps0)
        result["adhesion"] = metrics.summary()
        if writer:
            try:
                writer.write_summary(result)
            except OutputWriteError:
                if status == "completed":
                    raise  # else the run's own error (maybe the same full disk) is the one to report
    return result


def summary(sim, wall_time: float, status: str = "completed", reason: str = "", frames: int = 0,
            steps: int | None = None) -> dict:
    """Counts, timings and statistics of the run so far (see docs/output-format.md)."""
    from .output import body_summary, field_stats

    st, s = sim.state, sim.stats
    steps = s.steps if steps is None else steps
    snow = int((st.phase == SNOW).sum())
    return {
        "status": status,
        "reason": reason,
        "scene": sim.scene.name,
        "source": sim.scene.source,
        "particles": {"total": st.n, "snow": snow, "object": st.n - snow},
        "frames": frames,
        "steps": steps,
        "simulated_time_s": st.time,
        "wall_time_s": wall_time,
        "steps_per_s": steps / wall_time if wall_time > 0 else None,
        "wall_s_per_simulated_s": wall_time / st.time if st.time > 0 else None,
        "dt_s": {"min": s.dt_min if s.steps else None, "max": s.dt_max if s.steps else None,
                 "mean": s.dt_sum / s.steps if s.steps else None},
        "dt_limiters": s.limiter_counts or {},
        "stages": [stage.name for stage in sim.stages],
        "viscosity_solver": {
            "iterations_mean": s.cg_iterations / s.steps if s.steps else 0.0,
            "iterations_max": s.cg_iterations_max,
            "unconverged_steps": s.cg_unconverged,
            "eta_updates_mean": s.eta_updates / s.steps if s.steps else 0.0,
        },
        "pressure_solver": {
            "iterations_mean": s.pressure_iterations / s.steps if s.steps else 0.0,
            "iterations_max": s.pressure_iterations_max,
            "unconverged_steps": s.pressure_unconverged,
        },
        "wall_corrections": s.wall_corrections,
        "fields": field_stats(st),
        "bodies": body_summary(st),
    }
