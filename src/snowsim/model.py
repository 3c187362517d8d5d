"""Static model (parameters from the scene) and time-varying state.

``Model`` holds what does not change during a run: material parameters, kernel
constants, the domain and the time-step controls.  ``State`` holds the particle
arrays.  Per-particle arrays are kept in neighbour-grid cell order (permuted
every step); ``State.id`` maps each slot back to the particle's fixed index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .physics import sph_kernels_mueller2003 as kern
from .physics.pressure_mueller2003 import PRESSURE_FORMS
from .physics.viscosity_herschel_bulkley import YIELD_MODELS
from .rigid_bodies import RigidBodies, mass_properties, quat_from_euler_xyz, quat_to_matrix
from .scene import Scene, body_points, region_points
from .schema import WALL_FACES

SNOW = 0
"""Material index of snow in ``State.material``."""

OBJECT = 1
"""Material index of rigid-body particles in ``State.material``."""

MATERIAL_NAMES = ("snow", "object")
"""Names of the material indices written to frames."""


def lattice_mass(rho0: float, spacing: float, h: float) -> float:
    """Particle mass [kg] that makes the poly6 density of an infinite cubic
    lattice of the given spacing equal rho0 exactly:
    ``m = rho0 / sum_lattice W_poly6(|r|, h)`` (self included)."""
    k = int(math.ceil(h / spacing))
    r = np.arange(-k, k + 1) * spacing
    gx, gy, gz = np.meshgrid(r, r, r, indexing="ij")
    r2 = gx**2 + gy**2 + gz**2
    w = np.where(r2 < h * h, (h * h - r2) ** 3, 0.0).sum() * kern.poly6_coef(h)
    return rho0 / w


def _lattice_density(spacing: float, h: float, mass: float, open_axes: int) -> float:
    """poly6 density of a lattice particle whose lattice stops at its own layer
    along the first ``open_axes`` axes (0: bulk, 1: flat surface, 2: edge)."""
    k = int(math.ceil(h / spacing))
    full = np.arange(-k, k + 1) * spacing
    half = np.arange(0, k + 1) * spacing  # the particle's own layer and those on one side
    axes = [half if a < open_axes else full for a in range(3)]
    g = np.meshgrid(*axes, indexing="ij")
    r2 = sum(c**2 for c in g)
    return mass * kern.poly6_coef(h) * np.where(r2 < h * h, (h * h - r2) ** 3, 0.0).sum()


def flat_surface_density(spacing: float, h: float, mass: float) -> float:
    """poly6 density of a particle in the top layer of a half-infinite cubic lattice [kg/m^3]."""
    return _lattice_density(spacing, h, mass, 1)


def wall_edge_coef(rho0: float, spacing: float, h: float, mass: float, plane_coef: float) -> float:
    """gamma of ``walls_bell2005.wall_density``: a lattice particle in the edge of two
    walls (s/2 from each) gets rho0 = rho_edge + rho0 (2 f - gamma f^2)."""
    k = int(math.ceil(h / spacing))
    z = spacing + spacing * np.arange(k + 2)
    f = plane_coef * np.where(z < h, (h * h - z * z) ** 4, 0.0).sum() / rho0
    edge = _lattice_density(spacing, h, mass, 2) / rho0
    return (edge + 2 * f - 1.0) / (f * f)


def wall_plane_coef(rho0: float, spacing: float, h: float, mass: float) -> float:
    """Factor of ``walls_bell2005.wall_density`` that makes the first layer of a
    cubic lattice resting on a wall (centres s/2 from it) have density rho0:
    rho0 = (lattice sum over the half space) + coef * sum_k (h^2 - z_k^2)^4."""
    k = int(math.ceil(h / spacing))
    half = flat_surface_density(spacing, h, mass)
    z = 0.5 * spacing + 0.5 * spacing + spacing * np.arange(k + 2)
    planes = np.where(z < h, (h * h - z * z) ** 4, 0.0).sum()
    return (rho0 - half) / planes


@dataclass
class Model:
    """Parameters of a run (static).  Units SI.

    h: SPH support radius [m]; spacing: particle spacing [m]; radius: contact
    radius spacing/2 [m]; mass: snow particle mass [kg]; rho0: rest density
    [kg/m^3]; stiffness: k [m^2/s^2]; sound_speed: sqrt(k) [m/s];
    gravity: [m/s^2], shape (3,); lo, hi: domain corners [m], shape (3,);
    walled: shape (6,) int8, faces x-, x+, y-, y+, z-, z+.
    """

    dtype: type
    h: float
    spacing: float
    radius: float
    mass: float
    rho0: float
    stiffness: float
    sound_speed: float
    clamp_negative: bool
    pressure_scale: float
    gravity: np.ndarray
    poly6_coef: float
    grad_coef: float
    eta_kernel: object
    mu: float
    flow_index: float
    yield_stress: float
    regularisation: float
    eta_max: float
    implicit_viscosity: bool
    cg_warm_start: bool
    viscosity_enabled: bool
    cg_tolerance: float
    cg_max_iterations: int
    lo: np.ndarray
    hi: np.ndarray
    walled: np.ndarray
    wall_plane_coef: float
    wall_edge_coef: float
    wall_k_r: float
    wall_zeta: float
    wall_friction: float
    wall_zeta_t: float
    dt_max: float
    dt_min: float
    cfl: float
    force_factor: float
    contact_factor: float
    viscous_factor: float
    duration: float
    fps: float
    implicit_pressure: bool = False
    pressure_tolerance: float = 1e-4
    pressure_min_iterations: int = 1
    pressure_max_iterations: int = 100
    implicit_contact: bool = False
    eta_updates: int = 0
    implicit_courant: float = 1.5
    heat_enabled: bool = False
    heat_radius: float = 0.0
    heat_lap_coef: float = 0.0
    convection_rate: float = 0.0
    air_temperature: float = 0.0
    air_temperature_curve: list = field(default_factory=list)
    exposure_flat: float = 0.5
    exposure_lone: float = 1.0
    k_cond_max: float = 0.0
    has_bodies: bool = False
    sintering_enabled: bool = False
    sintering_cold: float = -20.0
    sintering_warm: float = 0.0
    sintering_reach: float = 0.0


@dataclass
class State:
    """Particle state, arrays in cell order.

    x: positions [m], (n, 3); v: velocities [m/s], (n, 3); m: masses [kg], (n,);
    rho: density [kg/m^3], (n,); p: pressure [Pa], (n,); eta: effective
    viscosity [Pa s], (n,); acc: acceleration of the last step [m/s^2], (n, 3);
    material: material index, (n,) int8; body: rigid body index or -1, (n,)
    int32; id: fixed particle index, (n,) int64; T: temperature [°C], (n,);
    dTdt: its rate [K/s], (n,); exposure: fraction open to the air, (n,);
    k_cond: conduction coefficient [m^2/s], (n,); friction: contact friction,
    (n,); q_sint: sintering coefficient [N/m^4], (n,); theta: sintering
    activity, (n,); r_local: body-frame offset of object particles [m], (n, 3);
    a_visc: viscous acceleration of the last implicit solve [m/s^2], (n, 3),
    its warm start; bodies: the rigid bodies' state; time: [s]; steps: count.
    """

    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    rho: np.ndarray
    p: np.ndarray
    eta: np.ndarray
    acc: np.ndarray
    material: np.ndarray
    body: np.ndarray
    id: np.ndarray
    T: np.ndarray
    dTdt: np.ndarray
    exposure: np.ndarray
    k_cond: np.ndarray
    friction: np.ndarray
    q_sint: np.ndarray
    theta: np.ndarray
    r_local: np.ndarray
    a_visc: np.ndarray = None
    bodies: object = None
    time: float = 0.0
    steps: int = 0
    permuted: tuple = field(default=("x", "v", "m", "material", "body", "id", "T", "k_cond", "friction", "q_sint", "r_local", "a_visc"))

    @property
    def n(self) -> int:
        return self.x.shape[0]

    def by_id(self, name: str) -> np.ndarray:
        """Array ``name`` reordered so row k belongs to particle k."""
        a = getattr(self, name)
        out = np.empty_like(a)
        out[self.id] = a
        return out


def build(scene: Scene) -> tuple[Model, State]:
    """Model and initial state of a validated scene."""
    c = scene.config
    sim, dom, snow, visc, wall = c["simulation"], c["domain"], c["snow"], c["snow"]["viscosity"], c["domain"]["wall"]
    dtype = np.float32 if sim["precision"] == "float32" else np.float64
    s = snow["spacing"]
    h = s * snow["smoothing_ratio"]
    mass = lattice_mass(snow["density"], s, h)

    rng = np.random.default_rng(sim["seed"])
    xs, vs, temps, kc, fr, rl, bod, qs = [], [], [], [], [], [], [], []
    for r in c["regions"]:
        pts = region_points(r, s)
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
    names, X0, q0, V0, W0, masses, inertias, scripts, scripted = [], [], [], [], [], [], [], [], []
    for b_index, b in enumerate(c["bodies"]):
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
        names.append(b["name"])
        X0.append(com)
        q0.append(q)
        V0.append(b["velocity"])
        W0.append(w)
        masses.append(M)
        inertias.append(inertia)
        scripts.append([(ph["start"], np.asarray(ph["velocity"]), np.asarray(ph["angular_velocity"]), ph["ramp"])
                        for ph in b["script"]])
        scripted.append(b["motion"] == "scripted")
    bodies = RigidBodies(names, X0, q0, V0, W0, masses, inertias, scripts, scripted)
    x = np.ascontiguousarray(np.concatenate(xs), dtype=dtype)
    v = np.ascontiguousarray(np.concatenate(vs), dtype=dtype)
    body = np.concatenate(bod).astype(np.int32)
    n = x.shape[0]
    heat = c["heat"]
    l = heat["kernel_ratio"] * s

    k = snow["stiffness"]
    model = Model(
        dtype=dtype,
        h=h,
        spacing=s,
        radius=0.5 * s,
        mass=mass,
        rho0=snow["density"],
        stiffness=k,
        sound_speed=math.sqrt(k),
        clamp_negative=snow["negative_pressure"] == "clamp",
        pressure_scale=PRESSURE_FORMS[snow["pressure_force"]],
        gravity=np.asarray(sim["gravity"], dtype=dtype),
        poly6_coef=kern.poly6_coef(h),
        grad_coef=kern.spiky_grad_coef(h),
        eta_kernel=YIELD_MODELS[visc["model"]],
        mu=visc["consistency"],
        flow_index=visc["flow_index"],
        yield_stress=visc["yield_stress"],
        regularisation=visc["regularisation"],
        eta_max=visc["max_viscosity"],
        implicit_viscosity=visc["integration"] == "implicit",
        viscosity_enabled=(visc["consistency"] > 0 or visc["yield_stress"] > 0),
        cg_tolerance=visc["tolerance"],
        cg_max_iterations=visc["max_iterations"],
        cg_warm_start=visc["warm_start"],
        lo=np.asarray(dom["min"], dtype=dtype),
        hi=np.asarray(dom["max"], dtype=dtype),
        walled=np.array([f in dom["walls"] for f in WALL_FACES], dtype=np.int8),
        wall_plane_coef=wall_plane_coef(snow["density"], s, h, mass),
        wall_edge_coef=wall_edge_coef(snow["density"], s, h, mass, wall_plane_coef(snow["density"], s, h, mass)),
        wall_k_r=wall["stiffness"] * s,
        wall_zeta=wall["damping_ratio"],
        wall_friction=wall["friction"],
        wall_zeta_t=wall["tangential_damping_ratio"],
        dt_max=sim["dt_max"],
        dt_min=sim["dt_min"],
        cfl=sim["cfl"],
        force_factor=sim["force_factor"],
        contact_factor=sim["contact_factor"],
        viscous_factor=sim["viscous_factor"],
        implicit_pressure=sim["pressure_solver"] == "implicit",
        pressure_tolerance=sim["pressure_tolerance"],
        pressure_min_iterations=sim["pressure_min_iterations"],
        pressure_max_iterations=sim["pressure_max_iterations"],
        implicit_contact=sim["contact_solver"] == "implicit",
        implicit_courant=sim["implicit_courant"],
        eta_updates=(visc["eta_updates"] if visc["eta_updates"] >= 0
                     else (8 if sim["pressure_solver"] == "implicit" else 0)),
        duration=sim["duration"],
        fps=sim["fps"],
        heat_enabled=heat["enabled"],
        heat_radius=l,
        heat_lap_coef=kern.visc_lap_coef(l),
        convection_rate=heat["convection"] * math.pi * s * s,
        air_temperature=heat["air_temperature"],
        air_temperature_curve=[tuple(p) for p in heat["air_temperature_curve"]],
        exposure_flat=1.0 - flat_surface_density(s, h, mass) / snow["density"],
        exposure_lone=1.0 - mass * kern.poly6_coef(h) * h**6 / snow["density"],
        k_cond_max=float(max(np.concatenate(kc).max(initial=0.0), 0.0)),
        has_bodies=bodies.n > 0,
        sintering_enabled=c["sintering"]["enabled"],
        sintering_cold=c["sintering"]["cold_limit"],
        sintering_warm=c["sintering"]["warm_limit"],
        sintering_reach=(1.0 + c["sintering"]["reach"]) * s,
    )
    state = State(
        x=x,
        v=v,
        m=np.full(n, mass, dtype=dtype),
        rho=np.zeros(n, dtype=dtype),
        p=np.zeros(n, dtype=dtype),
        eta=np.zeros(n, dtype=dtype),
        acc=np.zeros((n, 3), dtype=dtype),
        material=np.where(body < 0, SNOW, OBJECT).astype(np.int8),
        body=body,
        id=np.arange(n, dtype=np.int64),
        T=np.concatenate(temps).astype(dtype),
        dTdt=np.zeros(n, dtype=dtype),
        exposure=np.zeros(n, dtype=dtype),
        k_cond=np.concatenate(kc).astype(dtype),
        friction=np.concatenate(fr).astype(dtype),
        q_sint=np.concatenate(qs).astype(dtype),
        theta=np.zeros(n, dtype=dtype),
        a_visc=np.zeros((n, 3), dtype=dtype),
        r_local=np.ascontiguousarray(np.concatenate(rl), dtype=dtype),
        bodies=bodies,
    )
    return model, state
