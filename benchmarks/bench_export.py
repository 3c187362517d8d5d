"""Export and surface reconstruction cost: seconds per frame and for a whole run, median of repeats.

usage: python benchmarks/bench_export.py RUN [--reps 3] [--frames A:B] [--surface-n 100]
       python benchmarks/bench_export.py --block N [--reps 3]

RUN: a run folder (e.g. `snowsim run stomp --out out/stomp`).  Times, each a median over --reps
after one warm-up (imports, first allocation): exporting the chosen frames to VTK, PLY, USD and
all three without surfaces (whole-run seconds and per frame), and the surface reconstruction
alone on the last frame's snow (seconds a frame, vertices, triangles).  --block N instead times
the surface of an N^3 lattice block (N = 100: 1 M particles).  Prints one JSON object.
"""

import argparse
import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def _median(fn, reps):
    fn()  # warm-up
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), max(times)


def bench_run(run: Path, reps: int, frames: str | None) -> dict:
    from snowsim.export import export_run, parse_frames
    from snowsim.export.surface_splashsurf import SurfaceParams, reconstruct
    from snowsim.output import list_frames, read_frame

    n_frames = len(parse_frames(frames, len(list_frames(run))))
    out = {"run": str(run), "frames": n_frames}
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "run"
        shutil.copytree(run, copy, ignore=shutil.ignore_patterns("export", "render", "checkpoint.npz"))
        for fmts in (["vtk"], ["ply"], ["usd"], ["vtk", "ply", "usd"]):
            def once(fmts=fmts):
                shutil.rmtree(copy / "export", ignore_errors=True)
                export_run(copy, fmts, frames=frames, progress=False)
            med, lo, hi = _median(once, reps)
            out["+".join(fmts)] = {"seconds": med, "min": lo, "max": hi, "per_frame": med / n_frames}
    f = read_frame(list_frames(run)[-1])
    snow = f["body"] < 0
    cfg = __import__("tomllib").loads((run / "scene.resolved.toml").read_text())
    s, rho0 = cfg["snow"]["spacing"], cfg["snow"]["density"]
    out["surface"] = _surface(f["x"][snow], f["T"][snow], s, rho0, reps, reconstruct, SurfaceParams())
    return out


def _surface(x, T, s, rho0, reps, reconstruct, params):
    med, lo, hi = _median(lambda: reconstruct(x, T, s, rho0, params), reps)
    surf = reconstruct(x, T, s, rho0, params)
    return {"particles": int(len(x)), "seconds": med, "min": lo, "max": hi, "vertices": int(len(surf.vertices)),
            "triangles": int(len(surf.faces)), "params": params.__dict__}


def bench_block(n: int, reps: int) -> dict:
    from snowsim.export.surface_splashsurf import SurfaceParams, reconstruct

    s = 0.01
    g = (np.arange(n) + 0.5) * s
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    return {"block": n, "surface": _surface(x, x[:, 2].copy(), s, 400.0, reps, reconstruct, SurfaceParams())}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", nargs="?", type=Path)
    ap.add_argument("--block", type=int)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--frames")
    a = ap.parse_args()
    if a.block:
        print(json.dumps(bench_block(a.block, a.reps), indent=1))
    elif a.run:
        print(json.dumps(bench_run(a.run, a.reps, a.frames), indent=1))
    else:
        ap.error("give a run folder or --block N")


if __name__ == "__main__":
    main()
