"""``snowsim render RUN --engine blender``: the snow surface and the bodies rendered by Blender (Cycles).

For each frame the snow surface is reconstructed (``export.surface_splashsurf``) and written with
the bodies' meshes as PLY files carrying vertex colours (the paper's temperature map over the
run's range) to ``RUN/render/blender/``; Blender then renders them all in one headless process
(``blender_scene.py``) to ``RUN/render/frame_NNNNN.png``, and the PNGs become
``RUN/render/movie.mp4`` as with the default renderer.

Blender is found as ``--blender PATH`` (a Blender executable, or a Python interpreter that has
the ``bpy`` module), else ``$SNOWSIM_BLENDER``, else ``blender`` on the PATH, else this Python if
it can import ``bpy``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .render import (
    RenderError,
    colour_range,
    liquid_colours,
    list_frames,
    read_frame,
    read_run_scene,
    render_folder,
    temperature_colours,
)


def find_blender(explicit: str | None = None) -> list[str]:
    """The command that runs a Blender Python script (the script path and its arguments follow)."""
    import importlib.util

    choice = explicit or os.environ.get("SNOWSIM_BLENDER")
    if choice:
        path = shutil.which(choice) or (choice if Path(choice).is_file() else None)
        if path is None:
            raise RenderError(f"--blender {choice}: no such program")
        if "python" in Path(path).name:
            return [path]
        return [path, "-b", "--factory-startup", "--python-exit-code", "1", "--python"]
    path = shutil.which("blender")
    if path:
        return [path, "-b", "--factory-startup", "--python-exit-code", "1", "--python"]
    if importlib.util.find_spec("bpy") is not None:
        return [sys.executable]
    raise RenderError("--engine blender: Blender not found (install it, e.g. `apt install blender`, or "
                      "`pip install bpy` in a Python 3.11 environment and pass --blender PATH/TO/python); "
                      "the default engine (matplotlib) needs neither")


def render_blender(out, t_min=None, t_max=None, every=1, colour="snow", blender=None, samples=16,
                   width=960, height=720, progress=True, video=True) -> dict:
    """Render the run in ``out`` with Blender; returns the paths written (dict)."""
    from .export import ExportError, frame_geometry, read_export_frame, surface_params
    from .export.bodies import body_meshes
    from .export.ply import write_ply
    from .progress import Progress
    from .render import _video

    if colour not in ("snow", "temperature", "liquid"):
        raise RenderError(f"--color must be 'snow', 'temperature' or 'liquid', got {colour!r}")
    command = find_blender(blender)
    out = Path(out)
    paths = list_frames(out)[::max(1, every)]
    cfg = read_run_scene(out)
    lo, hi = cfg["domain"]["min"], cfg["domain"]["max"]
    spacing, rho0 = float(cfg["snow"]["spacing"]), float(cfg["snow"]["density"])
    fps = float(cfg["simulation"]["fps"])
    try:
        params = surface_params(cfg, None)
    except ExportError as e:
        raise RenderError(str(e)) from None
    first = read_frame(paths[0])
    if colour == "liquid" and "w" not in first:
        raise RenderError(f"{paths[0]}: no liquid fraction w in the frames (the run had melting.enabled = false): "
                          "render with --color snow or temperature")
    t_min, t_max = colour_range(cfg, first["T"], t_min, t_max)
    dest = render_folder(out)
    work = dest / "blender"
    work.mkdir(exist_ok=True)
    meshes = body_meshes(cfg)

    def rgb(T):
        """Vertex colours of a scalar: the temperature map, or with ``liquid`` the liquid fraction's."""
        c = liquid_colours(T) if colour == "liquid" else temperature_colours(T, t_min, t_max)
        return {k: (255 * c[:, a]).round().astype(np.uint8) for a, k in enumerate(("red", "green", "blue"))}

    bar = Progress(2 * len(paths), enabled=progress, rate_unit="frames/s")
    t0 = time.perf_counter()
    frames, focus = [], [np.full(3, np.inf), np.full(3, -np.inf)]
    for i, p in enumerate(paths):
        try:
            f = read_export_frame(p)
        except ExportError as e:
            raise RenderError(str(e)) from None
        if colour == "liquid":  # the surface carries w where it carries T otherwise; the bodies w = 0
            f = {**f, "T": np.where(f["body"] < 0, f["w"], 0.0).astype(f["T"].dtype)}
        snow, surf, bodies = frame_geometry(f, meshes, spacing, rho0, params)
        if i == 0:  # the snow where it starts, and the bodies wherever they go
            focus = [np.minimum(focus[0], f["x"][snow].min(0)), np.maximum(focus[1], f["x"][snow].max(0))]
        k = int(f["frame"]) if "frame" in f else i
        items = [{"path": str(write_ply(work / f"surface_{k:05d}.ply", surf.vertices,
                                        {"normal": surf.normals, **rgb(surf.T)}, surf.faces)), "kind": "snow"}]
        for bi, (m, verts, temp) in enumerate(bodies):
            focus = [np.minimum(focus[0], verts.min(0)), np.maximum(focus[1], verts.max(0))]
            paint = ({k: np.full(len(verts), 110, np.uint8) for k in ("red", "green", "blue")} if colour == "liquid"
                     else rgb(np.full(len(verts), temp)))  # liquid: grey bodies, as matplotlib draws them
            items.append({"path": str(write_ply(work / f"body_{bi}_{k:05d}.ply", verts, paint, m.faces)),
                          "kind": "body"})
        frames.append({"meshes": items, "png": str((dest / f"frame_{i:05d}.png").resolve())})
        el = time.perf_counter() - t0
        bar.update(i + 1, float(f["time"]), (i + 1) / max(el, 1e-9), el)
    focus = [np.clip(focus[0], lo, hi).tolist(), np.clip(focus[1], lo, hi).tolist()]
    job = {"domain": [lo, hi], "focus": focus, "resolution": [width, height], "samples": int(samples), "colour": colour,
           "frames": frames}
    job_path = work / "job.json"
    job_path.write_text(json.dumps(job, indent=1), encoding="utf-8")
    script = Path(__file__).with_name("blender_scene.py")
    cmd = [*command, str(script)] + (["--", str(job_path)] if len(command) > 1 else [str(job_path)])
    log_path = work / "blender.log"
    with open(log_path, "w", encoding="utf-8") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        done = 0
        for line in proc.stdout:
            log.write(line)
            if line.startswith("snowsim-frame "):
                done += 1
                el = time.perf_counter() - t0
                bar.update(len(paths) + done, done / fps, (len(paths) + done) / max(el, 1e-9), el)
        code = proc.wait()
    bar.close()
    pngs = [Path(fr["png"]) for fr in frames]
    if code != 0 or not all(p.is_file() for p in pngs):
        raise RenderError(f"Blender ({command[0]}) failed with exit code {code} after {done} of {len(paths)} "
                          f"frames; its output is in {log_path}")
    written = {"frames": [str(p) for p in pngs], "blender_log": str(log_path)}
    if video:
        written["video"] = str(_video(pngs, dest / "movie.mp4", fps / max(1, every)))
    return written
