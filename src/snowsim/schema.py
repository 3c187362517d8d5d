"""The scene-file format: every key, its type, unit, default and allowed range.

This table is the single source of truth for the scene format.  Validation
(:mod:`snowsim.scene`), the resolved scene written into every output folder,
the JSON schema checked in at ``snowsim/scene.schema.json`` and the reference
page ``docs/scene-format.md`` are all derived from it.

Units are SI throughout, temperatures in °C.  A key with ``default=REQUIRED``
must be given in the scene file; every other key may be left out and is filled
in with its default (listed here, one comment per key).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

REQUIRED = object()
"""Marker: the key has no default and must be given."""

WALL_FACES = ("x-", "x+", "y-", "y+", "z-", "z+")


@dataclass(frozen=True)
class Field:
    """One scalar/vector key of the scene format.

    kind: ``"float"``, ``"int"``, ``"bool"``, ``"str"``, ``"vec3"`` (three
    numbers), ``"choice"`` (one string of ``choices``), ``"choices"`` (a list
    of distinct strings of ``choices``) or ``"curve"`` (a list of [t, value]
    pairs with increasing t).  A default of None means "derived from another
    key" (the doc says which); the key is then left out of the resolved scene
    until resolution fills it.
    """

    kind: str
    default: Any
    doc: str
    unit: str = ""
    lo: float | None = None  # lower bound
    hi: float | None = None  # upper bound
    lo_open: bool = False  # lower bound excluded
    hi_open: bool = False  # upper bound excluded
    choices: tuple[str, ...] = ()

    def range_text(self) -> str:
        """Human-readable allowed range, e.g. ``"> 0"`` or ``"in [0, 1]"``."""
        if self.kind in ("choice", "choices"):
            return "one of " + ", ".join(repr(c) for c in self.choices)
        lo, hi = self.lo, self.hi
        if lo is not None and hi is not None:
            lb = "(" if self.lo_open else "["
            rb = ")" if self.hi_open else "]"
            return f"in {lb}{_num(lo)}, {_num(hi)}{rb}"
        if lo is not None:
            return ("> " if self.lo_open else ">= ") + _num(lo)
        if hi is not None:
            return ("< " if self.hi_open else "<= ") + _num(hi)
        return "any finite value"


@dataclass(frozen=True)
class Section:
    """A TOML table: named fields and sub-sections."""

    doc: str
    fields: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class TableArray:
    """A TOML array of tables (``[[name]]``), each validated by ``item``."""

    doc: str
    item: Section
    min_items: int = 0


def _num(x: float) -> str:
    return repr(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(x)


def _pos(doc, default, unit="", hi=None):
    return Field("float", default, doc, unit, lo=0.0, lo_open=True, hi=hi)


def _nonneg(doc, default, unit="", hi=None):
    return Field("float", default, doc, unit, lo=0.0, hi=hi)


# --------------------------------------------------------------------------
# The format.  Defaults live here and nowhere else.
# --------------------------------------------------------------------------

SIMULATION = Section(
    "Run control: duration, output rate, time-step bounds, gravity, precision.",
    {
        # simulated time to run [s]
        "duration": _pos("Simulated time to run.", 1.0, "s", hi=1e6),
        # output frames per simulated second
        "fps": Field("float", 30.0, "Output frames per simulated second (at least one frame per 1000 s).", "1/s", lo=1e-3, hi=1e5),
        # upper bound of the adaptive time step [s]
        "dt_max": _pos("Largest time step the adaptive stepper may take.", 1e-3, "s", hi=1.0),
        # a step below this means the run has gone unstable: stop with an error [s]
        "dt_min": _pos("Smallest time step allowed; a smaller required step stops the run as unstable.", 1e-7, "s", hi=1.0),
        # Courant number: dt <= cfl * h / (c + |v|max)
        "cfl": Field("float", 0.4, "Courant number: dt <= cfl * h / (c + |v|max).", "", lo=0.0, hi=1.0, lo_open=True),
        # force limit: dt <= force_factor * sqrt(h / |a|max)
        "force_factor": Field("float", 0.25, "Force limit: dt <= force_factor * sqrt(h / |a|max).", "", lo=0.0, hi=1.0, lo_open=True),
        # contact limit: dt <= contact_factor * sqrt(m / k_r) (Bell-2005 springs). Symplectic Euler keeps
        # a spring with damping ratio 0.5 stable up to omega dt = 2 (sqrt(1 + 0.25) - 0.5) = 1.24, so 0.5
        # allows (1.24 / 0.5)^2 = 6 springs pushing one particle the same way; at 0.5 the CFL limit
        # binds first in both paper scenes (docs/performance.md: 1.29x fewer steps, metrics within the
        # spread of a half-step run)
        "contact_factor": Field("float", 0.5, "Contact limit: dt <= contact_factor * sqrt(m / k_r) of the wall springs.", "", lo=0.0, hi=1.0, lo_open=True),
        # approach limit (a contact Courant condition): a step closes no snow-object pair by more than its gap
        # and approach_factor of its contact distance d, dt <= (max(gap, 0) + approach_factor d) / closing
        # speed. The contacts and the solves after them see the start-of-step contact set: at 3 ms the hot
        # box's impact sank it 1 mm deeper, and the stomp's knock threw off snow that at 0.75 ms stays
        # on the sole (docs/physics.md#contact-approach). 0 turns the limit off.
        # largest ratio of a step to the one before (0: none)
        "max_step_growth": Field("float", 0.0, "Largest ratio of a step to the step before it (0: no limit; else at least 1). After the approach limit lets go, a step back at full length skipped part of heat-drop's impact (heat-drop sets 1.5; docs/performance.md#step-growth).", "", lo=0.0, hi=100.0),
        "approach_factor": Field("float", 0.02, "Approach limit: dt <= (max(gap, 0) + approach_factor * d) / closing speed over the snow-object pairs (d the contact distance); 0 turns it off.", "", lo=0.0, hi=10.0),
        # time integration of the pressure (same equation of state): "explicit" (symplectic Euler, dt bound
        # by the sound speed) or "implicit" (backward Euler, pressure_implicit_euler; dt bound by |v| only)
        "pressure_solver": Field("choice", "explicit", "'explicit': pressure from the start-of-step density, dt <= cfl * h / (c + |v|max); 'implicit': backward Euler (relaxed Jacobi, pressure_implicit_euler), dt <= cfl * spacing / |v|max and implicit_courant * h / c.", choices=("explicit", "implicit")),
        # implicit pressure: acoustic Courant number, dt <= implicit_courant * h / c. At 1.5 the stomp's
        # adhesion metrics are those of the explicit solver, at 2.0 13 % less snow sticks
        # (docs/performance.md#what-bounds-the-time-step)
        "implicit_courant": Field("float", 1.5, "Implicit pressure: dt <= implicit_courant * h / c, c = sqrt(stiffness) (explicit pressure: cfl applies to c instead): a bound of accuracy, the pressure sweeps converge at any value (their relaxation falls with the step).", "", lo=0.0, hi=100.0, lo_open=True),
        # implicit pressure: stop when the mean |density residual| of the compressed particles is below this times rho_0
        "pressure_tolerance": Field("float", 1e-4, "Implicit pressure: stop when the mean density residual (compressed particles) is below this fraction of rho_0.", "", lo=1e-8, hi=0.1),
        # implicit pressure: bounds of the Jacobi sweeps per step
        "pressure_min_iterations": Field("int", 1, "Implicit pressure: fewest Jacobi sweeps per step.", "", lo=1, hi=1000),
        "pressure_max_iterations": Field("int", 100, "Implicit pressure: most Jacobi sweeps per step (an unconverged step is counted in the summary).", "", lo=1, hi=100000),
        # time integration of the Bell-2005 contact springs: "explicit" (dt bound by contact_factor) or
        # "implicit" (per-particle linearised backward Euler, contact_implicit_bell2005; no contact limit)
        "contact_solver": Field("choice", "explicit", "'explicit': dt <= contact_factor * sqrt(m / k_r); 'implicit': each snow particle's contacts linearised backward Euler, no contact limit.", choices=("explicit", "implicit")),
        # viscous limit (explicit viscosity only): dt <= viscous_factor * rho0 h^2 / eta_max
        "viscous_factor": Field("float", 0.1, "Explicit-viscosity limit: dt <= viscous_factor * rho0 * h^2 / eta_max (unused with implicit viscosity).", "", lo=0.0, hi=1.0, lo_open=True),
        # gravitational acceleration [m/s^2]
        "gravity": Field("vec3", [0.0, 0.0, -9.81], "Gravitational acceleration.", "m/s^2", lo=-1e4, hi=1e4),
        # floating-point precision of the particle state
        "precision": Field("choice", "float32", "Floating-point type of the particle state.", choices=("float32", "float64")),
        # seed of the random generator (region jitter)
        "seed": Field("int", 0, "Seed of the random generator (used by region jitter).", lo=0, hi=2**32 - 1),
    },
)

WALL = Section(
    "Bell-2005 contact springs between particles and the domain walls (SPEC eq. 7).",
    {
        # wall contact modulus E [Pa]; spring k_r = E * spacing [N/m]
        "stiffness": _pos("Contact modulus E; the wall spring is k_r = E * spacing.", 4e4, "Pa", hi=1e12),
        # normal damping as a fraction of critical, k_d = 2 zeta sqrt(k_r m)
        "damping_ratio": _nonneg("Normal damping as a fraction of critical: k_d = 2 * zeta * sqrt(k_r * m).", 0.5, "", hi=10.0),
        # Coulomb friction coefficient mu_f
        "friction": _nonneg("Coulomb friction coefficient mu_f.", 0.6, "", hi=10.0),
        # viscous tangential coefficient as a fraction of critical, k_t = 2 zeta_t sqrt(k_r m)
        "tangential_damping_ratio": _nonneg("Tangential viscous coefficient as a fraction of critical: k_t = 2 * zeta_t * sqrt(k_r * m).", 1.0, "", hi=100.0),
        # implicit contacts: also take a wall the particle reaches within the step (no contact chatter)
        "predictive": Field("bool", True, "Implicit contacts (simulation.contact_solver = 'implicit'): a wall that a particle is within 1 % of its radius of touching, or reaches within the step at its velocity after the explicit forces, is one of its contacts in that step, so a particle resting at the contact distance does not switch in and out of contact every other step (docs/physics.md#predictive-wall-contacts); false: only the walls it already touches."),
    },
)

DOMAIN = Section(
    "The simulation box.  Its faces can be walls; particles never leave a walled face.",
    {
        # lower corner [m]
        "min": Field("vec3", REQUIRED, "Lower corner of the domain box.", "m", lo=-1e4, hi=1e4),
        # upper corner [m]
        "max": Field("vec3", REQUIRED, "Upper corner of the domain box.", "m", lo=-1e4, hi=1e4),
        # which faces are walls (a missing face is open: particles may leave through it)
        "walls": Field("choices", list(WALL_FACES), "Faces of the box that are walls; the floor is 'z-'.", choices=WALL_FACES),
        "wall": WALL,
    },
)

VISCOSITY = Section(
    "Herschel-Bulkley viscosity, paper eq. (3)-(6); see docs/physics.md.",
    {
        # yield model, by name (viscosity_herschel_bulkley.YIELD_MODELS)
        "model": Field("choice", "papanastasiou", "Yield model: 'papanastasiou' (regularised, default), 'biviscous' (capped), 'paper' (literal eq. 4: no stress below yield).", choices=("papanastasiou", "biviscous", "paper")),
        # consistency mu [Pa s^n]
        "consistency": _nonneg("Consistency mu of the Herschel-Bulkley law.", 5.0, "Pa s^n", hi=1e9),
        # flow index n (n < 1 shear thinning, n = 1 Bingham/Newtonian)
        "flow_index": Field("float", 0.6, "Flow index n (n < 1 shear thinning, 1 Bingham / Newtonian).", "", lo=0.0, hi=2.0, lo_open=True),
        # yield stress tau_0 [Pa]
        "yield_stress": _nonneg("Yield stress tau_0.", 300.0, "Pa", hi=1e9),
        # Papanastasiou regularisation exponent m [s]
        "regularisation": _pos("Papanastasiou exponent m in tau_0 (1 - exp(-m |gamma|)) / |gamma|.", 100.0, "s", hi=1e9),
        # which velocity gradient the yield law's shear rate is taken from
        "shear_rate": Field("choice", "kernel_average", "Velocity gradient the yield law's shear rate gamma is taken from: 'kernel_average' (default: its Shepard average over the kernel, same phase: particle-scale noise cancels and lowers eta less; a Bingham cube on a frictionless floor slumps about 3x less at 4,096-8,000 particles, and a resting block no longer gives way in a burst, docs/physics.md#yield-check) or 'particle' (each particle's own SPH gradient, the paper's reading). The stress is eta times each particle's own D either way.", choices=("particle", "kernel_average")),
        # kernel-gradient correction of the two-pass operator (Bonet & Lok 1999)
        "gradient_correction": Field("bool", True, "Correct the SPH velocity gradient to be exact for linear flows (Bonet & Lok 1999: grad v M^-1, M = sum_j (x_j - x_i) (x) V_j grad W_ij) and take the stress divergence as its exact adjoint. Without it (false: the paper's operator) the cubic lattice at h = 2 spacings reads every stress (a shear flow's, a yield stress) at 0.90 of the continuum (docs/physics.md#viscous-operator)."),
        # hourglass control of the two-pass operator (its zigzag null mode), strength beta
        "hourglass_control": Field("float", -1.0, "Strength beta of the hourglass control of the two-pass operator: the pair form (Monaghan 2005) applied to the part of each pair's normal relative velocity that the velocity gradient does not explain, so the zigzag from one particle layer to the next is damped (at 0.65 beta of a grid Laplacian on the lattice) while flows the gradient represents feel nothing; best with gradient_correction. 0: none (the paper's operator: sheared snow runs up to 2x too fast, docs/physics.md#viscous-operator). -1: automatic, 1 with integration = 'implicit', 0 with 'explicit' (where it is not yet available).", "", lo=-1.0, hi=100.0),
        # cap of the effective viscosity [Pa s]
        "max_viscosity": _pos("Cap of the effective viscosity eta_eff.", 1e4, "Pa s", hi=1e12),
        # how the viscous force is integrated in time
        "integration": Field("choice", "implicit", "'implicit' (backward Euler, conjugate gradients; large stable steps) or 'explicit' (time step limited by eta_max).", choices=("implicit", "explicit")),
        # factor by which the implicit solve reduces its initial residual
        "tolerance": Field("float", 1e-3, "Factor by which the implicit viscosity solve reduces its initial residual.", "", lo=0.0, hi=1.0, lo_open=True, hi_open=True),
        # iteration cap of the implicit solve (a capped solve is counted in the summary)
        "max_iterations": Field("int", 200, "Iteration cap of the implicit viscosity solve.", "", lo=1, hi=100000),
        # start the implicit solve from the last step's viscous velocity change (same tolerance, 2-3x
        # fewer iterations and a more exact solve; false = start from v*, the pre-0.2 behaviour)
        # fixed-point updates of eta from the new velocity per step (-1: 8 with the implicit pressure, else 0)
        "eta_updates": Field("int", -1, "Implicit viscosity: most updates per step of eta from the solved velocity, each followed by more CG iterations, until the velocity is consistent with its own eta (-1: automatic, 8 with simulation.pressure_solver = 'implicit', whose larger steps need it for the yield stress to act as with small steps, else 0: eta from the start of the step).", "", lo=-1, hi=1000),
        "warm_start": Field("bool", True, "Start the implicit viscosity solve from the previous step's viscous velocity change (the tolerance stays relative to the residual at v*, so the solve is more exact and needs 2-10x fewer iterations; false starts from v*, see docs/performance.md)."),
    },
)

SNOW = Section(
    "The snow material: SPH pressure (Müller 2003) and Herschel-Bulkley viscosity.",
    {
        # rest density rho_0 [kg/m^3]
        "density": Field("float", 400.0, "Rest density rho_0.", "kg/m^3", lo=1.0, hi=2000.0),
        # initial particle spacing s [m]; particle mass m = rho_0 s^3 (calibrated, docs/physics.md)
        "spacing": Field("float", 0.01, "Initial particle spacing s.", "m", lo=1e-5, hi=10.0),
        # SPH support radius h as a multiple of the spacing
        "smoothing_ratio": Field("float", 2.0, "SPH support radius h as a multiple of the spacing.", "", lo=1.2, hi=4.0),
        # pressure stiffness k in p = k (rho - rho_0); sound speed c = sqrt(k)
        "stiffness": _pos("Pressure stiffness k in p = k (rho - rho_0); sound speed c = sqrt(k).", 400.0, "m^2/s^2", hi=1e10),
        # pressure-force variant by name (stages.PRESSURE_FORCES, IMPLICIT_PRESSURE_FORCES)
        "pressure_force": Field("choice", "conservative", "'conservative' (default): -sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad W_poly6, the gradient of the energy the poly6 density defines, walls included, so a closed system does not gain energy (docs/physics.md#energy); Müller's forms with the spiky gradient, as in the paper: 'symmetric' (sum V_j (p_i + p_j) grad W, estimates grad p) or 'mueller2003' (eq. 10 as printed, estimates grad p / 2).", choices=("conservative", "symmetric", "mueller2003")),
        # what to do with negative pressure (rho < rho_0)
        "negative_pressure": Field("choice", "clamp", "'clamp' sets p = max(p, 0) (no tension, default); 'allow' keeps p < 0.", choices=("clamp", "allow")),
        # thermal conductivity coefficient k of eq. (9), acts as a diffusivity [m^2/s]
        "conductivity": _nonneg("Conduction coefficient k of eq. (9) (acts as a diffusivity).", 2e-4, "m^2/s", hi=1e3),
        # sintering coefficient q of eq. (8) [N/m^4]
        "sintering": _nonneg("Sintering coefficient q of eq. (8).", 5e7, "N/m^4", hi=1e15),
        # default temperature of snow regions [°C]
        "temperature": Field("float", -5.0, "Default initial temperature of snow regions.", "°C", lo=-273.15, hi=1e4),
        "viscosity": VISCOSITY,
    },
)

HEAT = Section(
    "Heat conduction, eq. (9), and convection with the air, eq. (10).",
    {
        # switch the heat model on or off
        "enabled": Field("bool", True, "Integrate temperatures (eq. 9 and 10)."),
        # heat kernel radius l as a multiple of the spacing (must not exceed snow.smoothing_ratio)
        "kernel_ratio": Field("float", 2.0, "Heat kernel radius l as a multiple of the spacing (<= snow.smoothing_ratio).", "", lo=1.0, hi=4.0),
        # convection coefficient c of eq. (10); c A o is a rate [1/s]
        "convection": _nonneg("Convection coefficient c of eq. (10); with the particle area A = pi s^2, c A o is a rate.", 3000.0, "1/(m^2 s)", hi=1e12),
        # air temperature T_e [°C] (used when air_temperature_curve is empty)
        "air_temperature": Field("float", 0.0, "Air temperature T_e (constant).", "°C", lo=-273.15, hi=1e4),
        # air temperature over time: [[t0, T0], [t1, T1], ...], piecewise linear, held at the ends
        "air_temperature_curve": Field("curve", [], "Air temperature over time as [[t, T], ...] (s, °C), piecewise linear; overrides air_temperature when given.", "s, °C", lo=-1e6, hi=1e6),
    },
)

SINTERING = Section(
    "Sintering, eq. (8): temperature-dependent attraction of snow to snow and to bodies.",
    {
        # switch the sintering force on or off
        "enabled": Field("bool", True, "Apply the sintering force (eq. 8)."),
        # at or below this temperature snow does not sinter (activity 0) [°C]
        "cold_limit": Field("float", -20.0, "Temperature at or below which the sintering activity is 0.", "°C", lo=-273.15, hi=100.0),
        # from this temperature on the activity is 1 [°C]
        "warm_limit": Field("float", 0.0, "Temperature from which the sintering activity is 1.", "°C", lo=-273.15, hi=100.0),
        # break distance beyond contact, as a fraction of the spacing: b_ij = max(0, min(r - s, (1 + reach) s - r))
        "reach": Field("float", 0.5, "Break distance beyond contact as a fraction of the spacing: b_ij = max(0, min(r_ij - s, (1 + reach) s - r_ij)).", "", lo=0.0, hi=1.0, lo_open=True),
        # implicit contacts: each bond to a body as a spring and dashpot, c_ij = 2 zeta sqrt(k_ij m_ij); 0: the paper's
        "damping_ratio": Field("float", 0.0, "Implicit contacts: a dashpot across each snow-body bond, c_ij = 2 zeta sqrt(k_ij m_ij) with k_ij = |F_ij| / b_ij the neck's secant stiffness and m_ij the pair's mean mass (a fraction of critical, as the contacts' domain.wall.damping_ratio), its force capped at the bond's pull; 0 is the paper's undamped bond, on which a body resting on its bonds keeps swaying (heat-drop sets 0.5; docs/physics.md#bond-damping). The explicit contacts keep the undamped bonds.", "", lo=0.0, hi=10.0),
    },
)

MELTING = Section(
    "Melting, wet snow and refreezing (enthalpy method with pressure melting); off by default. Needs heat.enabled. See docs/physics.md#melting.",
    {
        # switch the enthalpy model on: temperature and liquid fraction from one conserved enthalpy
        "enabled": Field("bool", False, "Carry a specific enthalpy per particle: heat at the melting point melts snow, cooling refreezes it (replaces the temperature update of eq. 9-10). Snow and meltwater then take the volume-fraction density and the energy-conserving pressure on the Wendland C2 kernel (needs snow.pressure_force = 'conservative', docs/physics.md#meltwater)."),
        # latent heat of fusion of ice [J/kg]
        "latent_heat": _pos("Latent heat of fusion L.", 3.34e5, "J/kg", hi=1e8),
        # heat capacity of ice; also the one with which snow.conductivity (a diffusivity) becomes a conductivity rho_0 c_i k
        "ice_heat_capacity": _pos("Specific heat capacity of ice c_i (snow's conductivity is rho_0 c_i snow.conductivity).", 2100.0, "J/(kg K)", hi=1e6),
        # heat capacity of liquid water
        "water_heat_capacity": _pos("Specific heat capacity of water c_w.", 4186.0, "J/(kg K)", hi=1e6),
        # melting point of unloaded ice [°C]
        "melting_point": Field("float", 0.0, "Melting point T_m0 of unloaded ice.", "°C", lo=-100.0, hi=100.0),
        # Clausius-Clapeyron slope of ice, -dT_m/dp = T (v_w - v_i) / L [K/Pa]
        "pressure_coefficient": _nonneg("Pressure-melting slope beta: T_m = T_m0 - beta f_c max(p, 0) (Clausius-Clapeyron for ice: 7.4e-8 K/Pa = 0.074 K/MPa).", 7.4e-8, "K/Pa", hi=1e-3),
        # stress concentration at the grain bonds: the ice of porous snow carries the SPH pressure in its bonds
        "contact_stress_factor": Field("float", 10.0, "f_c: the pressure at the grain bonds as a multiple of the SPH pressure p (1 / (ice volume fraction rho_0/rho_ice ~ 0.44 x bond-to-grain area ~ 0.2) ~ 10).", "", lo=1.0, hi=1e6),
        # wet snow: e-folding liquid fraction of the Herschel-Bulkley strength (yield stress and consistency)
        "softening_fraction": _pos("Wet snow: the dry Herschel-Bulkley viscosity is scaled by s(w) = (e^(-w/w_s) - e^(-1/w_s)) / (1 - e^(-1/w_s)) (1 dry, 0 water); this is w_s.", 0.05, "", hi=10.0),
        # wet snow: liquid fraction at which capillary bonds peak
        "capillary_fraction": Field("float", 0.05, "Wet snow: liquid fraction w_p at which capillary bonds peak: sintering activity x g(w) = (1 + A (w/w_p) e^(1 - w/w_p)) max(0, 1 - w/w_sl).", "", lo=0.0, hi=1.0, lo_open=True),
        # wet snow: height A of the capillary peak, g(w_p) = 1 + A
        "capillary_peak": _nonneg("Wet snow: A, so that bonds at w_p are 1 + A times the dry ones.", 2.0, "", hi=1e3),
        # wet snow: liquid fraction at which bonds vanish (slush)
        "slush_fraction": Field("float", 0.3, "Wet snow: liquid fraction w_sl at which the bonds vanish (slush, the funicular regime).", "", lo=0.0, hi=1.0, lo_open=True),
        # rest density of meltwater; a particle's rest density is 1 / ((1 - w) / rho_snow + w / rho_water)
        "water_density": Field("float", 1000.0, "Rest density rho_w of meltwater; a particle of liquid fraction w has the rest density 1 / ((1 - w) / snow.density + w / rho_w) (docs/physics.md#meltwater).", "kg/m^3", lo=1.0, hi=2e4),
        # viscosity of meltwater (and the viscosity floor of wet snow) [Pa s]
        "water_viscosity": _nonneg("Viscosity mu_w of meltwater (Newtonian), added to wet snow's.", 1e-3, "Pa s", hi=1e6),
        # refrozen ice hardens: dry viscosity x (1 + H r), r = refrozen mass fraction
        "refreeze_hardening": _nonneg("Refrozen snow: the Herschel-Bulkley viscosity (yield stress and consistency) x (1 + H r), r the refrozen mass fraction.", 3.0, "", hi=1e6),
        # refrozen ice bonds more strongly: sintering activity x (1 + B r)
        "refreeze_bonding": _nonneg("Refrozen snow: the sintering activity x (1 + B r).", 3.0, "", hi=1e6),
    },
)

METRICS = Section(
    "Adhesion metrics measured on every frame (docs/output-format.md#adhesion-metrics).",
    {
        # particles within the sintering break distance bond when their velocities differ by less than this [m/s]
        "velocity_tolerance": _pos("Particles in contact move together (are bonded) when their velocities differ by less than this.", 0.1, "m/s", hi=1e4),
    },
)

def _surface_section() -> Section:
    from .export.surface_splashsurf import SurfaceParams

    d = SurfaceParams()
    return Section(
        "Snow surface reconstruction of `snowsim export --surface` and `snowsim render --engine blender` (splashsurf; lengths in multiples of the particle radius r = spacing / 2; `--surface-option KEY=VALUE` overrides).",
        {
            # support of the colour-field kernel is twice this
            "smoothing_length": _pos("SPH smoothing length of the colour field / r.", d.smoothing_length, "", hi=10.0),
            # finer cells: a truer surface, more triangles, more time
            "cube_size": _pos("Marching-cubes cell / r.", d.cube_size, "", hi=10.0),
            # the iso level of the colour field, a fraction of the rest density
            "iso_threshold": Field("float", d.iso_threshold, "Colour-field level of the surface (a fraction of the rest density).", "", lo=0.0, hi=1.0, lo_open=True, hi_open=True),
            # weighted Laplacian smoothing passes of the vertices
            "smoothing_iterations": Field("int", d.smoothing_iterations, "Weighted Laplacian smoothing passes of the vertices.", "", lo=0, hi=1000),
            # drops single flying grains that would render as specks
            "min_triangles": Field("int", d.min_triangles, "Connected components of fewer triangles are removed.", "", lo=0, hi=10**9),
        },
    )


SURFACE = _surface_section()

SCRIPT_PHASE = Section(
    "A phase of prescribed motion: from `start` on (until the next phase) the body moves with these velocities.",
    {
        # time the phase begins [s]
        "start": _nonneg("Simulated time at which the phase begins.", REQUIRED, "s", hi=1e6),
        # linear velocity of the centre of mass [m/s]
        "velocity": Field("vec3", [0.0, 0.0, 0.0], "Velocity of the centre of mass.", "m/s", lo=-1e4, hi=1e4),
        # angular velocity [rad/s]
        "angular_velocity": Field("vec3", [0.0, 0.0, 0.0], "Angular velocity (world frame).", "rad/s", lo=-1e4, hi=1e4),
        # time over which the velocities blend linearly from those the body had at `start` [s]; 0 = at once
        "ramp": _nonneg("Time over which the velocities blend linearly from the body's velocities at `start` to these (0: at once).", 0.0, "s", hi=1e6),
        # from `start` on the body is dynamic again (gravity and the snow move it), from the velocities it had
        "release": Field("bool", False, "Release the body at `start`: from then on (until a later phase) it is dynamic, moved by gravity and the snow from the velocities it had; `velocity`, `angular_velocity` and `ramp` must be left out."),
    },
)

BODY = Section(
    "A rigid body sampled with particles on the snow lattice.",
    {
        # free-text name
        "name": Field("str", None, "Name of the body (used in outputs; each its own). Default: 'body' for bodies[0], 'body_<i>' for bodies[i]."),
        # primitive shape, or a triangle mesh file voxelised at the snow spacing
        "shape": Field("choice", REQUIRED, "Shape of the body: a primitive, or 'mesh' (a closed triangle mesh file voxelised at the snow spacing).", choices=("box", "sphere", "mesh")),
        # mesh file (shape = 'mesh'): OBJ, STL, PLY, GLB/GLTF, OFF; relative to the scene file; 'snowsim:NAME' = shipped with snowsim
        "mesh": Field("str", "", "Mesh file (shape = 'mesh'): .obj, .stl, .ply, .glb, .gltf or .off, closed (watertight); a relative path is relative to the scene file; 'snowsim:shoe.obj' is the shoe shipped with snowsim."),
        # factors applied to the mesh's vertex coordinates (e.g. 0.001 for a file in millimetres)
        "scale": Field("vec3", [1.0, 1.0, 1.0], "Scale factors applied to the mesh's coordinates before voxelising (0.001 for a file in mm).", "", lo=0.0, hi=1e6, lo_open=True),
        # 'solid': every lattice point inside the mesh; 'shell': only the one-particle surface layer
        "fill": Field("choice", "solid", "Voxelisation of a mesh: 'solid' (every lattice point inside) or 'shell' (the one-particle-thick surface layer).", choices=("solid", "shell")),
        # box: full edge lengths [m]
        "size": Field("vec3", [0.1, 0.1, 0.1], "Box edge lengths (shape = 'box').", "m", lo=0.0, hi=1e4),
        # sphere: radius [m]
        "radius": _pos("Sphere radius (shape = 'sphere').", 0.05, "m", hi=1e4),
        # centre of the body's lattice at t = 0 [m] (a mesh: the centre of its scaled bounding box)
        "position": Field("vec3", REQUIRED, "Centre of the body at t = 0 (a mesh: the centre of its scaled bounding box).", "m", lo=-1e4, hi=1e4),
        # rotation at t = 0, XYZ Euler angles [degrees]
        "rotation": Field("vec3", [0.0, 0.0, 0.0], "Rotation at t = 0 as XYZ Euler angles.", "deg", lo=-1e4, hi=1e4),
        # initial velocity [m/s]
        "velocity": Field("vec3", [0.0, 0.0, 0.0], "Initial velocity.", "m/s", lo=-1e4, hi=1e4),
        # initial angular velocity [rad/s]
        "angular_velocity": Field("vec3", [0.0, 0.0, 0.0], "Initial angular velocity (world frame).", "rad/s", lo=-1e4, hi=1e4),
        # 'dynamic' (gravity + snow reactions) or 'scripted' (script phases from t = 0)
        "motion": Field("choice", "dynamic", "'dynamic': moved by gravity and the snow; it follows `script` phases once the first starts. 'scripted': follows `script` from t = 0. Either is dynamic during a phase with `release = true`.", choices=("dynamic", "scripted")),
        # density of the body material [kg/m^3]
        "density": Field("float", 1000.0, "Density of the body.", "kg/m^3", lo=1.0, hi=1e5),
        # initial temperature [°C]
        "temperature": Field("float", 20.0, "Initial temperature.", "°C", lo=-273.15, hi=1e4),
        # conduction coefficient k of eq. (9) [m^2/s]
        "conductivity": _nonneg("Conduction coefficient k of eq. (9).", 1e-3, "m^2/s", hi=1e3),
        # specific heat capacity [J/(kg K)] (the enthalpy model, melting.enabled)
        "heat_capacity": _pos("Specific heat capacity of the body (used with melting.enabled: the heat a body gives the snow).", 500.0, "J/(kg K)", hi=1e6),
        # Coulomb friction mu_f of the snow contact, eq. (7)
        "friction": _nonneg("Coulomb friction coefficient mu_f of the snow-body contact.", 0.5, "", hi=10.0),
        # sintering coefficient q of eq. (8) for snow on this body [N/m^4]
        "sintering": _nonneg("Sintering coefficient q of eq. (8) of the body's surface.", 5e7, "N/m^4", hi=1e15),
        "script": TableArray("Phases of prescribed motion ([[bodies.script]]), in increasing start time.", SCRIPT_PHASE),
    },
)

REGION = Section(
    "A region filled with snow particles on a cubic lattice at the snow spacing.",
    {
        # shape of the region
        # 'box': the whole box; 'heightfield': the part of the box below a surface z_s(x, y)
        "shape": Field("choice", REQUIRED, "Shape of the region: 'box', or 'heightfield' (the part of the box below a surface z_s(x, y)).", choices=("box", "heightfield")),
        # lower corner of a box [m]
        "min": Field("vec3", REQUIRED, "Lower corner of the box.", "m", lo=-1e4, hi=1e4),
        # upper corner of a box [m] (a height field's highest possible surface)
        "max": Field("vec3", REQUIRED, "Upper corner of the box (for a height field, the highest surface).", "m", lo=-1e4, hi=1e4),
        # height field from a file: .npy array f[ix, iy] or a grey image, fractions in [0, 1] of the box height
        "height_map": Field("str", "", "Height field from a file (shape = 'heightfield'): a .npy array f[ix, iy] or a grey image (top row = max y), values in [0, 1] as fractions of the box height; relative to the scene file. Empty: seeded noise."),
        # noise surface: z_s = max_z - roughness (max_z - min_z) n(x, y), n in [0, 1]
        "roughness": Field("float", 0.3, "Depth of the noise surface as a fraction of the box height: z_s = max_z - roughness (max_z - min_z) n(x, y).", "", lo=0.0, hi=1.0),
        # feature size of the noise surface [m]
        "wavelength": _pos("Feature size of the noise surface (its coarsest octave).", 0.08, "m", hi=1e4),
        # seed of the noise surface
        "seed": Field("int", 0, "Seed of the noise surface.", lo=0, hi=2**32 - 1),
        # initial velocity of the particles [m/s]
        "velocity": Field("vec3", [0.0, 0.0, 0.0], "Initial velocity of the region's particles.", "m/s", lo=-1e4, hi=1e4),
        # random displacement of each particle, as a fraction of the spacing
        "jitter": Field("float", 0.0, "Random displacement of each particle as a fraction of the spacing.", "", lo=0.0, hi=0.5),
        # initial temperature [°C]; default: snow.temperature
        "temperature": Field("float", None, "Initial temperature (default: snow.temperature).", "°C", lo=-273.15, hi=1e4),
        # initial liquid water fraction (melting.enabled): 0 dry snow, 1 water; the lattice is packed to the mixture's rest density
        # initial refrozen fraction (melting.enabled): ice that was meltwater, a melt-freeze crust
        "refrozen_fraction": Field("float", 0.0, "Initial refrozen (mass) fraction r (needs melting.enabled): snow that melted and refroze, a melt-freeze crust, (1 + melting.refreeze_hardening r) times as strong; at most 1 - liquid_fraction.", "", lo=0.0, hi=1.0),
        # held in place: frozen ground, a rough no-slip wall (density, stress, heat and sintering as snow)
        "fixed": Field("bool", False, "Hold the region's particles in place for the whole run: frozen ground or a rough, no-slip wall. They are snow in every other respect (density, pressure, stress, heat, sintering), so the snow next to them sticks and shears against them. Needs simulation.pressure_solver = 'explicit' and velocity = [0, 0, 0] (docs/physics.md#fixed-regions).", ""),
        "liquid_fraction": Field("float", 0.0, "Initial liquid (mass) fraction w (needs melting.enabled): 0 dry snow, in (0, 1) wet snow at the melting point, 1 water. The region's lattice spacing is snow.spacing (rho_snow / rho0(w))^(1/3), so it starts at its rest density.", "", lo=0.0, hi=1.0),
    },
)

SCENE = Section(
    "A snowsim scene.",
    {
        # free-text name of the scene
        "name": Field("str", "unnamed", "Name of the scene."),
        # free-text description
        "description": Field("str", "", "Description of the scene."),
        "simulation": SIMULATION,
        "domain": DOMAIN,
        "snow": SNOW,
        "heat": HEAT,
        "sintering": SINTERING,
        "melting": MELTING,
        "metrics": METRICS,
        "surface": SURFACE,
        "regions": TableArray("Regions filled with snow ([[regions]] tables).", REGION, min_items=1),
        "bodies": TableArray("Rigid bodies ([[bodies]] tables).", BODY),
    },
)


# --------------------------------------------------------------------------
# Derived views
# --------------------------------------------------------------------------

def defaults(section: Section = SCENE) -> dict:
    """The default values of a section (required keys left out)."""
    out = {}
    for key, f in section.fields.items():
        if isinstance(f, Section):
            out[key] = defaults(f)
        elif isinstance(f, Field) and f.default is not REQUIRED and f.default is not None:
            out[key] = _copy(f.default)
    return out


def _copy(v):
    return list(v) if isinstance(v, list) else v


def _json_field(f: Field) -> dict:
    d: dict[str, Any] = {"description": f.doc + (f" [{f.unit}]" if f.unit else "")}
    num = {}
    if f.lo is not None:
        num["exclusiveMinimum" if f.lo_open else "minimum"] = f.lo
    if f.hi is not None:
        num["exclusiveMaximum" if f.hi_open else "maximum"] = f.hi
    if f.kind == "float":
        d.update(type="number", **num)
    elif f.kind == "int":
        d.update(type="integer", **num)
    elif f.kind == "bool":
        d["type"] = "boolean"
    elif f.kind == "str":
        d["type"] = "string"
    elif f.kind == "vec3":
        d.update(type="array", minItems=3, maxItems=3, items={"type": "number", **num})
    elif f.kind == "choice":
        d.update(type="string", enum=list(f.choices))
    elif f.kind == "choices":
        d.update(type="array", uniqueItems=True, items={"type": "string", "enum": list(f.choices)})
    elif f.kind == "curve":
        d.update(type="array", items={"type": "array", "minItems": 2, "maxItems": 2, "items": {"type": "number", **num}})
    else:  # pragma: no cover - programming error
        raise ValueError(f.kind)
    if f.default is not REQUIRED and f.default is not None:
        d["default"] = _copy(f.default)
    return d


def _json_section(s: Section) -> dict:
    props, required = {}, []
    for key, f in s.fields.items():
        if isinstance(f, Section):
            props[key] = _json_section(f)
        elif isinstance(f, TableArray):
            props[key] = {
                "description": f.doc,
                "type": "array",
                "minItems": f.min_items,
                "items": _json_section(f.item),
            }
            if f.min_items:
                required.append(key)
        else:
            props[key] = _json_field(f)
            if f.default is REQUIRED:
                required.append(key)
    out = {"type": "object", "description": s.doc, "properties": props, "additionalProperties": False}
    if required:
        out["required"] = required
    return out


def json_schema() -> dict:
    """The JSON schema (draft 2020-12) of a scene file, generated from this table."""
    out = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "snowsim scene"}
    out.update(_json_section(SCENE))
    return out


def markdown_reference() -> str:
    """The reference table of every key (used for docs/scene-format.md)."""
    lines = []

    def walk(s: Section, prefix: str):
        rows = []
        subs = []
        for key, f in s.fields.items():
            if isinstance(f, Section):
                subs.append((prefix + key, f))
            elif isinstance(f, TableArray):
                subs.append((prefix + key + "[]", f.item))
            else:
                default = ("required" if f.default is REQUIRED else "derived" if f.default is None
                           else f"`{_fmt_default(f.default)}`")
                rows.append(f"| `{key}` | {f.kind} | {f.unit or '-'} | {default} | {f.range_text()} | {f.doc} |")
        if rows:
            title = prefix.rstrip(".") or "(top level)"
            lines.append(f"### `{title}`\n\n{s.doc}\n")
            lines.append("| key | type | unit | default | allowed | meaning |")
            lines.append("|---|---|---|---|---|---|")
            lines.extend(rows)
            lines.append("")
        for name, sub in subs:
            walk(sub, name + ".")

    walk(SCENE, "")
    return "\n".join(lines)


def _fmt_default(v):
    if isinstance(v, float) and math.isfinite(v):
        return _num(v)
    return repr(v) if isinstance(v, str) else str(v)
