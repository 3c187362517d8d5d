"""``snowsim render OUT``: PNG frames, an MP4, a temperature plot and the adhesion-metrics plot of a run.

Particles are drawn from a fixed camera (orthographic, looking down at the
domain from the front-right), far ones first, coloured by temperature with the
paper's map (figure 1): cold = blue, middle = green, hot = red, piecewise
linear in between.  Object particles are drawn larger with a dark outline.
The colour range is the scene's (lowest and highest initial or air
temperature) unless given.  Heavy imports (matplotlib, imageio) happen here
only.  Output goes to ``OUT/render/``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


class RenderError(RuntimeError):
    """The run folder cannot be rendered (message says why)."""


def temperature_colours(T, t_min, t_max):
    """RGB (n, 3) in [0, 1]: blue at t_min, green at the middle, red at t_max, piecewise linear."""
    span = max(t_max - t_min, 1e-12)
    u = np.clip((np.asarray(T, dtype=np.float64) - t_min) / span, 0.0, 1.0)
    rgb = np.zeros((u.size, 3))
    lo = u < 0.5
    a = u[lo] * 2.0
    rgb[lo, 1], rgb[lo, 2] = a, 1.0 - a
    b = (u[~lo] - 0.5) * 2.0
    rgb[~lo, 0], rgb[~lo, 1] = b, 1.0 - b
    return rgb


DRY_RGB = np.array([0.92, 0.94, 0.97])
WET_RGB = np.array([0.05, 0.30, 0.85])


def liquid_colours(w):
    """RGB (n, 3): near-white dry snow (w = 0) to deep blue water (w = 1), linear in w."""
    u = np.clip(np.asarray(w, dtype=np.float64), 0.0, 1.0)[:, None]
    return (1.0 - u) * DRY_RGB + u * WET_RGB


def _camera(lo, hi, azimuth=35.0, elevation=25.0):
    az, el = math.radians(azimuth), math.radians(elevation)
    d = np.array([math.cos(el) * math.sin(az), -math.cos(el) * math.cos(az), math.sin(el)])  # towards the camera
    right = np.array([math.cos(az), math.sin(az), 0.0])
    up = np.cross(d, right)
    return right, up, d


def list_frames(out: Path):
    """The frame files of a run folder, in order; RenderError when there are none."""
    from .output import FrameError, list_frames

    try:
        return list_frames(out)
    except FrameError as e:
        raise RenderError(str(e)) from None


def read_frame(path: Path) -> dict:
    """The arrays of one frame file; RenderError for a truncated or foreign file."""
    from .output import FrameError, read_frame

    try:
        return read_frame(path)
    except FrameError as e:
        raise RenderError(str(e)) from None


def read_run_scene(out: Path) -> dict:
    """The run's resolved scene; RenderError when it cannot be read."""
    from .output import FrameError, read_run_scene

    try:
        return read_run_scene(out)
    except FrameError as e:
        raise RenderError(str(e)) from None


def colour_range(cfg: dict, T0, t_min=None, t_max=None) -> tuple[float, float]:
    """The temperature range [°C] of the colour map: --tmin / --tmax where given (finite), else the
    scene's (``scene_range``); RenderError for a non-finite or empty range."""
    for name, value in (("--tmin", t_min), ("--tmax", t_max)):
        if value is not None and not math.isfinite(value):
            raise RenderError(f"{name} must be a finite temperature [°C], got {value!r}")
    a, b = scene_range(cfg, T0)
    t_min = a if t_min is None else t_min
    t_max = b if t_max is None else t_max
    if not t_min < t_max:
        raise RenderError(f"--tmin ({t_min:g} °C) must be below --tmax ({t_max:g} °C)")
    return t_min, t_max


def render_folder(out: Path) -> Path:
    """``out/render``, created, without the PNG frames of an earlier render; RenderError if unusable."""
    dest = Path(out) / "render"
    if dest.exists() and not dest.is_dir():
        raise RenderError(f"{dest} exists and is not a folder: move it away (the PNGs are written there)")
    try:
        dest.mkdir(exist_ok=True)
    except OSError as e:
        raise RenderError(f"{dest}: cannot create the folder ({e})") from None
    clear_frames(dest)
    return dest


def clear_frames(dest: Path):
    """Remove the PNG frames of an earlier render from ``dest``, so none mixes with the new ones."""
    for p in Path(dest).glob("frame_*.png"):
        try:
            p.unlink()
        except OSError as e:
            raise RenderError(f"{p}: cannot remove the earlier render's frame ({e.strerror or e})") from None


def scene_range(cfg: dict, T0):
    """Colour range from the scene: lowest and highest of the initial and air temperatures."""
    heat = cfg.get("heat", {})
    vals = [float(np.min(T0)), float(np.max(T0)), heat.get("air_temperature", float(np.min(T0)))]
    vals += [p[1] for p in heat.get("air_temperature_curve", [])]
    lo, hi = min(vals), max(vals)
    return (lo, hi) if hi > lo else (lo - 1.0, hi + 1.0)


def render_run(out, t_min=None, t_max=None, every=1, width=960, height=720, progress=True, video=True,
               colour="temperature"):
    """Render the frames of the run in ``out``; returns the paths written (dict).  colour:
    ``"temperature"`` (the paper's map) or ``"liquid"`` (the liquid fraction w of a run with
    melting.enabled; objects grey); RenderError when the frames have no w."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .progress import Progress

    out = Path(out)
    frames = list_frames(out)[::max(1, every)]
    cfg = read_run_scene(out)
    lo = np.asarray(cfg["domain"]["min"], dtype=float)
    hi = np.asarray(cfg["domain"]["max"], dtype=float)
    spacing, fps = float(cfg["snow"]["spacing"]), float(cfg["simulation"]["fps"])
    f0 = read_frame(frames[0])
    if colour == "liquid" and "w" not in f0:
        raise RenderError(f"{frames[0]}: no liquid fraction w in the frames (the run had melting.enabled = false): "
                          "render with --color temperature")
    T0 = f0["T"] if "T" in f0 else np.zeros(len(f0["x"]))
    t_min, t_max = colour_range(cfg, T0, t_min, t_max)
    right, up, toward = _camera(lo, hi)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    cu, cv = corners @ right, corners @ up
    pad = 0.05 * max(np.ptp(cu), np.ptp(cv))
    dest = render_folder(out)
    dpi = 100
    series = {"time": [], "T_snow": [], "T_object": [], "dQ_snow": [], "dQ_object": []}
    pngs = []
    bar = Progress(len(frames), enabled=progress, rate_unit="frames/s")
    import time

    t_start = time.perf_counter()
    fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    for k, path in enumerate(frames):
        f = read_frame(path)
        x, T = f["x"].astype(np.float64), (f["T"] if "T" in f else np.zeros(len(f["x"])))
        obj = f["body"] >= 0
        depth = x @ toward
        order = np.argsort(depth)
        fig.clf()
        ax = fig.add_axes([0, 0, 0.86, 1])
        ax.set_axis_off()
        ax.set_xlim(cu.min() - pad, cu.max() + pad)
        ax.set_ylim(cv.min() - pad, cv.max() + pad)
        ax.set_aspect("equal")
        ax.apply_aspect()
        px_per_m = ax.transData.transform([[1.0, 0.0]])[0, 0] - ax.transData.transform([[0.0, 0.0]])[0, 0]
        marker = (spacing * px_per_m * 72.0 / dpi) ** 2  # points^2 of a disc one spacing wide
        _draw_box(ax, lo, hi, right, up)
        if colour == "liquid":
            rgb = liquid_colours(f["w"])
            rgb[obj] = 0.5
        else:
            rgb = temperature_colours(T, t_min, t_max)
        o = order
        ax.scatter((x[o] @ right), (x[o] @ up), s=np.where(obj[o], 1.3, 1.0) * marker, c=rgb[o],
                   edgecolors=np.where(obj[o, None], [[0.1, 0.1, 0.1, 1.0]], [[0, 0, 0, 0]]),
                   linewidths=np.where(obj[o], 0.6, 0.0))
        ax.text(0.02, 0.97, f"t = {float(f['time']):.3f} s", transform=ax.transAxes, va="top", fontsize=11)
        cax = fig.add_axes([0.89, 0.15, 0.03, 0.7])
        if colour == "liquid":
            cax.imshow(liquid_colours(np.linspace(0.0, 1.0, 256)).reshape(256, 1, 3)[::-1], aspect="auto",
                       extent=[0, 1, 0.0, 1.0])
            cax.set_ylabel("liquid fraction w")
        else:
            grad = np.linspace(t_min, t_max, 256)
            cax.imshow(temperature_colours(grad, t_min, t_max).reshape(256, 1, 3)[::-1], aspect="auto",
                       extent=[0, 1, t_min, t_max])
            cax.set_ylabel("temperature [°C]")
        cax.set_xticks([])
        png = dest / f"frame_{k:05d}.png"
        fig.savefig(png, dpi=dpi)
        pngs.append(png)
        V = 1.0  # equal particle volumes: heat per unit volumetric heat capacity, per particle volume
        series["time"].append(float(f["time"]))
        series["T_snow"].append(float(T[~obj].mean()) if (~obj).any() else math.nan)
        series["T_object"].append(float(T[obj].mean()) if obj.any() else math.nan)
        series["dQ_snow"].append(float(V * (T[~obj] - T0[~obj]).sum()))
        series["dQ_object"].append(float(V * (T[obj] - T0[obj]).sum()))
        el = time.perf_counter() - t_start
        bar.update(k + 1, float(f["time"]), (k + 1) / max(el, 1e-9), el)
    bar.close()
    plt.close(fig)
    written = {"frames": [str(p) for p in pngs], "plot": str(_temperature_plot(series, dest))}
    if (out / "metrics.csv").is_file():
        written["metrics_plot"] = str(metrics_plot(out / "metrics.csv", dest / "metrics.png"))
    np.savez(dest / "temperature_series.npz", **{k: np.asarray(v) for k, v in series.items()})
    if video:
        written["video"] = str(_video(pngs, dest / "movie.mp4", fps / max(1, every)))
    return written


def _draw_box(ax, lo, hi, right, up):
    for a in range(3):
        for i in (0, 1):
            for j in (0, 1):
                p = np.array([lo, hi], dtype=float)
                b, c = (a + 1) % 3, (a + 2) % 3
                s = np.zeros(3)
                e = np.zeros(3)
                s[a], e[a] = lo[a], hi[a]
                s[b] = e[b] = p[i, b]
                s[c] = e[c] = p[j, c]
                ax.plot([s @ right, e @ right], [s @ up, e @ up], color="0.75", lw=0.8, zorder=0)


def _finish_axis(ax, ylabel: str, xlabel: str | None = None) -> None:
    """Label, legend and light grid: the look shared by every panel of the plots."""
    ax.set_ylabel(ylabel)
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.legend()
    ax.grid(alpha=0.3)


def _save_figure(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _temperature_plot(series, dest: Path) -> Path:
    import matplotlib.pyplot as plt

    t = series["time"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    a1.plot(t, series["T_snow"], color="tab:blue", label="snow (mean)")
    if not all(math.isnan(v) for v in series["T_object"]):
        a1.plot(t, series["T_object"], color="tab:red", label="object (mean)")
    _finish_axis(a1, "temperature [°C]")
    a2.plot(t, series["dQ_snow"], color="tab:blue", label="gained by snow")
    a2.plot(t, series["dQ_object"], color="tab:red", label="gained by object")
    _finish_axis(a2, "heat exchanged\n[sum of T - T0 over particles, K]", "time [s]")
    return _save_figure(fig, dest / "temperature.png")


def read_metrics(path: Path) -> dict:
    """Columns of a run's ``metrics.csv`` as float arrays (name -> array)."""
    import csv

    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise RenderError(f"{path}: cannot read the metrics ({type(e).__name__}: {e})") from None
    if len(rows) < 2:
        raise RenderError(f"{path}: holds no metrics rows")
    head, body = rows[0], rows[1:]
    missing = [k for k in METRICS_COLUMNS if k not in head]
    if missing:
        raise RenderError(f"{path}: not a snowsim metrics file (no column {', '.join(missing)})")
    values = []
    for line, r in enumerate(body, start=2):
        if len(r) != len(head):
            raise RenderError(f"{path}: line {line} has {len(r)} values, the header {len(head)}")
        try:
            values.append([float(c) for c in r])
        except ValueError:
            raise RenderError(f"{path}: line {line} holds a value that is not a number: {r!r}") from None
    columns = np.array(values).reshape(len(values), len(head)).T
    return dict(zip(head, columns, strict=True))


METRICS_COLUMNS = ("time", "scattered_mass", "footprint_depth", "footprint_volume", "T_snow_min", "T_snow_mean",
                   "T_snow_max")
"""Columns of ``metrics.csv`` the metrics plot reads."""


def metrics_plot(csv_path: Path, path: Path) -> Path:
    """Plot of the adhesion metrics over time: attached / scattered mass, footprint, snow temperatures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = read_metrics(Path(csv_path))
    t = m["time"]
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for name in m:
        if name.startswith("attached_mass["):
            a1.plot(t, 1e3 * m[name], label=f"attached to {name[len('attached_mass['):-1]}")
    a1.plot(t, 1e3 * m["scattered_mass"], color="tab:orange", label="scattered (airborne)")
    _finish_axis(a1, "snow mass [g]")
    a2.plot(t, 100 * m["footprint_depth"], color="tab:green", label="depth")
    a2.set_ylabel("footprint depth [cm]")
    a2b = a2.twinx()
    a2b.plot(t, 1e6 * m["footprint_volume"], color="tab:purple", ls="--", label="volume")
    a2b.set_ylabel("footprint volume [cm³]")
    a2.legend(handles=a2.get_lines() + a2b.get_lines(), loc="lower right")
    a2.grid(alpha=0.3)
    a3.fill_between(t, m["T_snow_min"], m["T_snow_max"], color="tab:blue", alpha=0.2, label="min .. max")
    a3.plot(t, m["T_snow_mean"], color="tab:blue", label="mean")
    _finish_axis(a3, "snow temperature [°C]", "time [s]")
    return _save_figure(fig, path)


def _video(pngs, path: Path, fps: float) -> Path:
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise RenderError("the MP4 needs imageio and imageio-ffmpeg: pip install -e '.[render]'") from None
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
        for p in pngs:
            w.append_data(imageio.imread(p))
    return path
