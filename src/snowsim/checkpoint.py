"""Checkpoints: everything a run needs to continue bit-identically, at a frame boundary.

A checkpoint (``DIR/checkpoint.npz``, docs/output-format.md) holds the state
right after frame k was written: every per-particle field in its current
(cell) order, time, step count, ``eta_of_v``, ``viscosity_reference`` and ``last_dt``; the rigid bodies (centre,
orientation, momentum, the velocities each script phase was entered with); the
run's step counters and limiter counts; the adhesion metrics' rows and initial
surface; and what it belongs to: the resolved scene without its duration (so a
run can be extended), the particle count, the Numba thread count and the
snowsim version.  The stages keep nothing else from one step to the next
(their buffers are recomputed before use), so restoring these gives the same
steps as the run that was not interrupted.

It is written to a temporary name and renamed into place, so a crash while
writing leaves the previous checkpoint intact.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import io
import json
from pathlib import Path

import numpy as np
import tomli_w

from .fileio import write_atomic

FORMAT = 1
"""Version of the checkpoint layout."""

NAME = "checkpoint.npz"


class CheckpointError(ValueError):
    """A checkpoint that cannot be used for this run (the message says why)."""


def scene_fingerprint(scene) -> str:
    """Hash of the resolved scene without simulation.duration (a run may be extended)."""
    cfg = copy.deepcopy(scene.config)
    cfg["simulation"].pop("duration", None)
    return hashlib.sha256(tomli_w.dumps(cfg).encode()).hexdigest()


@dataclasses.dataclass
class Snapshot:
    """An in-memory copy of a run at a frame boundary (written to disk as a checkpoint).

    The metrics are kept by reference and row count: their rows are only ever appended, and
    their initial surface is set once, so ``write`` takes the first ``metrics_rows`` of them
    then instead of copying the growing list at every frame."""

    frame: int
    arrays: dict
    meta: dict
    metrics: object
    metrics_rows: int


def snapshot(sim, frame: int, metrics) -> Snapshot:
    """Copy what a resume needs, right after frame ``frame`` was written."""
    import numba

    from . import __version__

    st, b = sim.state, sim.state.bodies
    arrays = {f"field/{name}": getattr(st, name).copy() for name in st.specs}
    arrays.update({"bodies/X": b.X.copy(), "bodies/q": b.q.copy(), "bodies/V": b.V.copy(), "bodies/L": b.L.copy()})
    entries = []
    for k in range(b.n):
        e = b._entry[k]
        entries.append(None if e is None else [np.asarray(e[0]).tolist(), np.asarray(e[1]).tolist()])
    stats = dataclasses.asdict(sim.stats)
    meta = {
        "format": FORMAT, "snowsim_version": __version__, "scene": scene_fingerprint(sim.scene),
        "particles": int(st.n), "threads": int(numba.get_num_threads()), "frame": int(frame),
        "time": float(st.time), "steps": int(st.steps), "eta_of_v": bool(st.eta_of_v),
        "viscosity_reference": [float(st.viscosity_reference[0]), int(st.viscosity_reference[1]),
                                float(st.viscosity_reference[2])], "last_dt": float(st.last_dt),
        "fields": list(st.specs), "bodies_entered": [None if e is None else int(e) for e in b._entered],
        "bodies_entry": entries, "stats": stats, "last_limiter": sim.last_limiter,
    }
    return Snapshot(frame, arrays, meta, metrics, len(metrics.rows))


def write(path: Path, snap: Snapshot) -> None:
    """Write ``snap`` to ``path`` atomically (temporary file, flushed to disk, then renamed over the
    old one); OSError on failure.  Whatever stops it part way (a full disk, Ctrl-C, SIGTERM) leaves
    the previous checkpoint as it was and removes the temporary file."""
    m = snap.metrics
    meta = dict(snap.meta, metrics_rows=m.rows[:snap.metrics_rows],
                metrics_H0=None if m.H0 is None else np.asarray(m.H0).tolist())
    buf = io.BytesIO()
    np.savez(buf, meta=np.asarray(json.dumps(meta)), **snap.arrays)
    write_atomic(path, buf.getbuffer(), durable=True)


def read(path: Path) -> tuple[dict, dict]:
    """(meta, arrays) of a checkpoint file; CheckpointError if it is missing, corrupt or foreign."""
    if not path.is_file():
        raise CheckpointError(f"{path}: no checkpoint to resume from (was the run started with checkpoints on?)")
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except Exception as e:  # a truncated or foreign file: zip, npy or JSON errors of any kind
        raise CheckpointError(f"{path}: not a readable snowsim checkpoint ({type(e).__name__}: {e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a snowsim checkpoint of format {FORMAT}")
    return meta, arrays


def restore(sim, meta: dict, arrays: dict, metrics) -> int:
    """Put a checkpoint's state into ``sim`` (built from the same scene) and ``metrics``; returns the
    frame it was taken at.  CheckpointError if it belongs to another scene, particle count,
    thread count or field set."""
    import numba

    from .stages import StepStats

    st = sim.state
    if meta["scene"] != scene_fingerprint(sim.scene):
        raise CheckpointError("the checkpoint belongs to another scene (only simulation.duration may change "
                              "for --resume); run it with the scene.resolved.toml of its folder")
    if meta["particles"] != st.n or sorted(meta["fields"]) != sorted(st.specs):
        raise CheckpointError(f"the checkpoint holds {meta['particles']} particles with fields {meta['fields']}, "
                              f"this run {st.n} with {list(st.specs)}")
    if meta["threads"] != numba.get_num_threads():
        raise CheckpointError(f"the checkpoint was written with {meta['threads']} Numba threads, this run has "
                              f"{numba.get_num_threads()}: pass --threads {meta['threads']} (parallel sums, "
                              f"and so the results, depend on the thread count)")
    for name in st.specs:
        a = arrays[f"field/{name}"]
        if a.shape != getattr(st, name).shape or a.dtype != getattr(st, name).dtype:
            raise CheckpointError(f"checkpoint field {name}: {a.shape} {a.dtype}, expected "
                                  f"{getattr(st, name).shape} {getattr(st, name).dtype}")
        setattr(st, name, np.ascontiguousarray(a))
    b = st.bodies
    b.X[:], b.q[:], b.V[:], b.L[:] = arrays["bodies/X"], arrays["bodies/q"], arrays["bodies/V"], arrays["bodies/L"]
    b._entered = list(meta["bodies_entered"])
    b._entry = [None if e is None else (np.asarray(e[0], dtype=np.float64), np.asarray(e[1], dtype=np.float64))
                for e in meta["bodies_entry"]]
    st.time, st.steps, st.eta_of_v = float(meta["time"]), int(meta["steps"]), bool(meta["eta_of_v"])
    rz, age, dt = meta.get("viscosity_reference", (0.0, 0, 0.0))  # older checkpoints: measured afresh
    st.viscosity_reference = [float(rz), int(age), float(dt)]
    st.last_dt = float(meta.get("last_dt", 0.0))  # older checkpoints: the next step is not bounded by it
    stats = StepStats(**meta["stats"])
    for f in dataclasses.fields(StepStats):
        setattr(sim.stats, f.name, getattr(stats, f.name))
    sim.last_limiter = meta["last_limiter"]
    metrics.rows = copy.deepcopy(meta["metrics_rows"])
    metrics.H0 = None if meta["metrics_H0"] is None else np.asarray(meta["metrics_H0"], dtype=np.float64)
    return int(meta["frame"])
