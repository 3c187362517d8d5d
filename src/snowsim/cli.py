"""Command line: ``snowsim run | render | export | sweep | scenes | validate | schema``.

Exit codes: 0 success; 2 bad input (scene, arguments, output folder);
3 the simulation became unstable (frames so far and summary.json are kept);
130 interrupted (Ctrl-C), 143 terminated (SIGTERM): in both frames so far and
summary.json (status "interrupted") are kept; 141 the reader of the output went away
(``snowsim schema | head``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

EXIT_OK, EXIT_INPUT, EXIT_UNSTABLE, EXIT_OUTPUT = 0, 2, 3, 4
EXIT_INTERRUPTED, EXIT_PIPE, EXIT_TERMINATED = 130, 141, 143


def _error(msg: str, code: int) -> int:
    print(f"snowsim: error: {msg}", file=sys.stderr)
    return code


def _positive(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text!r}")
        return v
    return parse


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    ap = argparse.ArgumentParser(prog="snowsim", description="SPH snow: trampling, sintering, heat.")
    ap.add_argument("--version", action="version", version=f"snowsim {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scene file or a built-in scene, writing frames and a summary")
    r.add_argument("scene", help="path to a scene .toml file, or the name of a built-in scene (see `snowsim scenes`)")
    r.add_argument("--out", required=True, help="output folder (created if missing)")
    r.add_argument("--duration", type=_positive("--duration"), help="override simulation.duration [s]")
    r.add_argument("--fps", type=_positive("--fps"), help="override simulation.fps [frames per simulated s]")
    r.add_argument("--overwrite", action="store_true", help="replace the frames of an earlier run in --out")
    r.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its checkpoint (with a longer --duration: extend it)")
    r.add_argument("--checkpoint-every", type=int, default=10, metavar="N",
                   help="write --out/checkpoint.npz every N frames and at every stop (default 10; 0: none)")
    r.add_argument("--export", metavar="FORMATS",
                   help="also export each frame as it is written (vtk, ply, usd; comma-separated) to --out/export, "
                        "in a background process at low priority (as `snowsim export`)")
    r.add_argument("--surface", action="store_true", help="with --export: the snow surface too")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    r.add_argument("--threads", type=int, help="Numba threads (default: all cores; env SNOWSIM_THREADS)")
    r.add_argument("--threading-layer", choices=("workqueue", "omp", "tbb"),
                   help="Numba's threading layer (default: omp where it loads, else workqueue; "
                        "env SNOWSIM_THREADING_LAYER)")

    rd = sub.add_parser("render",
                        help="PNG frames, an MP4, a temperature plot and an adhesion-metrics plot of a run folder")
    rd.add_argument("out", help="a run folder written by `snowsim run`")
    rd.add_argument("--tmin", type=float, help="temperature at the blue end [°C] (default: from the scene)")
    rd.add_argument("--tmax", type=float, help="temperature at the red end [°C] (default: from the scene)")
    rd.add_argument("--every", type=int, default=1, help="render every k-th frame (default 1)")
    rd.add_argument("--no-video", action="store_true", help="PNG frames and plot only")
    rd.add_argument("--engine", choices=("auto", "matplotlib", "blender"), default="auto",
                    help="blender: the snow surface and the bodies rendered by Blender (Cycles); matplotlib: the "
                         "particles as discs, with the temperature and metrics plots; auto (default): blender "
                         "where it is found, else matplotlib")
    rd.add_argument("--color", choices=("snow", "temperature", "liquid"), default=None,
                    help="'snow' (Blender's default: white), 'temperature' (the paper's map; matplotlib's default) "
                         "or 'liquid' (the liquid fraction of a melting run, white to blue)")
    rd.add_argument("--blender", metavar="PATH",
                    help="the Blender executable, or a Python with the bpy module (default: $SNOWSIM_BLENDER, "
                         "then `blender` on the PATH)")
    rd.add_argument("--samples", type=int, default=16, help="Blender: Cycles samples per pixel (default 16)")
    rd.add_argument("--quiet", action="store_true", help="no progress display")

    ex = sub.add_parser("export", help="write a run's frames as VTK (ParaView), PLY (Blender, Houdini, MeshLab) "
                                       "and USD (Houdini, Blender, Omniverse) under RUN/export/")
    ex.add_argument("out", metavar="RUN", help="a run folder written by `snowsim run`")
    ex.add_argument("--format", default="vtk,ply,usd", help="comma-separated: vtk, ply, usd (default: all three)")
    ex.add_argument("--surface", action="store_true", help="also reconstruct the snow surface per frame (splashsurf)")
    ex.add_argument("--frames", metavar="A:B", help="frames A to B inclusive (A: or :B; default: all)")
    ex.add_argument("--surface-option", action="append", default=[], metavar="KEY=VALUE",
                    help="surface reconstruction setting (smoothing_length, cube_size, iso_threshold, "
                         "smoothing_iterations, min_triangles; see docs/output-format.md); repeatable")
    ex.add_argument("--follow", action="store_true",
                    help="export the frames whose numbers arrive on stdin, one per line, until its end "
                         "(what `snowsim run --export` does)")
    ex.add_argument("--quiet", action="store_true", help="no progress display")

    sw = sub.add_parser("sweep", help="run a scene over a grid of parameter values on Dask, one run folder a point",
                        description="Every combination of the --set values is an ordinary run in "
                                    "OUT/runs/<key=value,...>/; OUT/sweep.csv has one row per point, "
                                    "OUT/sweep.png the main metric. Re-running skips completed points.")
    sw.add_argument("scene", help="path to a scene .toml file, or the name of a built-in scene")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUES", dest="settings",
                    help="a scene key and its values: start:stop:count (ends included) or a,b,c; "
                         "e.g. snow.temperature=-20:0:11, bodies[0].script[3].velocity[2]=0.3,0.45 (repeatable)")
    sw.add_argument("--seeds", type=int, default=1, metavar="N",
                    help="N replicates of every point with --seed-key = 0..N-1 (error bars in the plot)")
    sw.add_argument("--seed-key", default="simulation.seed", metavar="KEY",
                    help="the key --seeds sets (default simulation.seed: region jitter)")
    sw.add_argument("--out", required=True, help="sweep folder (created if missing; re-use it to resume)")
    sw.add_argument("--workers", type=int, help="LocalCluster worker processes (default: one per core)")
    sw.add_argument("--threads-per-worker", type=int, metavar="K",
                    help="Numba threads per point (default: cores / workers; 1 with --scheduler)")
    sw.add_argument("--scheduler", metavar="ADDRESS",
                    help="an existing Dask scheduler (tcp://host:8786) instead of a LocalCluster; its workers "
                         "must have snowsim installed and see --out")
    sw.add_argument("--frames", action=argparse.BooleanOptionalAction, default=True,
                    help="write every point's frames (default) or only its metrics and summary")
    sw.add_argument("--duration", type=_positive("--duration"), help="override simulation.duration [s]")
    sw.add_argument("--fps", type=_positive("--fps"), help="override simulation.fps")
    sw.add_argument("--metric", help="the sweep.csv column to plot (default: the first body's max attached mass)")
    sw.add_argument("--quiet", action="store_true", help="no progress display")

    sub.add_parser("scenes", help="list the built-in scenes")

    v = sub.add_parser("validate", help="check a scene file and print the particle count")
    v.add_argument("scene")

    s = sub.add_parser("schema", help="print the JSON schema of the scene format")
    s.add_argument("--markdown", action="store_true", help="print the reference table instead")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from .scene import SceneError

    try:
        code = _COMMANDS[args.command](args)
        sys.stdout.flush()
        return code
    except SceneError as e:
        return _error(str(e), EXIT_INPUT)
    except BrokenPipeError:
        # the reader of stdout went away (``snowsim schema | head``): stop quietly, as a C tool
        # killed by SIGPIPE does; point stdout at /dev/null so the interpreter's final flush is quiet
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_PIPE


def _cmd_scenes(args) -> int:
    from .scene import builtin_scenes

    for name, desc in builtin_scenes().items():
        print(f"{name:<14} {desc}")
    return EXIT_OK


def _cmd_validate(args) -> int:
    from .scene import load_scene, memory_estimate

    sc = load_scene(args.scene)
    n = sc.particle_count()
    print(f"{args.scene}: ok ({n} particles, about {memory_estimate(sc.config, n) / 1e9:.2g} GB of memory)")
    return EXIT_OK


def _cmd_schema(args) -> int:
    from . import schema

    print(schema.markdown_reference() if args.markdown else json.dumps(schema.json_schema(), indent=2))
    return EXIT_OK


def _cmd_run(args) -> int:
    from .checkpoint import CheckpointError
    from .output import OutputError, OutputWriteError
    from .scene import load_scene
    from .simulation import Simulation, SimulationError
    from .threads import ThreadingError, configure

    try:
        configure(args.threading_layer, args.threads)
    except ThreadingError as e:
        return _error(str(e), EXIT_INPUT)
    over = {"simulation": {k: getattr(args, k) for k in ("duration", "fps") if getattr(args, k) is not None}}
    scene = load_scene(args.scene, over)
    if not args.quiet:
        print(f"snowsim: {scene.name}: {scene.particle_count()} particles -> {args.out}", file=sys.stderr)
    if args.checkpoint_every < 0:
        return _error(f"--checkpoint-every must be >= 0, got {args.checkpoint_every}", EXIT_INPUT)
    follower = None
    if args.export:
        from .export import ExportError, check_available, parse_formats

        try:
            formats = parse_formats(args.export)
            check_available(formats, args.surface)
        except ExportError as e:
            return _error(str(e).replace("--format", "--export"), EXIT_INPUT)
        follower = _Follower(args.out, formats, args.surface, args.quiet)
    elif args.surface:
        return _error("--surface goes with --export (e.g. --export usd --surface)", EXIT_INPUT)
    sim = Simulation(scene)
    try:
        summary = sim.run(out=args.out, progress=not args.quiet, overwrite=args.overwrite,
                          checkpoint_every=args.checkpoint_every, resume=args.resume,
                          on_frame=follower.send if follower else None)
        if follower:
            follower.finish()
    except CheckpointError as e:
        return _error(str(e), EXIT_INPUT)
    except OutputWriteError as e:
        return _error(f"{e}\n  in {args.out}; free space or choose another --out and run again", EXIT_OUTPUT)
    except OutputError as e:
        return _error(str(e), EXIT_INPUT)
    except SimulationError as e:
        if follower:
            follower.finish()  # the frames before the failure are worth having
        return _error(f"{e}\n  frames written so far and summary.json are in {args.out}", EXIT_UNSTABLE)
    except KeyboardInterrupt as e:
        from .runner import Terminated

        if isinstance(e, Terminated):
            return _error(f"{e}; frames written so far and summary.json are in {args.out}", EXIT_TERMINATED)
        return _error(f"interrupted; frames written so far and summary.json are in {args.out}", EXIT_INTERRUPTED)
    finally:
        if follower:
            follower.stop()  # after a stop: the exporter closes its files with what it has (no-op after finish)
    for key, label, hint in (
            ("viscosity_solver", "implicit viscosity",
             "raise snow.viscosity.max_iterations or lower simulation.dt_max"),
            ("pressure_solver", "implicit pressure",
             "raise simulation.pressure_max_iterations or lower simulation.implicit_courant")):
        bad = summary.get(key, {}).get("unconverged_steps", 0)
        if bad:  # shown even with --quiet: the result is less accurate than the tolerance says
            print(f"snowsim: warning: the {label} solve stopped at its iteration cap without reaching its "
                  f"tolerance in {bad} of {summary['steps']} steps; {hint}", file=sys.stderr)
    if not args.quiet:
        print(f"snowsim: done: {summary['frames']} frames, {summary['steps']} steps, "
              f"{summary['wall_time_s']:.1f} s wall ({summary['steps_per_s']:.0f} steps/s)", file=sys.stderr)
        final = summary.get("adhesion", {}).get("final")
        if final and sim.state.bodies.n:
            carried = ", ".join(f"{n} {1e3 * final[f'attached_mass[{n}]']:.1f} g" for n in sim.state.bodies.names)
            print(f"snowsim: snow attached: {carried}; scattered {1e3 * final['scattered_mass']:.1f} g; "
                  f"footprint {100 * final['footprint_depth']:.1f} cm deep, "
                  f"{1e6 * final['footprint_volume']:.0f} cm³", file=sys.stderr)
    return EXIT_OK


def _idle_priority():
    """In the exporter child: Linux's SCHED_IDLE (runs only on otherwise idle CPU time and yields at
    once when a run thread wakes; nice 19 alone cost the stomp's run loop 25 %), else nice 19."""
    import os

    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        os.nice(19)


class _Follower:
    """The background ``snowsim export --follow`` process of ``snowsim run --export``: started at
    the first frame (after --overwrite has cleared the folder), fed each frame's number, at idle
    CPU priority so that the run keeps the cores (and the exporter has them all when the run
    ends and it catches up).  Its messages go to ``OUT/export/export.log``; if it fails the run
    goes on and says so at the end."""

    def __init__(self, out: str, formats: list[str], surface: bool, quiet: bool):
        self.out, self.formats, self.surface, self.quiet = Path(out), formats, surface, quiet
        self.proc, self.failed, self.sent = None, False, 0

    def _start(self):
        import os
        import subprocess

        (self.out / "export").mkdir(parents=True, exist_ok=True)
        self.log = open(self.out / "export" / "export.log", "w", encoding="utf-8")  # noqa: SIM115
        cmd = [sys.executable, "-m", "snowsim", "export", str(self.out), "--follow", "--quiet",
               "--format", ",".join(self.formats)] + (["--surface"] if self.surface else [])
        env = dict(os.environ, SNOWSIM_THREADS="1")
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=self.log, stderr=subprocess.STDOUT,
                                     text=True, env=env, preexec_fn=_idle_priority)

    def send(self, k: int):
        if self.failed:
            return
        if self.proc is None:
            self._start()
        try:
            self.proc.stdin.write(f"{k}\n")
            self.proc.stdin.flush()
            self.sent += 1
        except (BrokenPipeError, OSError):
            self.failed = True

    def finish(self):
        """End of the run: let the exporter finish every frame sent (it may be behind)."""
        if self.proc is None:
            return
        if not self.quiet and self.proc.poll() is None:
            print(f"snowsim: finishing the export of {self.sent} frames ({', '.join(self.formats)}) ...",
                  file=sys.stderr)
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        code = self.proc.wait()
        self.log.close()
        if code != 0 or self.failed:
            print(f"snowsim: warning: the export stopped (exit code {code}); see {self.out / 'export' / 'export.log'}",
                  file=sys.stderr)
        self.proc = None

    def stop(self):
        """A stop (Ctrl-C reaches the exporter too; SIGTERM here): it closes its files with what it has."""
        import signal

        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        self.finish()


def _cmd_render(args) -> int:
    if args.every < 1:
        return _error("--every must be >= 1", EXIT_INPUT)
    if args.samples < 1:
        return _error("--samples must be >= 1", EXIT_INPUT)
    engine = args.engine
    try:
        from .render import RenderError
    except ImportError as e:  # pragma: no cover - depends on the installation
        return _error(f"rendering needs matplotlib, imageio and imageio-ffmpeg ({e}): pip install -e '.[render]'",
                      EXIT_INPUT)
    from .export import ExportError, check_available

    if engine == "auto":
        from .render_blender import find_blender

        try:
            find_blender(args.blender)
            check_available([], surface=True)
            engine = "blender"
        except (RenderError, ExportError):
            engine = "matplotlib"
        if engine == "matplotlib" and not args.quiet:
            print("snowsim: rendering the particles with matplotlib (Blender or pysplashsurf not found; "
                  "--engine blender renders the snow surface)", file=sys.stderr)
    try:
        if engine == "blender":
            from .render_blender import render_blender

            try:
                check_available([], surface=True)  # the surface: pysplashsurf
            except ExportError:
                return _error("--engine blender renders the snow surface, which needs pysplashsurf: "
                              "pip install -e '.[export]'", EXIT_INPUT)
            written = render_blender(args.out, args.tmin, args.tmax, every=args.every, colour=args.color or "snow",
                                     blender=args.blender, samples=args.samples, progress=not args.quiet,
                                     video=not args.no_video)
        else:
            from .render import render_run

            written = render_run(args.out, args.tmin, args.tmax, every=args.every, progress=not args.quiet,
                                 video=not args.no_video,
                                 colour="liquid" if args.color == "liquid" else "temperature")
    except RenderError as e:
        return _error(str(e), EXIT_INPUT)
    except ImportError as e:
        return _error(f"rendering needs matplotlib, imageio and imageio-ffmpeg ({e}): pip install -e '.[render]'",
                      EXIT_INPUT)
    print(f"{len(written['frames'])} frames in {Path(args.out) / 'render'} ({engine})"
          + (f"; plot: {written['plot']}" if "plot" in written else "")
          + (f"; metrics: {written['metrics_plot']}" if "metrics_plot" in written else "")
          + (f"; video: {written['video']}" if "video" in written else ""))
    return EXIT_OK


def _cmd_export(args) -> int:
    from .export import ExportError, export_run, follow_run

    options = {}
    for item in args.surface_option:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            return _error(f"--surface-option must be KEY=VALUE, got {item!r}", EXIT_INPUT)
        options[key.strip()] = value.strip()
    try:
        if args.follow:
            done = follow_run(args.out, args.format, surface=args.surface, surface_options=options)
        else:
            done = export_run(args.out, args.format, surface=args.surface, frames=args.frames,
                              surface_options=options, progress=not args.quiet)
    except ExportError as e:
        return _error(str(e), EXIT_INPUT)
    except OSError as e:
        return _error(f"{Path(args.out) / 'export'}: cannot be written ({e.strerror or e})", EXIT_OUTPUT)
    print(f"{done['frames']} frames, {len(done['files'])} files in {Path(args.out) / 'export'} "
          f"({done['seconds']:.1f} s)")
    return EXIT_OK


def _cmd_sweep(args) -> int:
    from .runner import Terminated
    from .sweeps import SweepError, sweep

    try:
        rows = sweep(args.scene, args.settings, args.out, seeds=args.seeds, seed_key=args.seed_key,
                     workers=args.workers, threads_per_worker=args.threads_per_worker, scheduler=args.scheduler,
                     frames=args.frames, duration=args.duration, fps=args.fps, metric=args.metric,
                     progress=not args.quiet)
    except SweepError as e:
        return _error(str(e), EXIT_INPUT)
    except KeyboardInterrupt as e:
        code = EXIT_TERMINATED if isinstance(e, Terminated) else EXIT_INTERRUPTED
        return _error(f"{e or 'interrupted'}; the points that finished are in {args.out}/sweep.csv; run the same "
                      f"command again to run the rest", code)
    failed = [r for r in rows if r["status"] != "completed"]
    if not args.quiet:
        print(f"snowsim: sweep done: {len(rows) - len(failed)} of {len(rows)} points completed -> "
              f"{args.out}/sweep.csv", file=sys.stderr)
    if failed:
        for r in failed:
            print(f"snowsim: failed: {r['point']}: {r['reason']}", file=sys.stderr)
        return _error(f"{len(failed)} of {len(rows)} points failed (their reasons are in {args.out}/sweep.csv); "
                      f"running the same command again re-runs them", EXIT_UNSTABLE)
    return EXIT_OK


_COMMANDS = {"run": _cmd_run, "render": _cmd_render, "export": _cmd_export, "sweep": _cmd_sweep,
             "scenes": _cmd_scenes, "validate": _cmd_validate, "schema": _cmd_schema}


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
