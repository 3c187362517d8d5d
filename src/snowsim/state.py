"""Time-varying state: the per-particle arrays, the rigid bodies, time and step count.

Which per-particle arrays a state holds is declared, not hard-wired: the core
fields below (every run has them) plus the ``FieldSpec`` of every stage the
scene chose (``stages``).  A field either *follows the sort* -- it carries
information from one step to the next and is permuted with the particles into
neighbour-grid cell order at the start of every step -- or is recomputed every
step after the sort (densities, rates, accelerations), so permuting it would be
wasted work.  ``State.id`` maps each slot back to the particle's fixed index.

Initial values come from the scene (``initial_particles``): positions and
velocities of the regions and bodies, per-particle properties of their
materials (temperature, conduction, friction, sintering coefficient).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .physics import OBJECT, PHASE_NAMES, SNOW
from .physics.neighbours_grid import permute_rows
from .rigid_bodies import RigidBodies, mass_properties, quat_from_euler_xyz, quat_to_matrix
from .scene import body_points, region_points, region_spacing

__all__ = ["CORE_FIELDS", "FieldSpec", "OBJECT", "PHASE_NAMES", "SNOW", "State", "initial_particles", "merge_specs"]

_KINDS = {"int8": np.int8, "int32": np.int32, "int64": np.int64, "float64": np.float64}


@dataclass(frozen=True)
class FieldSpec:
    """One per-particle array.

    name: attribute of ``State``; components: 0 for shape (n,), c for (n, c);
    kind: ``"real"`` (the state's precision, simulation.precision), ``"float64"`` (whatever the
    precision) or an integer type (``"int8"``, ``"int32"``, ``"int64"``); unit: SI unit ("" if
    none); doc: what it is; follows_sort: permuted with the particles every
    step (it carries over from one step to the next).
    """

    name: str
    components: int
    kind: str
    unit: str
    doc: str
    follows_sort: bool

    def dtype(self, real):
        return real if self.kind == "real" else _KINDS[self.kind]

    def shape(self, n: int) -> tuple:
        return (n,) if self.components == 0 else (n, self.components)


CORE_FIELDS = (
    FieldSpec("x", 3, "real", "m", "position", True),
    FieldSpec("v", 3, "real", "m/s", "velocity (end of the last step)", True),
    FieldSpec("m", 0, "real", "kg", "mass", True),
    FieldSpec("phase", 0, "int8", "", "phase index: snow 0, object 1 (physics.SNOW, physics.OBJECT)", True),
    FieldSpec("body", 0, "int32", "", "rigid body index, -1 for snow", True),
    FieldSpec("id", 0, "int64", "", "fixed particle index (row in every frame)", True),
    FieldSpec("T", 0, "real", "°C", "temperature", True),
    FieldSpec("rho", 0, "real", "kg/m^3", "density (summation and the walls' ghost lattice)", False),
    FieldSpec("p", 0, "real", "Pa", "pressure", False),
    FieldSpec("eta", 0, "real", "Pa s", "effective viscosity (0 on object particles)", False),
    FieldSpec("acc", 3, "real", "m/s^2", "acceleration of the last step (every force)", False),
)
"""Fields every state has (frames and the summary read them)."""


def merge_specs(specs) -> dict[str, FieldSpec]:
    """One spec per name from several declarations; a field follows the sort if any declaration says so.
    Two declarations of one name with different shapes or kinds are a programming error."""
    out: dict[str, FieldSpec] = {}
    for s in specs:
        old = out.get(s.name)
        if old is None:
            out[s.name] = s
            continue
        if (old.components, old.kind) != (s.components, s.kind):
            raise ValueError(f"field {s.name!r} declared as {old.components}x{old.kind} and {s.components}x{s.kind}")
        if s.follows_sort and not old.follows_sort:
            out[s.name] = s
    return out


class State:
    """Particle arrays (attributes named by their ``FieldSpec``, in cell order), the rigid bodies'
    state (``bodies``), simulated time [s] (``time``) and completed steps (``steps``).

    ``eta_of_v``: True when ``eta`` holds the effective viscosity of the current ``v`` (left by an
    implicit viscosity solve that updated eta from its solved velocity), so the next step need not
    recompute it.

    ``viscosity_reference``: what the implicit viscosity solve carries from step to step besides the
    fields, ``[rz, age, dt]``: the preconditioned residual at v* it last measured its tolerance against,
    how many steps ago, and at which dt [s] (``ImplicitViscosity.solve``); checkpointed with the fields.
    ``last_dt``: the last step's dt [s] (0: none yet), which ``simulation.max_step_growth`` bounds the
    next step by (``stages.integrator.TimeStep``; set by ``Simulation.step``, not by ``evaluate``); checkpointed.
    """

    def __init__(self, specs: dict[str, FieldSpec], arrays: dict[str, np.ndarray], bodies: RigidBodies):
        self.specs = dict(specs)
        for name, a in arrays.items():
            setattr(self, name, a)
        self.bodies = bodies
        self.time = 0.0
        self.steps = 0
        self.eta_of_v = False
        self.viscosity_reference = [0.0, 0, 0.0]
        self.last_dt = 0.0

    @classmethod
    def allocate(cls, specs: dict[str, FieldSpec], n: int, real, initial: dict, bodies: RigidBodies) -> State:
        """Arrays for ``specs``: from ``initial`` where it has the field (cast to the field's type), else zeros."""
        arrays = {}
        for name, s in specs.items():
            dtype = s.dtype(real)
            if name in initial:
                a = np.ascontiguousarray(initial[name], dtype=dtype)
                if a.shape != s.shape(n):
                    raise ValueError(f"initial {name}: shape {a.shape}, expected {s.shape(n)}")
            else:
                a = np.zeros(s.shape(n), dtype=dtype)
            arrays[name] = a
        return cls(specs, arrays, bodies)

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @property
    def sorted_fields(self) -> tuple[str, ...]:
        """Names of the fields permuted with the particles every step."""
        return tuple(name for name, s in self.specs.items() if s.follows_sort)

    def permute(self, perm: np.ndarray, scratch: dict | None = None):
        """Reorder the particles: slot k gets the particle that was in slot perm[k], in every field
        that follows the sort.  scratch (name -> array of the field's shape) receives the old
        arrays, which become the buffers of the next call (no allocation in a run)."""
        scratch = {} if scratch is None else scratch
        for name in self.sorted_fields:
            src = getattr(self, name)
            dst = scratch.get(name)
            if dst is None:
                dst = np.empty_like(src)
            permute_rows(src, perm, dst)
            setattr(self, name, dst)
            scratch[name] = src

    def by_id(self, name: str) -> np.ndarray:
        """Array ``name`` reordered so row k belongs to particle k."""
        a = getattr(self, name)
        out = np.empty_like(a)
        out[self.id] = a
        return out


def initial_particles(config: dict, spacing: float, mass: float, seed: int) -> tuple[dict, RigidBodies]:
    """Initial per-particle values (float64 / int arrays by field name) and the rigid bodies of a
    validated scene configuration: the regions' snow particles, then each body's particles.

    Fields: x, v, m, phase, body, id, T, k_cond, friction, q_sint, r_local, w, refrozen, radius, held (see the
    stages' specs).
    """
    snow = config["snow"]
    rng = np.random.default_rng(seed)
    s = spacing
    xs, vs, temps, kc, fr, rl, bod, qs, ws, rf, hd = [], [], [], [], [], [], [], [], [], [], []
    for r in config["regions"]:
        pts = region_points(r, region_spacing(config, r))
        if r["jitter"] > 0:
            pts = pts + rng.uniform(-r["jitter"], r["jitter"], size=pts.shape) * s
        xs.append(pts)
        vs.append(np.broadcast_to(np.asarray(r["velocity"]), pts.shape))
        temps.append(np.full(len(pts), r["temperature"]))
        kc.append(np.full(len(pts), snow["conductivity"]))
        fr.append(np.zeros(len(pts)))
        qs.append(np.full(len(pts), snow["sintering"]))
        rl.append(np.zeros_like(pts))
        bod.append(np.full(len(pts), -1))
        ws.append(np.full(len(pts), r.get("liquid_fraction", 0.0)))
        rf.append(np.full(len(pts), r.get("refrozen_fraction", 0.0)))
        hd.append(np.full(len(pts), 1 if r.get("fixed", False) else 0))
    names, X0, q0, V0, W0, masses, inertias, scripts, scripted = [], [], [], [], [], [], [], [], []
    for b_index, b in enumerate(config["bodies"]):
        pts = body_points(b, s)
        local = pts - pts.mean(0)
        q = quat_from_euler_xyz(b["rotation"])
        R = quat_to_matrix(q)
        com = np.asarray(b["position"]) + R @ pts.mean(0)
        M, inertia = mass_properties(local, b["density"] * s**3, s)
        world = com + local @ R.T
        w = np.asarray(b["angular_velocity"], dtype=np.float64)
        xs.append(world)
        vs.append(np.asarray(b["velocity"]) + np.cross(w, world - com))
        temps.append(np.full(len(pts), b["temperature"]))
        kc.append(np.full(len(pts), b["conductivity"]))
        fr.append(np.full(len(pts), b["friction"]))
        qs.append(np.full(len(pts), b["sintering"]))
        rl.append(local)
        bod.append(np.full(len(pts), b_index))
        ws.append(np.zeros(len(pts)))
        rf.append(np.zeros(len(pts)))
        hd.append(np.zeros(len(pts)))
        names.append(b["name"])
        X0.append(com)
        q0.append(q)
        V0.append(b["velocity"])
        W0.append(w)
        masses.append(M)
        inertias.append(inertia)
        scripts.append([(ph["start"], np.asarray(ph["velocity"]), np.asarray(ph["angular_velocity"]), ph["ramp"],
                         ph["release"]) for ph in b["script"]])
        scripted.append(b["motion"] == "scripted")
    bodies = RigidBodies(names, X0, q0, V0, W0, masses, inertias, scripts, scripted)
    body = np.concatenate(bod).astype(np.int32)
    n = body.shape[0]
    initial = {
        "x": np.concatenate(xs),
        "v": np.concatenate(vs),
        "m": np.full(n, mass),
        "phase": np.where(body < 0, SNOW, OBJECT).astype(np.int8),
        "body": body,
        "id": np.arange(n, dtype=np.int64),
        "T": np.concatenate(temps),
        "k_cond": np.concatenate(kc),
        "friction": np.concatenate(fr),
        "q_sint": np.concatenate(qs),
        "r_local": np.concatenate(rl),
        "w": np.concatenate(ws),
        "refrozen": np.concatenate(rf),
        "radius": np.full(n, 0.5 * s),
        "held": np.concatenate(hd).astype(np.int8),
    }
    return initial, bodies
