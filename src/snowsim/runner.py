"""The run loop: frames at the scene's frame rate, adhesion metrics, output and the summary.

``run(sim, out=...)`` steps a ``Simulation`` to each frame time, measures the
metrics (``metrics``), writes the frame and the metrics row (``output``),
shows progress and writes ``summary.json`` at the end -- also when the run
blows up, a write fails, or it is interrupted (Ctrl-C, SIGTERM)
(docs/output-format.md).  Frame 0 is the initial state with its densities and
pressures evaluated; a duration that is not a multiple of 1/fps ends with a
last frame at the end time; a state that is not finite is never written.
"""

from __future__ import annotations

import math
import signal
import threading
import time as _time
from pathlib import Path

import numpy as np

from .physics import OBJECT, SNOW
from .stages import SimulationError


class Terminated(KeyboardInterrupt):
    """The run was asked to stop by a signal other than Ctrl-C (SIGTERM): handled as Ctrl-C is."""


def _raise_terminated(signum, frame):
    raise Terminated(f"terminated by {signal.Signals(signum).name}")


def raise_on_sigterm():
    """From now on SIGTERM raises ``Terminated`` (handled as Ctrl-C is), where signals can be handled
    (the main thread).  Returns the handler to give back to ``restore_sigterm``; None elsewhere."""
    if threading.current_thread() is threading.main_thread():
        return signal.signal(signal.SIGTERM, _raise_terminated)
    return None


def restore_sigterm(old) -> None:
    """Put back the SIGTERM handler that ``raise_on_sigterm`` replaced."""
    if old is not None:
        signal.signal(signal.SIGTERM, old)


def _check_finite(state):
    """SimulationError if a position or velocity is not finite (checked before a frame is written)."""
    if not (np.isfinite(state.x).all() and np.isfinite(state.v).all()):
        raise SimulationError(f"non-finite positions or velocities at t = {state.time:.6g} s (step {state.steps}): "
                              f"the run blew up; the frame of this time is not written")


class _Rate:
    """steps/s and ETA counted from the end of frame 1, so that compiling the kernels (the first
    run's first steps) counts in neither."""

    def __init__(self):
        self.base = None  # (frame, steps, elapsed) at frame 1

    def update(self, bar, k, sim_time, steps, elapsed):
        if self.base is None:
            self.base = (k, steps, elapsed)
            bar.update(k, sim_time, steps / max(elapsed, 1e-9), elapsed)
            return
        k1, s1, e1 = self.base
        per_frame = (elapsed - e1) / (k - k1)
        bar.update(k, sim_time, (steps - s1) / max(elapsed - e1, 1e-9), elapsed, eta=per_frame * (bar.total - k))


def _kernels_cached() -> bool:
    """Whether Numba's cache holds compiled kernels of this installation (a guess for the progress note)."""
    import os

    if os.environ.get("NUMBA_CACHE_DIR"):
        return True  # a cache elsewhere: say nothing rather than something wrong
    return any((Path(__file__).parent / "physics" / "__pycache__").glob("*.nbi"))


def run(sim, out: str | None = None, progress: bool = True, duration: float | None = None,
        fps: float | None = None, overwrite: bool = False, checkpoint_every: int = 10,
        resume: bool = False, on_frame=None, frames: bool = True) -> dict:
    """Run ``sim`` to ``duration`` (default: the scene's) writing frames to ``out`` (if given).

    checkpoint_every: write ``out/checkpoint.npz`` every this many frames, at the end and at every
    stop (failure: the last good frame; Ctrl-C, SIGTERM, a failed write: the last frame written);
    0 writes none.  on_frame: called with each frame's number once its file is in place
    (``snowsim run --export`` hands the frames to its exporting process so).  resume: continue
    the run in ``out`` from its checkpoint (``sim`` must be new,
    built from the same scene; only the duration may differ), bit-identically to a run that was
    not interrupted at the same thread count.  frames: False writes no frame files (the metrics,
    the summary and the checkpoints still; ``snowsim sweep --no-frames``).

    Returns the summary dict (also written to ``out/summary.json``).
    Raises SimulationError if the run blows up; frames written so far and
    a summary with ``status = "failed"`` are kept.
    """
    from . import checkpoint as ckpt
    from .metrics import AdhesionMetrics
    from .output import OutputWriteError, RunWriter
    from .progress import Progress

    duration = sim.model.time.duration if duration is None else duration
    fps = sim.model.time.fps if fps is None else fps
    n_frames = int(math.floor(duration * fps + 1e-9))
    end_frame = n_frames / fps < duration - 1e-12 * max(1.0, duration)  # a last, shorter frame interval
    state, stats = sim.state, sim.stats
    metrics = AdhesionMetrics(sim.model.metrics, list(state.bodies.names))
    sim.metrics = metrics
    first = 0  # the first frame this call writes
    if resume:
        if not out:
            raise ckpt.CheckpointError("--resume needs the run's output folder")
        meta, arrays = ckpt.read(Path(out) / ckpt.NAME)
        if state.steps != 0:
            raise ckpt.CheckpointError("resume needs a new Simulation (this one has taken steps)")
        first = ckpt.restore(sim, meta, arrays, metrics) + 1
        if first > n_frames + int(end_frame) and state.time >= duration - 1e-12 * max(1.0, duration):
            raise ckpt.CheckpointError(f"the run in {out} already reached {state.time:.6g} s; pass a longer "
                                       f"--duration to extend it")
    writer = RunWriter(out, sim, overwrite=overwrite, resume=resume, frames=frames) if out else None
    if writer and resume:
        writer.rewrite_metrics(metrics.columns(), metrics.rows)
    checkpoints = writer is not None and checkpoint_every > 0
    bar = Progress(n_frames + int(end_frame), enabled=progress)
    old_term = raise_on_sigterm()
    t0 = _time.perf_counter()
    status, reason = "completed", ""
    frames_written = first
    steps0 = 0 if resume else stats.steps
    rate = _Rate()
    last = {"snap": None, "written": None}  # the newest frame boundary, and the checkpoint on disk

    def save(snap):
        if checkpoints and snap is not None and last["written"] != snap.frame:
            try:
                ckpt.write(Path(out) / ckpt.NAME, snap)
                last["written"] = snap.frame
            except OSError as e:
                raise OutputWriteError(f"{Path(out) / ckpt.NAME}: cannot be written ({e.strerror or e})") from None

    def frame(k):
        nonlocal frames_written
        _check_finite(state)
        row = metrics.measure(state, k)
        if writer:
            writer.write_frame(k, state)
            writer.write_metrics(metrics.columns(), row)
            frames_written += 1
            if on_frame is not None:
                on_frame(k)
        if checkpoints:
            last["snap"] = ckpt.snapshot(sim, k, metrics)
            if k % checkpoint_every == 0:
                save(last["snap"])

    try:
        if first == 0:
            if state.steps == 0:
                if not _kernels_cached():
                    bar.note("compiling kernels (first run only; later runs load them from the cache)...")
                # frame 0 with its densities and pressures (the first step re-sorts identically); an
                # unstable start is reported by that step, after frame 0 is written
                sim.evaluate(1.0 / fps, time_step=False)
            frame(0)
        for k in range(max(first, 1), n_frames + 1):
            if k / fps > state.time:
                sim.advance(k / fps - state.time)
            frame(k)
            rate.update(bar, k, state.time, stats.steps - steps0, _time.perf_counter() - t0)
        if end_frame and state.time < duration - 1e-12 * max(1.0, duration):  # the end state, at the duration
            sim.advance(duration - state.time)
            frame(n_frames + 1)
            rate.update(bar, n_frames + 1, state.time, stats.steps - steps0, _time.perf_counter() - t0)
        save(last["snap"])  # the end: a later --resume --duration extends the run from here
    except SimulationError as e:
        status, reason = "failed", str(e)
        _save_quietly(save, last)
        raise
    except OutputWriteError as e:
        status, reason = "failed", f"{e}; the run stopped at t = {state.time:.6g} s"
        _save_quietly(save, last)
        raise OutputWriteError(f"{reason}; the {frames_written} frames written before are complete") from None
    except Terminated as e:
        status, reason = "interrupted", str(e)
        _save_quietly(save, last)
        raise
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by the user"
        _save_quietly(save, last)
        raise
    except Exception as e:  # a bug or MemoryError: the summary must not say "completed"
        status, reason = "failed", f"{type(e).__name__}: {e}"
        raise
    finally:
        restore_sigterm(old_term)
        bar.close()
        wall = _time.perf_counter() - t0
        result = summary(sim, wall, status, reason, frames_written, stats.steps - steps0)
        result["adhesion"] = metrics.summary()
        result["frame_files"] = bool(writer and frames)
        if resume:
            result["resumed_from_frame"] = first - 1
        if writer:
            try:
                writer.write_summary(result)
            except OutputWriteError:
                if status == "completed":
                    raise  # else the run's own error (maybe the same full disk) is the one to report
    return result


def _save_quietly(save, last):
    """The checkpoint of the last good frame at a stop; a failure to write it does not hide the stop's reason."""
    try:
        save(last["snap"])
    except Exception:  # noqa: BLE001 - the run's own error is the one to report
        pass


def summary(sim, wall_time: float, status: str = "completed", reason: str = "", frames: int = 0,
            steps: int | None = None) -> dict:
    """Counts, timings and statistics of the run so far (see docs/output-format.md)."""
    from . import threads
    from .output import body_summary, field_stats

    st, s = sim.state, sim.stats
    steps = s.steps if steps is None else steps
    snow = int((st.phase == SNOW).sum())
    obj = int((st.phase == OBJECT).sum())
    particles = {"total": st.n, "snow": snow, "object": obj}
    if "w" in st.specs:
        particles["water"] = st.n - snow - obj
    out = {
        "status": status,
        "reason": reason,
        "scene": sim.scene.name,
        "source": sim.scene.source,
        "particles": particles,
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
        "threading": threads.report(),
        "viscosity_solver": {
            "iterations_mean": s.cg_iterations / s.steps if s.steps else 0.0,
            "iterations_max": s.cg_iterations_max,
            "unconverged_steps": s.cg_unconverged,
            "eta_updates_mean": s.eta_updates / s.steps if s.steps else 0.0,
            "reference_steps": s.viscosity_reference_steps,
        },
        "pressure_solver": {
            "iterations_mean": s.pressure_iterations / s.steps if s.steps else 0.0,
            "iterations_max": s.pressure_iterations_max,
            "unconverged_steps": s.pressure_unconverged,
            "relaxation_min": s.pressure_relaxation_min if math.isfinite(s.pressure_relaxation_min) else None,
        },
        "wall_corrections": s.wall_corrections,
        "fields": field_stats(st),
        "bodies": body_summary(st),
    }
    if "h" in st.specs:
        from .metrics import melted_and_refrozen
        from .physics.phase_change_enthalpy import heat_content

        melted, refrozen = melted_and_refrozen(st)
        out["melting"] = {"melted_mass_kg": melted, "refrozen_mass_kg": refrozen,
                          "heat_content_J": heat_content(st.h, st.m_th),
                          "definition": "docs/output-format.md#melting"}
    return out
