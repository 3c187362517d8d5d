"""A sweep's results: one row per point (``sweep.csv``) and the main metric as a plot (``sweep.png``).

The metric columns come from each point's ``summary.json`` (docs/output-format.md,
"Adhesion metrics"); all SI: masses in kg, depths in m, volumes in m^3,
temperatures in °C, times in s.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from ..fileio import write_atomic
from .plan import Axis, Point, format_value

RUN_COLUMNS = ["point", "status", "reason", "wall_time_s", "steps", "particles", "wall_s_per_simulated_s"]
"""Columns every row has, after the swept keys."""

FINAL_METRICS = ["scattered_mass", "grounded_mass", "footprint_depth", "footprint_volume", "footprint_area",
                 "T_snow_min", "T_snow_mean", "T_snow_max"]
"""Values of the last frame (metrics.csv's columns of the same names)."""

PEAK_METRICS = ["max_scattered_mass", "max_footprint_depth", "max_footprint_volume"]
"""Maxima over the run."""


def row(point: Point, status: str, reason: str, summary: dict | None) -> dict:
    """The table row of one point: the swept values, the run's status and its metrics (None where
    the point has no summary)."""
    r = {"point": point.name, **point.params, "status": status, "reason": reason}
    s = summary or {}
    r["wall_time_s"] = s.get("wall_time_s")
    r["steps"] = s.get("steps")
    r["particles"] = (s.get("particles") or {}).get("total")
    r["wall_s_per_simulated_s"] = s.get("wall_s_per_simulated_s")
    adh = s.get("adhesion") or {}
    final = adh.get("final") or {}
    for name, peak in (adh.get("max_attached_mass") or {}).items():
        r[f"max_attached_mass[{name}]"] = peak["value"]
        r[f"attached_mass[{name}]"] = final.get(f"attached_mass[{name}]")
    for k in FINAL_METRICS:
        r[k] = final.get(k)
    for k in PEAK_METRICS:
        r[k] = (adh.get(k) or {}).get("value")
    return r


def columns(axes: list[Axis], rows: list[dict]) -> list[str]:
    """point, the swept keys, the run columns, then every metric column any row has."""
    head = ["point"] + [a.key for a in axes] + RUN_COLUMNS[1:]
    rest = []
    for r in rows:
        rest += [k for k in r if k not in head and k not in rest]
    return head + rest


def write_csv(path: Path, axes: list[Axis], rows: list[dict]) -> None:
    cols = columns(axes, rows)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r.get(c) is None else _cell(r[c]) for c in cols])
    write_atomic(path, buf.getvalue().encode())


def _cell(v) -> str:
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, bool)):
        return format_value(v)
    return str(v)


def default_metric(rows: list[dict]) -> str | None:
    """The first body's max attached mass (the paper's measure of adhesion), else the footprint depth."""
    for r in rows:
        for k in r:
            if k.startswith("max_attached_mass["):
                return k
    return "max_footprint_depth" if rows else None


_UNITS = {"mass": ("g", 1e3), "depth": ("cm", 100.0), "volume": ("cm³", 1e6), "area": ("cm²", 1e4),
          "T_snow": ("°C", 1.0), "wall_time": ("s", 1.0)}


def _unit(metric: str) -> tuple[str, float]:
    for key, u in _UNITS.items():
        if key in metric:
            return u
    return "", 1.0


def plot(path: Path, axes: list[Axis], rows: list[dict], metric: str, title: str) -> None:
    """``metric`` against the first swept key, one line per combination of the other swept keys,
    the mean over seeds with error bars of one standard deviation (completed points only)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xaxis = next(a for a in axes if not a.seed)
    others = [a for a in axes if not a.seed and a is not xaxis]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xaxis.values)
    unit, scale = _unit(metric)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    groups: dict[tuple, dict] = {}
    for r in rows:
        if r["status"] != "completed" or r.get(metric) is None:
            continue
        g = tuple(format_value(r[a.key]) for a in others)
        groups.setdefault(g, {}).setdefault(format_value(r[xaxis.key]), []).append(float(r[metric]) * scale)
    for g, by_x in groups.items():
        xs, ys, es = [], [], []
        for i, v in enumerate(xaxis.values):
            vals = by_x.get(format_value(v))
            if not vals:
                continue
            mean = sum(vals) / len(vals)
            sd = math.sqrt(sum((y - mean) ** 2 for y in vals) / (len(vals) - 1)) if len(vals) > 1 else 0.0
            xs.append(v if numeric else i)
            ys.append(mean)
            es.append(sd)
        label = ", ".join(f"{a.key} = {val}" for a, val in zip(others, g, strict=True)) or None
        ax.errorbar(xs, ys, yerr=es if any(es) else None, marker="o", capsize=3, label=label)
    if not numeric:
        ax.set_xticks(range(len(xaxis.values)), [format_value(v) for v in xaxis.values])
    from ..scene import field_of

    f = field_of(xaxis.key)
    ax.set_xlabel(f"{xaxis.key} [{f.unit}]" if f is not None and f.unit else xaxis.key)
    ax.set_ylabel(f"{metric} [{unit}]" if unit else metric)
    seeds = next((a for a in axes if a.seed), None)
    ax.set_title(title + (f" (mean ± sd over {len(seeds.values)} seeds)" if seeds else ""), fontsize=10)
    ax.grid(alpha=0.3)
    if others:
        ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    write_atomic(path, buf.getvalue())
