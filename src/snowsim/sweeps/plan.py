"""What a sweep runs: the swept keys, their values and the points (one ordinary run each).

``--set KEY=VALUES`` names a key of the scene format (``snow.temperature``,
``snow.viscosity.yield_stress``, ``bodies[0].script[3].velocity[2]``: the paths
of docs/scene-format.md) and its values, either ``start:stop:count`` (evenly
spaced, both ends included) or a comma-separated list.  The points are every
combination, the first ``--set`` varying slowest, times ``--seeds`` replicates
of the seed key.  Each point is validated as a whole scene before anything
runs, so a value out of range is refused with the key that gave it.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import re
import tomllib
from dataclasses import dataclass, field
from typing import Any

from ..scene import SceneError, load_scene, parse_key

MAX_POINTS = 100_000
"""Most points one sweep may have."""

MAX_RANGE_COUNT = 10_000
"""Most values one ``start:stop:count`` range may give."""

DEFAULT_SEED_KEY = "simulation.seed"
"""The key ``--seeds N`` sets to 0 .. N-1 (the random generator of region jitter)."""

_NAME_MAX = 180  # a point's folder name longer than this is shortened and given a hash


class SweepError(ValueError):
    """A sweep that cannot start or go on: the message names the option, key or address."""


@dataclass(frozen=True)
class Axis:
    """One swept key.  key: the scene key path; values: its values in order; seed: the replicate
    axis of ``--seeds`` (averaged over in the plot, not a line of its own)."""

    key: str
    values: tuple
    seed: bool = False


@dataclass
class Point:
    """One run of the sweep.

    name: the folder name under ``DIR/runs/`` (``key=value,key=value``); params: key -> value of
    every axis; scene_toml: the resolved scene (what ``scene.resolved.toml`` holds); source: where
    the base scene came from.
    """

    name: str
    params: dict
    scene_toml: str
    source: str
    config: dict = field(repr=False, default_factory=dict)


# --------------------------------------------------------------------------
# --set KEY=VALUES
# --------------------------------------------------------------------------

_RANGE = re.compile(r"^\s*([^:\[\],]+):([^:\[\],]+):([^:\[\],]+)\s*$")
_BARE_WORD = re.compile(r"^[A-Za-z_][A-Za-z0-9_.+-]*$")


def parse_set(text: str) -> Axis:
    """``"snow.temperature=-20:0:11"`` -> Axis("snow.temperature", (-20, -18, ..., 0))."""
    if "=" not in text:
        raise SweepError(f"--set {text!r}: write KEY=VALUES, e.g. snow.temperature=-20:0:11 or "
                         f"snow.viscosity.yield_stress=20,40,80")
    key, spec = (s.strip() for s in text.split("=", 1))
    make_axis(key, [0])  # the key first: its error before the values'
    return make_axis(key, parse_values(spec, key))


def make_axis(key: str, values) -> Axis:
    """An Axis of ``key`` over ``values`` (numbers, strings, booleans, arrays; floats kept to 12
    significant digits): SweepError for a bad key, no values or a value given twice."""
    try:
        parse_key(key, "--set")
    except SceneError as e:
        raise SweepError(str(e)) from None
    values = [_round(v) if isinstance(v, float) else v for v in values]
    if not values:
        raise SweepError(f"--set {key}: no values")
    if len(set(map(format_value, values))) != len(values):
        raise SweepError(f"--set {key}: a value is given twice ({', '.join(map(format_value, values))})")
    return Axis(key, tuple(values))


def parse_values(spec: str, key: str) -> list:
    """The values of ``start:stop:count`` or of a comma-separated list (TOML values; a bare word
    is a string)."""
    if not spec:
        raise SweepError(f"--set {key}: no values after '='")
    m = _RANGE.match(spec)
    if m:
        return _range(key, *m.groups())
    return [_scalar(part, key) for part in _split_top(spec, key)]


def _range(key: str, a: str, b: str, n: str) -> list:
    lo, hi = _number(a, key, "start"), _number(b, key, "stop")
    try:
        count = int(n)
    except ValueError:
        raise SweepError(f"--set {key}: start:stop:count needs a whole count, got {n!r}") from None
    if not 1 <= count <= MAX_RANGE_COUNT:
        raise SweepError(f"--set {key}: count must be in [1, {MAX_RANGE_COUNT}], got {count}")
    if count == 1:
        return [lo]
    step = (hi - lo) / (count - 1)
    ints = all(isinstance(v, int) for v in (lo, hi)) and float(step).is_integer()
    if ints:
        return [int(lo + i * step) for i in range(count)]
    return [_round(lo + i * step) for i in range(count)]


def _number(text: str, key: str, what: str):
    v = _scalar(text, key)
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise SweepError(f"--set {key}: the range's {what} must be a finite number, got {text.strip()!r}")
    return v


def _round(v: float) -> float:
    """12 significant digits: the value a point's folder name shows is the value it ran with."""
    return float(f"{v:.12g}")


def _split_top(spec: str, key: str) -> list[str]:
    """Split on the commas outside brackets and quotes: ``1,[0,0,1],"a,b"`` -> 3 parts."""
    parts, depth, quote, cur = [], 0, None, ""
    for c in spec:
        if quote:
            quote = None if c == quote else quote
        elif c in "\"'":
            quote = c
        elif c == "[":
            depth += 1
        elif c == "]":
            depth -= 1
        elif c == "," and depth == 0:
            parts.append(cur)
            cur = ""
            continue
        cur += c
    parts.append(cur)
    if depth or quote:
        raise SweepError(f"--set {key}: unbalanced brackets or quotes in {spec!r}")
    if any(not p.strip() for p in parts):
        raise SweepError(f"--set {key}: an empty value in {spec!r}")
    return [p.strip() for p in parts]


def _scalar(text: str, key: str):
    text = text.strip()
    try:
        v = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if _BARE_WORD.match(text):
            return text
        raise SweepError(f"--set {key}: {text!r} is not a value (a number, true/false, a word, "
                         f"\"a string\" or [an, array])") from None
    if isinstance(v, float):
        if not math.isfinite(v):
            raise SweepError(f"--set {key}: {text!r} is not finite")
        return _round(v)
    if isinstance(v, dict) or not isinstance(v, (int, str, bool, list)):
        raise SweepError(f"--set {key}: {text!r} is not a number, word or array")
    return v


def format_value(v: Any) -> str:
    """A value as in a point's name: 0.5, -20, true, implicit, [0;0;1]."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.12g}"
    if isinstance(v, list):
        return "[" + ";".join(format_value(c) for c in v) + "]"
    return str(v)


def _safe(text: str) -> str:
    """A folder-name-safe form: characters other than letters, digits and ``._+-=[];`` as %XX."""
    return "".join(c if c.isascii() and (c.isalnum() or c in "._+-=[];") else "%%%02X" % ord(c)
                   for c in text)


def point_name(params: dict) -> str:
    """``key=value,key=value`` (made safe for a folder); a long one is cut and given a hash."""
    name = ",".join(_safe(f"{k}={format_value(v)}") for k, v in params.items())
    if len(name) > _NAME_MAX:
        digest = hashlib.sha1(name.encode()).hexdigest()[:12]
        name = name[:_NAME_MAX - 14] + "~" + digest
    return name


# --------------------------------------------------------------------------
# The points
# --------------------------------------------------------------------------

def seed_axis(seeds: int, seed_key: str) -> Axis:
    if not 1 <= seeds <= 10_000:
        raise SweepError(f"--seeds must be in [1, 10000], got {seeds}")
    try:
        parse_key(seed_key, "--seed-key")
    except SceneError as e:
        raise SweepError(str(e)) from None
    return Axis(seed_key, tuple(range(seeds)), seed=True)


def make_points(scene: str, axes: list[Axis], overrides: dict | None = None) -> list[Point]:
    """Every combination of the axes as a validated Point, first axis slowest.

    scene: a built-in name or a scene file; overrides: a nested dict merged first (``--duration``).
    SweepError naming the ``--set`` whose value the scene refuses (or the point) for any invalid
    point: nothing runs unless all are valid.
    """
    if not axes:
        raise SweepError("nothing to sweep: give at least one --set KEY=VALUES (or --seeds N)")
    keys = [a.key for a in axes]
    for k in keys:
        if keys.count(k) > 1:
            raise SweepError(f"--set {k}: given twice (one --set per key, with all its values)")
    total = math.prod(len(a.values) for a in axes)
    if total > MAX_POINTS:
        raise SweepError(f"the sweep has {total} points, more than {MAX_POINTS}; sweep fewer values")
    try:
        load_scene(scene, overrides)
    except SceneError as e:
        raise SweepError(str(e)) from None
    points, names = [], set()
    for combo in itertools.product(*(a.values for a in axes)):
        params = dict(zip(keys, combo, strict=True))
        try:
            sc = load_scene(scene, overrides, settings=list(params.items()))
        except SceneError as e:
            raise SweepError(_blame(e, params)) from None
        name = point_name(params)
        if name in names:  # two values formatted alike (12 significant digits)
            raise SweepError(f"two points would share the folder {name}: give values that differ "
                             f"in their first 12 digits")
        names.add(name)
        points.append(Point(name, params, sc.to_toml(), sc.source, sc.config))
    return points


def _blame(e: SceneError, params: dict) -> str:
    """The scene's refusal, put on the ``--set`` that caused it where one did."""
    for k, v in params.items():
        if e.field == k or e.field.startswith(k + "[") or e.field.startswith(k + "."):
            return f"--set {k}={format_value(v)}: {e}"
    point = ", ".join(f"{k}={format_value(v)}" for k, v in params.items())
    return f"the point {point}: {e}"
