"""Loading and validating scene files (TOML), and the built-in scenes.

Every problem with a scene is reported as a :class:`SceneError` that names the
file, the field and what is allowed; the CLI turns it into one line on stderr
and exit code 2.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import tomli_w

from . import schema
from .schema import REQUIRED, Field, Section, TableArray

MAX_PARTICLES = 50_000_000
"""Largest particle count a scene may ask for."""

MAX_FRAMES = 1_000_000
"""Most frames a run may write (duration x fps)."""

MAX_GRID_CELLS = 200_000_000
"""Largest neighbour grid (domain volume / h^3) a scene may ask for."""


class SceneError(ValueError):
    """A scene file is malformed: ``file: field: message``."""

    def __init__(self, file: str, field: str, message: str):
        self.file, self.field, self.message = file, field, message
        super().__init__(f"{file}: {field}: {message}" if field else f"{file}: {message}")


@dataclass
class Scene:
    """A validated scene with every default filled in.

    config: the resolved scene as nested dicts (same layout as the TOML file).
    source: where it came from (a path, or ``builtin:NAME``).
    """

    config: dict
    source: str

    @property
    def name(self) -> str:
        return self.config["name"]

    def to_toml(self) -> str:
        """The resolved scene as TOML (can be loaded again to reproduce the run)."""
        header = f"# resolved snowsim scene (source: {self.source}); every default filled in\n"
        return header + tomli_w.dumps(self.config)

    def particle_count(self) -> int:
        """Snow plus object particles."""
        c = self.config
        s = c["snow"]["spacing"]
        return (sum(len(region_points(r, region_spacing(c, r))) for r in c["regions"])
                + sum(len(body_points(b, s)) for b in self.config["bodies"]))


# --------------------------------------------------------------------------
# Built-in scenes
# --------------------------------------------------------------------------

def builtin_scenes() -> dict[str, str]:
    """Built-in scene names mapped to their one-line descriptions."""
    out = {}
    for p in sorted(resources.files("snowsim.scenes").iterdir(), key=lambda p: p.name):
        if p.name.endswith(".toml"):
            data = tomllib.loads(p.read_text(encoding="utf-8"))
            out[p.name[:-5]] = data.get("description", "")
    return out


def _path_test(test) -> bool:
    """``test()`` (``Path.is_file``, ``Path.exists``), False where the name cannot be a path at all: too
    long for the file system, or with a NUL in it (``os.stat`` raises)."""
    try:
        return test()
    except (OSError, ValueError):
        return False


def _builtin_text(name: str) -> str | None:
    for p in resources.files("snowsim.scenes").iterdir():  # by name: no path from the user is opened here
        if p.name == name + ".toml":
            return p.read_text(encoding="utf-8")
    return None


# --------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------

def load_scene(source: str | Path | dict, overrides: dict | None = None,
               settings: list[tuple[str, Any]] | None = None) -> Scene:
    """Load a scene from a TOML file path, a built-in scene name, or a dict of the file's tables
    (as ``tomllib.load`` gives it; named ``<dict>`` in errors).

    overrides: nested dict merged over the file before validation, e.g.
    ``{"simulation": {"duration": 0.1}}``.  settings: ``(key path, value)`` pairs applied after
    that (:func:`set_key`: ``"snow.temperature"``, ``"bodies[0].script[3].velocity[2]"``).
    Raises :class:`SceneError` on any problem.
    """
    if isinstance(source, dict):
        try:
            text = tomli_w.dumps(source)
        except (TypeError, ValueError) as e:
            raise SceneError("<dict>", "", f"is not a TOML table ({e})") from None
        return parse_scene(text, "<dict>", overrides, settings=settings)
    src = str(source)
    path = Path(src)
    if _path_test(path.is_file):
        label = src
        try:
            text = path.read_text(encoding="utf-8-sig")  # a byte-order mark some editors write is not TOML
        except (OSError, UnicodeDecodeError) as e:
            raise SceneError(label, "", f"cannot read the file ({e})") from None
        origin = str(path.resolve())
    else:
        text = _builtin_text(src) if "/" not in src and not src.endswith(".toml") else None
        if text is None:
            names = ", ".join(builtin_scenes())
            if _path_test(path.exists):
                raise SceneError(src, "", "is not a regular file")
            raise SceneError(src, "", f"no such scene file or built-in scene (built-ins: {names})")
        label = f"builtin:{src}"
        origin = label
    return parse_scene(text, label, overrides, origin=origin, settings=settings)


def parse_scene(text: str, label: str = "<string>", overrides: dict | None = None, origin: str | None = None,
                settings: list[tuple[str, Any]] | None = None) -> Scene:
    """Parse and validate scene TOML text; ``label`` names it in errors."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(label, "", f"not valid TOML: {e}") from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise SceneError(label, "", "arrays or inline tables are nested too deeply (no scene key nests "
                         "more than 3 levels)") from None
    if overrides:
        raw = _merge(raw, overrides)
    for path, value in settings or ():
        set_key(raw, path, value, label)
    base = Path(origin).parent if origin and not origin.startswith("builtin:") else None
    return Scene(validate(raw, label, base), origin or label)


_KEY_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]|(\.)")


def parse_key(path: str, file: str = "--set") -> list[str | int]:
    """``"bodies[0].script[3].velocity[2]"`` -> ``["bodies", 0, "script", 3, "velocity", 2]``."""
    tokens, pos, want_name = [], 0, True
    while pos < len(path):
        m = _KEY_TOKEN.match(path, pos)
        if m is None or (want_name and not m.group(1)) or (not want_name and m.group(1)):
            raise SceneError(file, path, f"not a key path (at character {pos + 1}); write keys as in the "
                             f"scene format: snow.temperature, bodies[0].velocity[2]")
        if m.group(1):
            tokens.append(m.group(1))
            want_name = False
        elif m.group(2):
            tokens.append(int(m.group(2)))
        else:
            want_name = True
        pos = m.end()
    if want_name or not tokens:
        raise SceneError(file, path, "not a key path (it ends in '.' or is empty)")
    return tokens


def field_of(path: str) -> Field | None:
    """The schema Field a key path names (``"bodies[0].velocity[2]"`` -> the body's velocity), or None
    if the path names no value of the format."""
    sec: Any = schema.SCENE
    for tok in parse_key(path):
        if isinstance(tok, int):
            continue
        f = sec.fields.get(tok) if isinstance(sec, Section) else None
        if f is None:
            return None
        sec = f.item if isinstance(f, TableArray) else f
    return sec if isinstance(sec, Field) else None


def set_key(raw: dict, path: str, value: Any, file: str = "--set") -> None:
    """Set the key ``path`` of the raw (unvalidated) scene dict ``raw`` to ``value``, in place.

    The path follows the scene format (:data:`schema.SCENE`): tables by name, ``[[arrays]]`` of
    tables and the components of a vector by index.  A table missing from the file is created;
    a vector component of a key the file leaves out starts from the key's default.  The value
    itself is checked when the scene is validated.  SceneError for a key the format does not
    have or an index past the scene's tables.
    """
    tokens = parse_key(path, file)
    sec: Any = schema.SCENE
    node: Any = raw
    where = ""
    i = 0
    while i < len(tokens):
        key = tokens[i]
        last = i == len(tokens) - 1
        if not isinstance(key, str) or not isinstance(sec, Section):
            raise SceneError(file, path, f"{where or 'the scene'} has no [index]")
        if key not in sec.fields:
            raise _unknown_key(file, where, key, sec)
        f = sec.fields[key]
        name = where + key
        if not isinstance(node, dict):
            raise SceneError(file, where.rstrip("."), "must be a table")
        if isinstance(f, Section):
            if last:
                raise SceneError(file, name, "is a table; set one of its keys: " + ", ".join(f.fields))
            node = node.setdefault(key, {})
            sec, where = f, name + "."
            i += 1
        elif isinstance(f, TableArray):
            items = node.get(key, [])
            if last or not isinstance(tokens[i + 1], int):
                raise SceneError(file, name, f"is an array of [[{key}]] tables: give an index, {name}[0].KEY")
            k = tokens[i + 1]
            if not isinstance(items, list) or k >= len(items):
                count = len(items) if isinstance(items, list) else 0
                raise SceneError(file, f"{name}[{k}]", f"the scene has {count} [[{key}]] table(s)")
            if i + 2 == len(tokens):
                raise SceneError(file, f"{name}[{k}]", "is a table; set one of its keys: " + ", ".join(f.item.fields))
            node, sec, where = items[k], f.item, f"{name}[{k}]."
            i += 2
        else:
            if last:
                node[key] = value
                return
            k = tokens[i + 1]
            if f.kind != "vec3" or not isinstance(k, int) or i + 2 != len(tokens):
                raise SceneError(file, path, f"{name} is a single value ({f.kind}); set it whole")
            if k > 2:
                raise SceneError(file, path, f"{name} has 3 components, [0] to [2]")
            vec = node.get(key, f.default)
            vec = list(vec) if isinstance(vec, list) and len(vec) == 3 else None
            if vec is None:
                raise SceneError(file, name, "has no value to set a component of; set it whole")
            vec[k] = value
            node[key] = vec
            return


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


# --------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------

def validate(raw: Any, file: str, base: Path | None = None) -> dict:
    """Check ``raw`` against :data:`schema.SCENE`; return it with defaults filled in.

    base: folder that relative file paths in the scene (meshes, height maps)
    are resolved against (the scene file's folder); None: the working directory.
    The resolved scene holds them as absolute paths.
    """
    cfg = _section(raw, schema.SCENE, "", file)
    _resolve_files(cfg, file, base)
    _cross_checks(cfg, file)
    return cfg


def _resolve_files(cfg: dict, file: str, base: Path | None):
    """Resolve mesh and height-map paths and check that the files can be used."""
    from .meshes import MeshError, load_mesh
    from .terrain import HeightMapError, load_height_map

    for i, r in enumerate(cfg["regions"]):
        _resolve_file(r, f"regions[{i}]", "height_map", "heightfield", load_height_map, HeightMapError,
                      None, file, base)
    for i, b in enumerate(cfg["bodies"]):
        _resolve_file(b, f"bodies[{i}]", "mesh", "mesh", load_mesh, MeshError,
                      "the path of an .obj, .stl, .ply, .glb, .gltf or .off file (or 'snowsim:shoe.obj')", file, base)


def _resolve_file(item: dict, name: str, key: str, shape: str, load, error, required: str | None, file: str,
                  base: Path | None):
    """Check ``item[key]`` (a file used only with ``shape``), load it once, store its absolute path.

    required: what to ask for when the key is empty although the shape needs it (None: optional).
    ``snowsim:NAME`` paths (shipped data) are kept as they are, so the resolved scene stays portable.
    """
    from .meshes import PACKAGE_PREFIX, MeshError, resolve_data_path

    value = item[key]
    if item["shape"] != shape:
        if value:
            raise SceneError(file, f"{name}.{key}", f"only used with shape = '{shape}' (shape is {item['shape']!r})")
        return
    if not value:
        if required:
            raise SceneError(file, f"{name}.{key}", f"required with shape = '{shape}': {required}")
        return
    try:
        path = resolve_data_path(value, base)
        load(path)
    except (error, MeshError) as e:
        raise SceneError(file, f"{name}.{key}", str(e)) from None
    if not value.startswith(PACKAGE_PREFIX):
        item[key] = str(path)


def _unknown_key(file: str, path: str, key: str, sec: Section) -> SceneError:
    """The error for ``key`` under ``path`` that ``sec`` does not have, with the closest key it has."""
    close = difflib.get_close_matches(key, list(sec.fields), n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return SceneError(file, path + key, f"unknown key{hint}; allowed keys here: {', '.join(sec.fields)}")


def _section(raw: Any, sec: Section, path: str, file: str) -> dict:
    where = path.rstrip(".") or "(top level)"
    if not isinstance(raw, dict):
        raise SceneError(file, where, f"must be a table, got {_typename(raw)}")
    for key in raw:
        if key not in sec.fields:
            raise _unknown_key(file, path, str(key), sec)
    out = {}
    for key, f in sec.fields.items():
        name = path + key
        if isinstance(f, Section):
            out[key] = _section(raw.get(key, {}), f, name + ".", file)
        elif isinstance(f, TableArray):
            items = raw.get(key, [])
            if not isinstance(items, list):
                raise SceneError(file, name, f"must be an array of tables ([[{key}]]), got {_typename(items)}")
            if len(items) < f.min_items:
                raise SceneError(file, name, f"at least {f.min_items} [[{key}]] table(s) required, got {len(items)}")
            out[key] = [_section(it, f.item, f"{name}[{i}].", file) for i, it in enumerate(items)]
        elif key in raw:
            out[key] = _value(raw[key], f, name, file)
        elif f.default is REQUIRED:
            raise SceneError(file, name, f"required key is missing ({f.kind}{_unit(f)}, {f.range_text()})")
        elif f.default is None:
            continue  # derived from another key in _cross_checks
        else:
            out[key] = schema._copy(f.default)
    return out


def _unit(f: Field) -> str:
    return f" [{f.unit}]" if f.unit else ""


def _typename(v: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(v), type(v).__name__)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_range(x: float, f: Field, name: str, file: str):
    if not math.isfinite(x):
        raise SceneError(file, name, f"must be finite, got {x!r} (allowed: {f.range_text()}{_unit(f)})")
    bad = (f.lo is not None and (x < f.lo or (f.lo_open and x == f.lo))) or (
        f.hi is not None and (x > f.hi or (f.hi_open and x == f.hi)))
    if bad:
        raise SceneError(file, name, f"out of range: got {x!r}, allowed {f.range_text()}{_unit(f)}")


def _value(v: Any, f: Field, name: str, file: str):
    k = f.kind
    if k == "float":
        if not _is_number(v):
            raise SceneError(file, name, f"must be a number{_unit(f)} ({f.range_text()}), got {_typename(v)}")
        _check_range(float(v), f, name, file)
        return float(v)
    if k == "int":
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if not isinstance(v, int) or isinstance(v, bool):
            raise SceneError(file, name, f"must be an integer ({f.range_text()}), got {_typename(v)}")
        _check_range(v, f, name, file)
        return v
    if k == "bool":
        if not isinstance(v, bool):
            raise SceneError(file, name, f"must be true or false, got {_typename(v)}")
        return v
    if k == "str":
        if not isinstance(v, str):
            raise SceneError(file, name, f"must be a string, got {_typename(v)}")
        return v
    if k == "vec3":
        if not isinstance(v, list) or len(v) != 3 or not all(_is_number(c) for c in v):
            raise SceneError(file, name, f"must be an array of 3 numbers{_unit(f)}, got {_typename(v)} {v!r}")
        for i, c in enumerate(v):
            _check_range(float(c), f, f"{name}[{i}]", file)
        return [float(c) for c in v]
    if k == "choice":
        if not isinstance(v, str) or v not in f.choices:
            raise SceneError(file, name, f"must be {f.range_text()}, got {v!r}")
        return v
    if k == "choices":
        if not isinstance(v, list) or not all(isinstance(c, str) and c in f.choices for c in v):
            raise SceneError(file, name, f"must be an array of strings, each {f.range_text()}; got {v!r}")
        if len(set(v)) != len(v):
            raise SceneError(file, name, f"lists a face twice: {v!r}")
        return list(v)
    if k == "curve":
        ok = isinstance(v, list) and all(isinstance(p, list) and len(p) == 2 and all(_is_number(c) for c in p)
                                         for p in v)
        if not ok:
            raise SceneError(file, name, f"must be an array of [t, value] pairs of numbers ({f.unit}), got {v!r}")
        for i, (t, y) in enumerate(v):
            _check_range(float(t), f, f"{name}[{i}][0]", file)
            _check_range(float(y), f, f"{name}[{i}][1]", file)
            if i and not float(t) > float(v[i - 1][0]):
                raise SceneError(file, f"{name}[{i}][0]", f"times must increase, got {t!r} after {v[i - 1][0]!r}")
        return [[float(t), float(y)] for t, y in v]
    raise AssertionError(k)  # pragma: no cover


def _cross_checks(cfg: dict, file: str):
    sim, dom, snow = cfg["simulation"], cfg["domain"], cfg["snow"]
    if sim["dt_min"] > sim["dt_max"]:
        raise SceneError(file, "simulation.dt_min",
                         f"must be <= simulation.dt_max ({sim['dt_max']!r}), got {sim['dt_min']!r}")
    if 0.0 < sim["max_step_growth"] < 1.0:
        raise SceneError(file, "simulation.max_step_growth",
                         f"must be 0 (no limit) or at least 1, got {sim['max_step_growth']!r}")
    frames = sim["duration"] * sim["fps"]
    if frames > MAX_FRAMES:
        raise SceneError(file, "simulation.fps", f"{sim['fps']!r} frames/s over simulation.duration = "
                         f"{sim['duration']!r} s would write {frames:.3g} frames; at most {MAX_FRAMES} allowed")
    visc = snow["viscosity"]
    if visc["hourglass_control"] < 0:  # automatic (schema)
        if visc["hourglass_control"] != -1.0:
            raise SceneError(file, "snow.viscosity.hourglass_control", "must be >= 0, or -1 (automatic), got "
                             f"{visc['hourglass_control']!r}")
        visc["hourglass_control"] = 1.0 if visc["integration"] == "implicit" else 0.0
    if visc["hourglass_control"] > 0 and visc["integration"] == "explicit":
        raise SceneError(file, "snow.viscosity.hourglass_control", "with snow.viscosity.integration = 'explicit' "
                         "is not yet available: its explicit step bound is not derived (a random flow gained "
                         "energy at the sound-speed step); use 'implicit' or hourglass_control = 0")
    if visc["eta_updates"] < 0:  # -1, automatic (schema): the implicit pressure's larger steps need 8
        visc["eta_updates"] = 8 if sim["pressure_solver"] == "implicit" else 0
    lo, hi = dom["min"], dom["max"]
    h = snow["spacing"] * snow["smoothing_ratio"]
    for a in range(3):
        if not hi[a] - lo[a] >= 2 * h:
            raise SceneError(file, f"domain.max[{a}]", f"must exceed domain.min[{a}] ({lo[a]!r}) by at least two "
                             f"support radii h = {h:g} m, got {hi[a]!r}")
    cells = math.prod(math.ceil((hi[a] - lo[a]) / h) + 2 for a in range(3))
    if cells > MAX_GRID_CELLS:
        raise SceneError(file, "domain", f"the neighbour grid would have {cells} cells (domain volume / h^3); at most "
                         f"{MAX_GRID_CELLS} allowed: shrink the domain or raise snow.spacing")
    total = 0
    eps = 1e-9 * max(1.0, max(abs(c) for c in lo + hi))
    spacing = snow["spacing"]
    snow_points, least = [], 0.0
    for i, r in enumerate(cfg["regions"]):
        name = f"regions[{i}]"
        for a in range(3):
            if not r["max"][a] > r["min"][a]:
                raise SceneError(file, f"{name}.max[{a}]",
                                 f"must be greater than {name}.min[{a}] ({r['min'][a]!r}), got {r['max'][a]!r}")
            if r["min"][a] < lo[a] - eps or r["max"][a] > hi[a] + eps:
                raise SceneError(file, name, f"box {r['min']}..{r['max']} must lie inside the domain {lo}..{hi}")
        if r["shape"] == "heightfield" and not r["height_map"] and r["wavelength"] < spacing:
            raise SceneError(file, f"{name}.wavelength", f"must be at least snow.spacing ({spacing:g} m): a surface "
                             f"feature smaller than a particle cannot be sampled; got {r['wavelength']!r}")
        estimate = _lattice_size(r["min"], r["max"], region_spacing(cfg, r))
        total += estimate
        if total > MAX_PARTICLES:
            raise SceneError(file, name, f"would hold about {estimate:.3g} particles at spacing {spacing:g} m "
                             f"({total:.3g} in all); at most {MAX_PARTICLES:.3g} allowed: make it smaller "
                             "or raise snow.spacing")
        # a lower bound for the memory check before sampling: a height field keeps at least the part
        # of its box below the lowest surface (noise: 1 - roughness of it; a height map: none known)
        least += estimate if r["shape"] == "box" else 0.0 if r["height_map"] else estimate * (1 - r["roughness"])
    _check_memory(cfg, file, least)
    total = 0
    for i, r in enumerate(cfg["regions"]):
        name = f"regions[{i}]"
        pts = region_points(r, region_spacing(cfg, r))
        if len(pts) == 0:
            raise SceneError(file, name,
                             f"holds no particle at spacing {spacing:g} m (box thinner than the spacing)")
        snow_points.append(pts)
        total += len(pts)
        r.setdefault("temperature", snow["temperature"])
    sint = cfg["sintering"]
    if not sint["warm_limit"] > sint["cold_limit"]:
        raise SceneError(file, "sintering.warm_limit", f"must be greater than sintering.cold_limit "
                         f"({sint['cold_limit']!r}), got {sint['warm_limit']!r}")
    heat = cfg["heat"]
    if heat["kernel_ratio"] > snow["smoothing_ratio"]:
        raise SceneError(file, "heat.kernel_ratio", f"must be <= snow.smoothing_ratio ({snow['smoothing_ratio']!r}): "
                         f"the heat kernel uses the SPH neighbour list; got {heat['kernel_ratio']!r}")
    _check_melting(cfg, file)
    _check_fixed(cfg, file)
    _check_bodies(cfg, file, snow_points, total)
    for i, b in enumerate(cfg["bodies"]):
        name = f"bodies[{i}]"
        starts = [ph["start"] for ph in b["script"]]
        for k in range(1, len(starts)):
            if not starts[k] > starts[k - 1]:
                raise SceneError(file, f"{name}.script[{k}].start",
                                 f"must be later than the phase before ({starts[k - 1]!r}), got {starts[k]!r}")
        for k, ph in enumerate(b["script"]):
            moving = [key for key in ("velocity", "angular_velocity") if any(c != 0.0 for c in ph[key])]
            if ph["release"] and (moving or ph["ramp"] > 0.0):
                raise SceneError(file, f"{name}.script[{k}].{(moving or ['ramp'])[0]}",
                                 "a phase with release = true leaves the body to gravity and the snow: "
                                 "give it no velocity, angular_velocity or ramp")
        if b["motion"] == "scripted" and (not starts or starts[0] > 0):
            raise SceneError(file, f"{name}.script", "a 'scripted' body needs a phase starting at 0 "
                             "(or use motion = 'dynamic' to fall freely until the first phase)")


def _check_fixed(cfg: dict, file) -> None:
    """A fixed region (held in place, ``stages.hold``) starts at rest, and runs with the explicit pressure
    (the implicit pressure's sweeps move every material particle) and leaves some snow free."""
    fixed = [i for i, r in enumerate(cfg["regions"]) if r["fixed"]]
    if not fixed:
        return
    for i in fixed:
        if any(c != 0.0 for c in cfg["regions"][i]["velocity"]):
            raise SceneError(file, f"regions[{i}].velocity", f"a fixed region is held at rest: must be [0, 0, 0], "
                             f"got {cfg['regions'][i]['velocity']!r}")
    if cfg["simulation"]["pressure_solver"] != "explicit":
        raise SceneError(file, f"regions[{fixed[0]}].fixed", "fixed regions with simulation.pressure_solver = "
                         "'implicit' are not yet available: the implicit pressure solve does not hold particles; "
                         "use 'explicit'")
    if len(fixed) == len(cfg["regions"]) and not cfg["bodies"]:
        raise SceneError(file, f"regions[{fixed[0]}].fixed", "every region is fixed and there are no bodies: "
                         "nothing would move")


def _check_melting(cfg: dict, file) -> None:
    """With melting on: the heat model is on, the yield model is one the wet law scales, and no snow
    starts above its melting point (snow that warm would be water)."""
    melt = cfg["melting"]
    if not melt["enabled"]:
        for i, r in enumerate(cfg["regions"]):
            for key in ("liquid_fraction", "refrozen_fraction"):
                if r[key] > 0.0:
                    raise SceneError(file, f"regions[{i}].{key}", f"needs melting.enabled = true (got {r[key]!r} "
                                     "with the dry snow model)")
        return
    if not cfg["heat"]["enabled"]:
        raise SceneError(file, "melting.enabled", "needs heat.enabled = true (melting is driven by the heat model)")
    if cfg["snow"]["viscosity"]["model"] == "paper":
        raise SceneError(file, "snow.viscosity.model", "'paper' with melting.enabled is not yet available: the wet "
                         "law scales 'papanastasiou' or 'biviscous'")
    if cfg["snow"]["pressure_force"] != "conservative":
        raise SceneError(file, "snow.pressure_force", f"{cfg['snow']['pressure_force']!r} with melting.enabled is "
                         "not yet available: snow and meltwater take the energy-conserving force on the Wendland "
                         "kernel ('conservative'); Müller's forms are not consistent in meltwater "
                         "(docs/physics.md#meltwater)")
    t_m = melt["melting_point"]
    for i, r in enumerate(cfg["regions"]):
        w, t = r["liquid_fraction"], r["temperature"]
        if r["refrozen_fraction"] > 1.0 - w:
            raise SceneError(file, f"regions[{i}].refrozen_fraction", f"must be <= 1 - liquid_fraction ({1.0 - w!r}): "
                             f"refrozen ice is part of the ice; got {r['refrozen_fraction']!r}")
        if w == 0.0 and t > t_m:
            raise SceneError(file, f"regions[{i}].temperature", f"must be <= melting.melting_point ({t_m!r} °C) for "
                             f"dry snow: snow warmer than that would be water (set liquid_fraction = 1); got {t!r}")
        if 0.0 < w < 1.0 and t != t_m:
            raise SceneError(file, f"regions[{i}].temperature", f"wet snow (liquid_fraction {w!r}) is at the melting "
                             f"point: must be melting.melting_point ({t_m!r} °C), got {t!r}")
        if w == 1.0 and t < t_m:
            raise SceneError(file, f"regions[{i}].temperature", f"water (liquid_fraction 1) must be at or above "
                             f"melting.melting_point ({t_m!r} °C), got {t!r}")


OVERLAP_FRACTION = 0.9
"""A body particle closer than this fraction of the spacing to a snow particle or to another
body's particle overlaps it (touching lattices are one spacing apart; interleaved ones at most
sqrt(3)/2 = 0.87 spacings, so a body buried in snow is caught at any lattice offset)."""


def _lattice_size(lo, hi, spacing: float) -> float:
    """Number of lattice points of a box (the ``floor(L/s + 1e-6)`` a side of :func:`_box_points`),
    in floating point, so that an absurd box does not overflow an integer."""
    return math.prod(float(max(0.0, math.floor((hi[a] - lo[a]) / spacing + 1e-6))) for a in range(3))


def _body_lattice_size(body: dict, spacing: float) -> float:
    """How many lattice points sampling the body allocates (an upper bound on its particles)."""
    if body["shape"] == "box":
        return _lattice_size([0.0] * 3, body["size"], spacing)
    if body["shape"] == "sphere":
        k = math.ceil(body["radius"] / spacing) + 1
        return float(2 * k + 1) ** 3
    from .meshes import load_mesh, resolve_data_path

    v, _ = load_mesh(resolve_data_path(body["mesh"], None))
    size = (v.max(0) - v.min(0)) * body["scale"]
    return math.prod(float(math.floor(size[a] / spacing + 1e-6) + 2) for a in range(3))


def body_world_points(body: dict, spacing: float):
    """A body's particle positions [m] at t = 0 (world frame), shape (n, 3)."""
    import numpy as np

    from .rigid_bodies import quat_from_euler_xyz, quat_to_matrix

    rot = quat_to_matrix(quat_from_euler_xyz(body["rotation"]))
    return np.asarray(body["position"]) + body_points(body, spacing) @ rot.T


BYTES_PER_PARTICLE = {"float32": (600.0, 1400.0), "float64": (900.0, 2100.0)}
"""Memory per particle [bytes] of a run at smoothing_ratio 2: (fields, neighbour list); the
neighbour part scales with (smoothing_ratio / 2)^3.  Measured as the peak resident size of a
few steps of snow blocks of 13,824 and 110,592 particles (1.7 kB with float32, 2.4 kB with
float64, the implicit pressure 5 % more), rounded up."""

FIXED_BYTES = 300e6
"""Interpreter, NumPy, Numba and the compiled kernels [bytes]."""


def memory_estimate(config: dict, particles: int) -> float:
    """Approximate peak memory [bytes] of a run of the resolved scene with ``particles`` particles."""
    snow, dom = config["snow"], config["domain"]
    h = snow["spacing"] * snow["smoothing_ratio"]
    fields, pairs = BYTES_PER_PARTICLE[config["simulation"]["precision"]]
    cells = math.prod(math.ceil((dom["max"][a] - dom["min"][a]) / h) + 2 for a in range(3))
    return FIXED_BYTES + particles * (fields + pairs * (snow["smoothing_ratio"] / 2) ** 3) + 8.0 * cells


def physical_memory() -> float | None:
    """This machine's physical memory [bytes], or None where the OS does not say."""
    import os

    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def _check_bodies(cfg: dict, file: str, snow_points: list, snow_total: int):
    """Each body: a size the lattice can hold (estimated before sampling), inside the domain,
    clear of the snow and of the other bodies, a name of its own; then the run's memory."""
    import numpy as np
    from scipy.spatial import cKDTree

    from .meshes import MeshError

    spacing = cfg["snow"]["spacing"]
    lo, hi = np.asarray(cfg["domain"]["min"]), np.asarray(cfg["domain"]["max"])
    eps = 1e-9 * max(1.0, float(np.abs(np.concatenate([lo, hi])).max()))
    seen: dict[str, int] = {}
    total = snow_total
    trees = [("the snow", cKDTree(p)) for p in snow_points]  # and each body placed, as it is
    for i, b in enumerate(cfg["bodies"]):
        name = f"bodies[{i}]"
        b.setdefault("name", f"body_{i}" if i else "body")
        if b["name"] in seen:
            raise SceneError(file, f"{name}.name", f"{b['name']!r} is already the name of bodies[{seen[b['name']]}]; "
                             "each body needs its own name (outputs are keyed by it)")
        seen[b["name"]] = i
        try:
            lattice = _body_lattice_size(b, spacing)
        except MeshError as e:
            raise SceneError(file, f"{name}.mesh", str(e)) from None
        if lattice > MAX_PARTICLES or total + lattice > 2 * MAX_PARTICLES:
            raise SceneError(file, name, f"a {b['shape']} this large would be sampled on about {lattice:.3g} lattice "
                             f"points at spacing {spacing:g} m; at most {MAX_PARTICLES:.3g} allowed: make it smaller "
                             "(check its units) or raise snow.spacing")
        try:
            world = body_world_points(b, spacing)
        except MeshError as e:  # a bounding box far too large for the spacing
            raise SceneError(file, f"{name}.mesh", str(e)) from None
        if len(world) == 0:
            raise SceneError(file, name, f"holds no particle at spacing {spacing:g} m (make it larger)")
        total += len(world)
        if total > MAX_PARTICLES:
            raise SceneError(file, name, f"brings the scene to {total} particles; at most {MAX_PARTICLES} allowed")
        wlo, whi = world.min(0), world.max(0)
        if np.any(wlo < lo - eps) or np.any(whi > hi + eps):
            raise SceneError(file, f"{name}.position", "the body reaches outside the domain "
                             f"{lo.tolist()}..{hi.tolist()} (its particles span {np.round(wlo, 6).tolist()}.."
                             f"{np.round(whi, 6).tolist()} m): "
                             "move it or enlarge the domain")
        for what, tree in trees:
            d, _ = tree.query(world, distance_upper_bound=OVERLAP_FRACTION * spacing)
            hit = np.isfinite(d)
            if hit.any():
                where = np.round(world[np.argmax(hit)], 6).tolist()
                raise SceneError(file, f"{name}.position", f"the body overlaps {what}: {int(hit.sum())} of its "
                                 f"{len(world)} particles lie within {OVERLAP_FRACTION:g} spacings of its particles "
                                 f"(e.g. at {where} m); place it clear of it")
        trees.append((name, cKDTree(world)))
    _check_memory(cfg, file, total)


def _check_memory(cfg: dict, file: str, particles: float):
    """SceneError when a run of ``particles`` particles would need more memory than the machine has."""
    need, have = memory_estimate(cfg, particles), physical_memory()
    if have is not None and need > have:
        raise SceneError(file, "snow.spacing", f"a run of {particles:.4g} particles needs about {need / 1e9:.1f} GB "
                         f"of memory; this machine has {have / 1e9:.1f} GB: raise snow.spacing or shrink the regions")


def region_spacing(cfg: dict, region: dict) -> float:
    """The lattice spacing of a region [m]: snow.spacing, or for an initial liquid fraction w > 0
    snow.spacing (rho_snow / rho0(w))^(1/3), so that wet snow and water start at their rest density
    (``physics.density_multiphase``)."""
    s = cfg["snow"]["spacing"]
    w = region.get("liquid_fraction", 0.0)
    if not w:
        return s
    from .physics.density_multiphase import mixture_density
    from .physics.sph_kernels_wendland1995 import lattice_sum

    snow = cfg["snow"]
    rho_s, rho_w, h = snow["density"], cfg["melting"]["water_density"], s * snow["smoothing_ratio"]
    rho0 = mixture_density(w, rho_s, rho_w)
    # the spacing whose lattice sum of the rest volumes is 1, as the snow lattice's is by the
    # normalisation of the volume-fraction density (Wendland kernel): sum(spacing) = (rho0 / rho_s)
    # sum(s).  (rho_s / rho0)^(1/3) s alone left water 1.3 % under-dense (the kernel sum's
    # discreteness at 2.7 spacings per h), and it fell until compressed
    target = rho0 / rho_s * lattice_sum(s, h)
    lo, hi = 0.8 * s * (rho_s / rho0) ** (1.0 / 3.0), 1.2 * s * (rho_s / rho0) ** (1.0 / 3.0)
    for _ in range(60):  # the sum falls as the spacing grows
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if lattice_sum(mid, h) > target else (lo, mid)
    return 0.5 * (lo + hi)


def region_points(region: dict, spacing: float):
    """Lattice points of a region: centres of the cells of size ``spacing``
    that fit inside the box (a box of side L holds floor(L/s + 1e-6) points a side);
    for a height field only those at or below its surface."""
    pts = _box_points(region, spacing)
    if region["shape"] == "heightfield" and pts.shape[1] == 3:
        from .terrain import below_surface

        pts = pts[below_surface(region, pts)]
    return pts


def _box_points(region: dict, spacing: float):
    import numpy as np

    lo = np.asarray(region["min"], dtype=np.float64)
    hi = np.asarray(region["max"], dtype=np.float64)
    n = np.floor((hi - lo) / spacing + 1e-6).astype(np.int64)
    if np.any(n <= 0):
        return np.zeros((0, 3))
    if float(np.prod(n.astype(np.float64))) > MAX_PARTICLES:
        return np.zeros((MAX_PARTICLES + 1, 0))  # only its length is used by the check
    # centre the lattice inside the box
    off = lo + 0.5 * ((hi - lo) - n * spacing) + 0.5 * spacing
    axes = [off[a] + spacing * np.arange(n[a]) for a in range(3)]
    g = np.meshgrid(*axes, indexing="ij")
    return np.stack([c.ravel() for c in g], axis=1)


def body_points(body: dict, spacing: float):
    """Lattice points (body frame, centred on 0) of a body at the snow spacing.

    box: the ``floor(size/s + 1e-6)`` cell centres per axis; sphere: the lattice
    points (offset by s/2 when that fits better) within ``radius`` of the centre;
    mesh: the voxelised mesh (:func:`snowsim.meshes.voxelise`), centred on its
    scaled bounding box (``body["mesh"]`` already resolved by validation).
    """
    import numpy as np

    if body["shape"] == "box":
        size = np.asarray(body["size"], dtype=np.float64)
        return _box_points({"min": list(-size / 2), "max": list(size / 2)}, spacing)
    if body["shape"] == "mesh":
        from .meshes import mesh_points, resolve_data_path

        return mesh_points(resolve_data_path(body["mesh"], None), spacing, body["scale"], body["fill"])
    r = body["radius"]
    k = int(np.ceil(r / spacing)) + 1
    best = np.zeros((0, 3))
    for off in (0.0, 0.5):
        g = (np.arange(-k, k + 1) + off) * spacing
        pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        pts = pts[(pts**2).sum(1) <= r * r * (1 + 1e-9)]
        if abs(len(pts) * spacing**3 - 4 / 3 * np.pi * r**3) < abs(len(best) * spacing**3 - 4 / 3 * np.pi * r**3):
            best = pts
    return best
