"""``snowsim export RUN_DIR``: a run's frames as files ParaView, Blender and Houdini open.

Formats (registry :data:`FORMATS`, chosen by name): ``vtk`` (``export/vtk/*.vtu`` and
``export/run.pvd``), ``ply`` (``export/ply/*.ply``), ``usd`` (``export/run.usdc``).  With
``surface`` the snow surface is reconstructed per frame (``surface_splashsurf``) and written in
every chosen format.  The layout and every attribute are in docs/output-format.md.

Needs the ``export`` extra (meshio, usd-core, pysplashsurf); each format imports only its own.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np

FORMATS = ("vtk", "ply", "usd")
"""Export formats, by the names the CLI and the API take."""

EXPORTED = ("x", "v", "rho", "p", "T", "material", "body", "time", "body_position", "body_orientation")
"""Frame arrays an export reads."""

MELTING_EXPORTED = ("w", "refrozen")
"""Frame arrays of a run with melting.enabled that the particle exports carry when present."""

_NEEDS = {"vtk": ("meshio", "meshio"), "usd": ("pxr", "usd-core"), "surface": ("pysplashsurf", "pysplashsurf")}


class ExportError(ValueError):
    """The run cannot be exported as asked (message says why and what to do)."""


def parse_formats(text: str | list) -> list[str]:
    """``"vtk,usd"`` -> ["vtk", "usd"]; ExportError naming an unknown one."""
    names = [t.strip().lower() for t in (text.split(",") if isinstance(text, str) else text) if t.strip()]
    bad = [n for n in names if n not in FORMATS]
    if bad or not names:
        raise ExportError(f"--format: unknown format {', '.join(map(repr, bad)) or '(none)'}; "
                          f"allowed: {', '.join(FORMATS)} (comma-separated)")
    return list(dict.fromkeys(names))


def parse_frames(text: str | None, count: int) -> range:
    """Frame numbers of ``"A:B"`` (A to B inclusive; A or B may be left out) among ``count`` frames."""
    if text is None or text.strip() in ("", ":"):
        return range(count)
    parts = text.split(":")
    try:
        if len(parts) == 1:
            a = b = int(parts[0])
        elif len(parts) == 2:
            a = int(parts[0]) if parts[0].strip() else 0
            b = int(parts[1]) if parts[1].strip() else count - 1
        else:
            raise ValueError
    except ValueError:
        raise ExportError(f"--frames must be A:B, A: or :B (frame numbers, inclusive), got {text!r}") from None
    if not (0 <= a <= b < count):
        raise ExportError(f"--frames {text}: the run has frames 0..{count - 1}; need 0 <= A <= B <= {count - 1}")
    return range(a, b + 1)


def check_available(formats: list[str], surface: bool):
    """ExportError naming the missing package and the install command, before any work."""
    import importlib.util

    for key in [*formats, *(["surface"] if surface else [])]:
        if key in _NEEDS:
            module, package = _NEEDS[key]
            if importlib.util.find_spec(module) is None:
                raise ExportError(f"{'--surface' if key == 'surface' else key} needs {package}: "
                                  "pip install 'snowsim[export]'")


class Exporter:
    """Exports a run folder's frames one by one (``frame``), then finishes the files (``close``).

    Reads the resolved scene and rebuilds the bodies' meshes once; ExportError for anything that
    keeps the run from being exported, before any file is written.  dest: where the files go
    (default ``RUN/export``).
    """

    def __init__(self, run: str | Path, formats=("vtk",), surface: bool = False, surface_options: dict | None = None,
                 dest: Path | None = None):
        from .bodies import body_meshes

        self.run = run = Path(run)
        self.formats = parse_formats(formats)
        self.surface = surface
        check_available(self.formats, surface)
        from ..output import FrameError, read_run_scene

        try:
            cfg = read_run_scene(run)
        except FrameError as e:
            raise ExportError(str(e)) from None
        self.spacing, self.rho0 = float(cfg["snow"]["spacing"]), float(cfg["snow"]["density"])
        fps = float(cfg["simulation"]["fps"])
        self.params = surface_params(cfg, surface_options)
        try:
            self.meshes = body_meshes(cfg)
        except Exception as e:  # noqa: BLE001 - a moved or changed mesh file, of any kind of error
            raise ExportError(f"{run}: cannot rebuild the bodies' meshes ({type(e).__name__}: {e})") from None
        final = run / "export"
        if final.exists() and not final.is_dir():
            raise ExportError(f"{final} exists and is not a folder: move it away")
        dest = final if dest is None else dest
        self.writers = _Writers(dest, self.formats, fps, self.spacing, self.meshes, surface)
        self.count = 0

    def frame(self, k: int, path: Path) -> float:
        """Export frame ``k`` from its file; returns its time [s]."""
        f = read_export_frame(path)
        snow, surf, bodies = frame_geometry(f, self.meshes, self.spacing, self.rho0,
                                            self.params if self.surface else None)
        self.writers.frame(k, f, snow, bodies, surf)
        self.count += 1
        return float(f["time"])

    def close(self) -> list[Path]:
        return self.writers.close()


def read_export_frame(path: Path) -> dict:
    """A frame's arrays, with every array an export reads (:data:`EXPORTED`); ExportError otherwise."""
    from ..output import FrameError, read_frame

    try:
        f = read_frame(path)
    except FrameError as e:
        raise ExportError(str(e)) from None
    missing = [key for key in EXPORTED if key not in f]
    if missing:
        raise ExportError(f"{path}: has no {', '.join(missing)} array (written by an older snowsim?)")
    return f


def frame_geometry(f: dict, meshes, spacing: float, rho0: float, params=None):
    """What a frame shows: (snow mask (n,), the snow surface or None when ``params`` is None,
    [(body mesh, its world vertices [m] (nv, 3), the mean temperature of its particles [°C])])."""
    from .bodies import place
    from .surface_splashsurf import reconstruct

    snow = f["body"] < 0
    surf = reconstruct(f["x"][snow], f["T"][snow], spacing, rho0, params) if params is not None else None
    bodies = [(m, place(m, f["body_position"][b], f["body_orientation"][b]), float(f["T"][f["body"] == b].mean()))
              for b, m in enumerate(meshes)]
    return snow, surf, bodies


def surface_params(cfg: dict, options: dict | None):
    """The scene's ``[surface]`` settings (validated with the scene) with ``options`` over them."""
    from .surface_splashsurf import SurfaceParams

    try:
        params = SurfaceParams.from_options(cfg.get("surface"))
    except ValueError as e:  # a scene.resolved.toml edited by hand
        raise ExportError(f"scene.resolved.toml: [surface]: {e}") from None
    try:
        return SurfaceParams.from_options({**params.__dict__, **(options or {})})
    except ValueError as e:
        raise ExportError(f"--surface-option: {e}") from None


def export_run(run: str | Path, formats=("vtk",), surface: bool = False, frames: str | None = None,
               surface_options: dict | None = None, progress: bool = True) -> dict:
    """Export the frames of the run folder ``run``; returns {"files": [...], "frames": n, "seconds": s}."""
    from ..output import FrameError, list_frames
    from ..progress import Progress

    try:
        paths = list_frames(Path(run))
    except FrameError as e:
        raise ExportError(str(e)) from None
    selected = parse_frames(frames, len(paths))
    run = Path(run)
    partial = run / "export.partial"
    shutil.rmtree(partial, ignore_errors=True)
    ex = Exporter(run, formats, surface, surface_options, dest=partial)
    bar = Progress(len(selected), enabled=progress, rate_unit="frames/s")
    t0 = time.perf_counter()
    try:
        for i, k in enumerate(selected):
            t = ex.frame(k, paths[k])
            el = time.perf_counter() - t0
            bar.update(i + 1, t, (i + 1) / max(el, 1e-9), el)
        ex.close()
        files = _move_into_place(partial, run / "export")
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)  # nothing partial is left behind
        raise
    finally:
        bar.close()
    return {"files": [str(p) for p in files], "frames": len(selected), "seconds": time.perf_counter() - t0}


def _move_into_place(partial: Path, dest: Path) -> list[Path]:
    """Move a finished export from ``partial`` into ``dest``: each format folder (vtk/, ply/)
    replaces the one there (no stale frame of an earlier export stays), each file the file."""
    dest.mkdir(exist_ok=True)
    moved = []
    for item in sorted(partial.iterdir()):
        target = dest / item.name
        if item.is_dir():
            shutil.rmtree(target, ignore_errors=True)
        os.replace(item, target)
        moved += sorted(target.iterdir()) if target.is_dir() else [target]
    partial.rmdir()
    return moved


def follow_run(run: str | Path, formats=("vtk",), surface: bool = False, surface_options: dict | None = None,
               numbers=None) -> dict:
    """Export a run's frames while it writes them: ``numbers`` yields each frame's number once its
    file is in place (default: lines of stdin, as ``snowsim run --export`` writes them to its
    exporting process; end of input is the end of the run).  Ctrl-C (the run's own stop reaches
    the whole process group) finishes the files with the frames exported so far."""
    import sys

    run = Path(run)
    ex, t0, count = None, time.perf_counter(), 0
    try:
        for line in (numbers if numbers is not None else sys.stdin):
            k = int(line)
            todo = [k]
            if ex is None:
                ex = Exporter(run, formats, surface, surface_options)
                todo = [*range(k), k]  # a resumed run: its earlier frames first, so the files hold them all
            for j in todo:
                ex.frame(j, run / "frames" / f"frame_{j:05d}.npz")
                count += 1
            ex.writers.flush()
    except KeyboardInterrupt:
        pass
    files = ex.close() if ex is not None else []
    return {"files": [str(p) for p in files], "frames": count, "seconds": time.perf_counter() - t0}


class _Writers:
    """The chosen formats' writers, fed frame by frame."""

    def __init__(self, dest: Path, formats, fps, spacing, meshes, surface):
        self.dest, self.formats, self.surface, self.files, self.pvd = dest, formats, surface, [], []
        for fmt in formats:
            if fmt in ("vtk", "ply"):
                (dest / fmt).mkdir(parents=True, exist_ok=True)
        dest.mkdir(parents=True, exist_ok=True)
        self.usd = None
        if "usd" in formats:
            from .usd import UsdWriter

            self.usd = UsdWriter(dest / "run.usdc", fps, spacing, meshes, surface)

    def frame(self, k: int, f: dict, snow: np.ndarray, bodies, surf):
        n = len(f["x"])
        data = {"v": f["v"], "rho": f["rho"], "p": f["p"], "T": f["T"], "material": f["material"].astype(np.int32),
                "body": f["body"].astype(np.int32), "id": np.arange(n, dtype=np.int32)}
        data.update({key: f[key] for key in MELTING_EXPORTED if key in f})  # runs with melting.enabled
        t = float(f["time"])
        if "vtk" in self.formats:
            from .vtk import write_vtu

            vdir = self.dest / "vtk"
            self._add(write_vtu(vdir / f"particles_{k:05d}.vtu", f["x"], data), t, 0)
            for part, (m, verts, temp) in enumerate(bodies, start=1):
                self._add(write_vtu(vdir / f"body_{_safe(m.name)}_{k:05d}.vtu", verts,
                                    {"T": np.full(len(verts), temp, np.float32)}, m.faces), t, part)
            if surf is not None:
                self._add(write_vtu(vdir / f"surface_{k:05d}.vtu", surf.vertices,
                                    {"T": surf.T, "Normals": surf.normals}, surf.faces), t, len(bodies) + 1)
        if "ply" in self.formats:
            from .ply import write_ply

            pdir = self.dest / "ply"
            note = f"snowsim frame {k} t = {t!r} s"
            self.files.append(write_ply(pdir / f"particles_{k:05d}.ply", f["x"], data, comment=note))
            for m, verts, temp in bodies:
                self.files.append(write_ply(pdir / f"body_{_safe(m.name)}_{k:05d}.ply", verts,
                                            {"T": np.full(len(verts), temp, np.float32)}, m.faces, note))
            if surf is not None:
                self.files.append(write_ply(pdir / f"surface_{k:05d}.ply", surf.vertices,
                                            {"normal": surf.normals, "T": surf.T}, surf.faces, note))
        if self.usd is not None:
            self.usd.frame(t, f["x"][snow], f["v"][snow], f["T"][snow], f["rho"][snow], f["body_position"],
                           f["body_orientation"], surf, f["w"][snow] if "w" in f else None)

    def flush(self):
        """The .pvd of the frames so far (ParaView can open a run that is still being exported)."""
        if "vtk" in self.formats:
            from .vtk import write_pvd

            write_pvd(self.dest / "run.pvd", self.pvd)

    def _add(self, path: Path, t: float, part: int):
        self.files.append(path)
        self.pvd.append((t, part, f"vtk/{path.name}"))

    def close(self) -> list[Path]:
        if "vtk" in self.formats:
            from .vtk import write_pvd

            self.files.append(write_pvd(self.dest / "run.pvd", self.pvd))
        if self.usd is not None:
            self.files.append(self.usd.close())
        return self.files


def _safe(name: str) -> str:
    """A body name as a file-name part: letters, digits, - and _ kept, anything else _."""
    out = "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
    return out or "body"

