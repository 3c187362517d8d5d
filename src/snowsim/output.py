"""Writing a run: resolved scene, frames, summary (format: docs/output-format.md).

Every file is written to a temporary name and renamed into place, so a run
that stops (blow-up, Ctrl-C, crash) leaves only complete files behind.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
from pathlib import Path

import numpy as np

from . import __version__, checkpoint
from .fileio import write_atomic
from .physics import OBJECT, PHASE_NAMES, SNOW, WATER

FRAME_FIELDS = {"x": "x", "v": "v", "rho": "rho", "p": "p", "material": "phase", "body": "body", "T": "T"}
"""Frame array name -> state field (``material`` is the phase index, named by ``material_names``)."""

MELTING_FRAME_FIELDS = {"w": "w", "refrozen": "refrozen", "T_melt": "t_melt"}
"""Frame arrays of a run with melting.enabled: liquid fraction, refrozen fraction, melting point [°C]."""


class FrameError(ValueError):
    """A run folder has no frames, or a frame file is truncated or not a snowsim frame."""


FRAME_KEYS = ("x", "body", "time")
"""Arrays every frame must hold to be read back (``snowsim render``, ``snowsim export``)."""


def list_frames(out: Path) -> list[Path]:
    """The frame files of a run folder, in frame order; FrameError when there are none."""
    out = Path(out)
    frames = sorted((out / "frames").glob("frame_*.npz"))
    if not frames:
        raise FrameError(f"{out}: no frames (expected {out}/frames/frame_00000.npz ...): is this a snowsim run folder?")
    return frames


def read_run_scene(out: Path) -> dict:
    """The resolved scene of a run folder (``scene.resolved.toml``) as nested dicts, with the keys
    every reader of a run uses checked (domain corners, snow spacing and density, fps); FrameError
    naming the file otherwise."""
    import tomllib

    path = Path(out) / "scene.resolved.toml"
    try:
        cfg = tomllib.loads(path.read_text(encoding="utf-8"))
        [float(c) for c in cfg["domain"]["min"] + cfg["domain"]["max"]]
        float(cfg["snow"]["spacing"]), float(cfg["snow"]["density"]), float(cfg["simulation"]["fps"])
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as e:
        raise FrameError(f"{path}: cannot read the run's scene ({type(e).__name__}: {e})") from None
    return cfg


def read_frame(path: Path) -> dict:
    """The arrays of one frame file (name -> array); FrameError for a truncated or foreign file."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise FrameError(f"{path}: cannot read the frame ({type(e).__name__}: {e}); the file is truncated or "
                         "not a snowsim frame: delete it, or run the scene again with --overwrite") from None
    missing = [k for k in FRAME_KEYS if k not in data]
    if missing:
        raise FrameError(f"{path}: not a snowsim frame (no {', '.join(missing)} array)")
    n = len(data["x"])
    if data["x"].ndim != 2 or data["x"].shape[1:] != (3,) or len(data["body"]) != n or any(
            k in data and len(data[k]) != n for k in ("T", "v", "rho", "p", "material", *MELTING_FRAME_FIELDS)):
        raise FrameError(f"{path}: not a snowsim frame (its arrays' lengths do not match x {data['x'].shape})")
    return data


class OutputError(OSError):
    """The output folder cannot be used."""


class OutputWriteError(OutputError):
    """A file of the run could not be written (disk full, folder removed, ...): the run stops."""


def _write_failed(path: Path, e: OSError, tmp: Path | None = None) -> OutputWriteError:
    """Remove the partial temporary file (if any) and say which file could not be written and why."""
    if tmp is not None:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
    return OutputWriteError(f"{path}: cannot be written ({e.strerror or e})")


def _atomic_write_bytes(path: Path, data: bytes):
    try:
        write_atomic(path, data)
    except OSError as e:
        raise _write_failed(path, e) from None


class RunWriter:
    """Writes ``DIR/scene.resolved.toml``, ``DIR/frames/frame_NNNNN.npz``, ``DIR/summary.json``."""

    RUN_FILES = ("frames", "render", "export", "metrics.csv", "summary.json", checkpoint.NAME)
    """What a run (and ``snowsim render``) writes into its folder: removed whole by ``overwrite``."""

    def __init__(self, out: str | os.PathLike, sim, overwrite: bool = False, resume: bool = False,
                 frames: bool = True):
        if not str(out).strip():
            raise OutputError("the output folder is empty (--out \"\"): name a folder to write the run to")
        self.dir = Path(out)
        self.frames = self.dir / "frames"
        self.write_frames = frames  # False: metrics, summary and checkpoints only (``snowsim sweep --no-frames``)
        if self.dir.exists() and not self.dir.is_dir():
            raise OutputError(f"{self.dir}: exists and is not a folder")
        if resume:
            if overwrite:
                raise OutputError("--resume and --overwrite exclude each other")
        elif self.frames.exists() and (not self.frames.is_dir() or any(self.frames.iterdir())):
            if not overwrite:
                raise OutputError(f"{self.dir}: already holds frames of a run; choose another --out, "
                                  f"pass --overwrite to replace them or --resume to continue it")
            self._remove_run()
        try:
            (self.frames if frames else self.dir).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputError(f"{self.dir}: cannot create the output folder ({e.strerror})") from None
        _atomic_write_bytes(self.dir / "scene.resolved.toml", sim.scene.to_toml().encode())

    def _remove_run(self):
        """Remove an earlier run's files (frames, renders, metrics, summary) so none mixes with the new run."""
        for name in self.RUN_FILES:
            p = self.dir / name
            try:
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                elif p.exists() or p.is_symlink():
                    p.unlink()
            except OSError as e:
                raise OutputError(f"{p}: cannot be removed for --overwrite ({e.strerror or e})") from None

    def write_frame(self, k: int, state):
        """One frame, particles in fixed id order (row k is particle k in every frame); nothing
        when the writer was made with ``frames=False``."""
        if not self.write_frames:
            return
        arrays = {key: state.by_id(name) for key, name in FRAME_FIELDS.items()}
        arrays.update({key: state.by_id(name) for key, name in MELTING_FRAME_FIELDS.items() if name in state.specs})
        arrays["time"] = np.asarray(state.time, dtype=np.float64)
        arrays["frame"] = np.asarray(k, dtype=np.int64)
        arrays["material_names"] = np.asarray(PHASE_NAMES)
        b = state.bodies
        arrays["body_names"] = np.asarray(b.names if b.n else [], dtype=str)
        arrays["body_position"] = b.X.copy()
        arrays["body_orientation"] = b.q.copy()
        arrays["body_velocity"] = b.V.copy()
        arrays["body_angular_velocity"] = b.omegas()
        path = self.frames / f"frame_{k:05d}.npz"
        tmp = path.with_name(path.name + ".tmp.npz")
        try:
            np.savez(tmp, **arrays)
            os.replace(tmp, path)
        except OSError as e:
            raise _write_failed(path, e, tmp) from None

    def write_metrics(self, columns: list[str], row: dict):
        """Append one row to ``DIR/metrics.csv`` (header written with the first row)."""
        path = self.dir / "metrics.csv"
        first = row["frame"] == 0 or not path.exists()
        try:
            with open(path, "w" if first else "a", encoding="utf-8", newline="") as f:
                w = csv.writer(f)
                if first:
                    w.writerow(columns)
                w.writerow([_csv(row[c]) for c in columns])
        except OSError as e:
            raise _write_failed(path, e) from None

    def rewrite_metrics(self, columns: list[str], rows: list[dict]):
        """``DIR/metrics.csv`` with exactly these rows (a resumed run: the rows up to its checkpoint)."""
        lines = io.StringIO()
        w = csv.writer(lines)
        w.writerow(columns)
        for row in rows:
            w.writerow([_csv(row[c]) for c in columns])
        _atomic_write_bytes(self.dir / "metrics.csv", lines.getvalue().encode())

    def write_summary(self, summary: dict):
        summary = dict(summary, snowsim_version=__version__)
        _atomic_write_bytes(self.dir / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())


def _csv(v) -> str:
    return str(v) if isinstance(v, int) else f"{v:.9g}"


def _stats(a: np.ndarray) -> dict:
    if a.size == 0:
        return {"min": None, "max": None, "mean": None}
    return {"min": float(a.min()), "max": float(a.max()), "mean": float(a.mean(dtype=np.float64))}


def field_stats(state) -> dict:
    """min / max / mean of the key fields of the current state (T per material; with melting the
    liquid and refrozen fractions of the material)."""
    speed = np.sqrt((state.v.astype(np.float64) ** 2).sum(axis=1))
    snow = state.phase == SNOW
    out = {
        "rho": _stats(state.rho[snow]),
        "p": _stats(state.p[snow]),
        "speed": _stats(speed[snow]),
        "z": _stats(state.x[snow, 2]),
        "eta": _stats(state.eta[snow]),
        "T_snow": _stats(state.T[snow]),
        "T_object": _stats(state.T[state.phase == OBJECT]),
    }
    if "w" in state.specs:
        mat = state.phase != OBJECT
        out["T_water"] = _stats(state.T[state.phase == WATER])
        out["w"] = _stats(state.w[mat])
        out["refrozen"] = _stats(state.refrozen[mat])
    return out


def body_summary(state) -> list:
    """Final state of every rigid body."""
    b = state.bodies
    w = b.omegas()
    return [{"name": b.names[k], "position": b.X[k].tolist(), "orientation": b.q[k].tolist(),
             "velocity": b.V[k].tolist(), "angular_velocity": w[k].tolist(), "mass": float(b.M[k])}
            for k in range(b.n)]
