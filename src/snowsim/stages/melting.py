"""Melting, wet snow and refreezing: the enthalpy stages and the wet variants of two laws.

With ``melting.enabled`` the heat family's two stages are replaced --
``EnthalpyRate`` (conduction and convection as an enthalpy rate) for
``HeatRate`` and ``PhaseChange`` (enthalpy -> temperature, liquid fraction,
refrozen fraction, phase) for ``TemperatureUpdate`` -- and the yield law and
the sintering activity read the liquid and refrozen fractions
(``WetYieldLaw``, ``WetSintering``).  No other stage changes.  Kernels and
equations: ``physics.phase_change_enthalpy``; relations and their sources:
docs/physics.md#melting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics import OBJECT, WATER
from ..physics import density_multiphase as mdp
from ..physics import phase_change_enthalpy as pce
from ..physics import sph_kernels_wendland1995 as wk
from ..physics import viscosity_herschel_bulkley as hb
from ..physics.heat_conduction_convection import air_temperature
from ..physics.walls_bell2005 import wall_coefs_wendland
from ..state import FieldSpec
from .base import Stage, StepData
from .heat import HeatParams, HeatRate
from .multiphase import MULTIPHASE_FIELDS
from .sintering import Sintering, SinteringParams
from .sph import SPHParams
from .viscosity import ViscosityParams, YieldLaw


@dataclass(frozen=True)
class MeltingParams:
    """The enthalpy model, wet snow and refreezing (static).

    latent: L [J/kg]; c_ice, c_water: heat capacities [J/(kg K)]; t_m0: melting point of unloaded
    ice [°C]; slope: beta f_c, the drop of the melting point per pascal of SPH pressure [K/Pa];
    w_soft: e-folding liquid fraction of the wet strength; w_peak, peak, w_slush: the capillary
    bonding g(w); mu_water: meltwater viscosity [Pa s]; hardening, bonding: the factors
    (1 + H r), (1 + B r) of refrozen snow; rho_snow, rho_water: the rest densities of dry snow
    and of meltwater [kg/m^3] (``physics.density_multiphase``); radius: the contact radius s/2 of
    dry snow [m]; kernel_coef: the Wendland factor of the volume-fraction density [1/m^3],
    normalised so that a snow lattice sums to rho_snow; wall_plane, wall_edge: the walls' ghost
    density for it (``walls_bell2005.wall_coefs_wendland``); exposure_flat, exposure_lone: the
    kernel-fill deficits of a flat surface and of a lone particle with it; alpha_max: the largest
    thermal diffusivity of any pair, lam_max / min(rho c) [m^2/s] (the time-step limit).
    """

    latent: float
    c_ice: float
    c_water: float
    t_m0: float
    slope: float
    w_soft: float
    w_peak: float
    peak: float
    w_slush: float
    mu_water: float
    hardening: float
    bonding: float
    rho_snow: float
    rho_water: float
    radius: float
    kernel_coef: float
    wall_plane: float
    wall_edge: float
    exposure_flat: float
    exposure_lone: float
    alpha_max: float

    @classmethod
    def from_config(cls, c: dict, initial: dict, sph: SPHParams) -> MeltingParams:
        m = c["melting"]
        lam, vol_c = thermal_properties(c, initial)
        bulk = wk.lattice_sum(sph.spacing, sph.h)
        plane, edge = wall_coefs_wendland(sph.rho0, sph.spacing, sph.h)
        return cls(latent=m["latent_heat"], c_ice=m["ice_heat_capacity"], c_water=m["water_heat_capacity"],
                   t_m0=m["melting_point"], slope=m["pressure_coefficient"] * m["contact_stress_factor"],
                   w_soft=m["softening_fraction"], w_peak=m["capillary_fraction"], peak=m["capillary_peak"],
                   w_slush=m["slush_fraction"], mu_water=m["water_viscosity"], hardening=m["refreeze_hardening"],
                   bonding=m["refreeze_bonding"], rho_snow=c["snow"]["density"], rho_water=m["water_density"],
                   radius=0.5 * c["snow"]["spacing"],
                   kernel_coef=wk.wendland_coef(sph.h) * sph.rho0 / (sph.mass * bulk), wall_plane=plane,
                   wall_edge=edge, exposure_flat=1.0 - wk.lattice_sum(sph.spacing, sph.h, 1) / bulk,
                   exposure_lone=1.0 - wk.wendland_coef(sph.h) / bulk,
                   alpha_max=float(lam.max(initial=0.0) / vol_c.min()) if len(lam) else 0.0)


def thermal_properties(c: dict, initial: dict) -> tuple[np.ndarray, np.ndarray]:
    """(lam [W/(m K)], rho c [J/(m^3 K)]) per particle: snow rho_0 c_i k, bodies rho_b c_b k_b."""
    m = c["melting"]
    body = initial["body"]
    rho_c = np.full(len(body), c["snow"]["density"] * m["ice_heat_capacity"])
    for b, spec in enumerate(c["bodies"]):
        rho_c[body == b] = spec["density"] * spec["heat_capacity"]
    return rho_c * initial["k_cond"], rho_c


def initial_fields(c: dict, initial: dict, spacing: float) -> dict:
    """The enthalpy model's initial per-particle values: lam, m_th, c_p, w, refrozen, h (at p = 0),
    and the rest density and snow-equivalent mass of the multiphase density (rho0, m_hat)."""
    m = c["melting"]
    body = initial["body"]
    n = len(body)
    lam, _ = thermal_properties(c, initial)
    m_th = np.asarray(initial["m"], dtype=np.float64).copy()
    c_p = np.full(n, m["ice_heat_capacity"])
    for b, spec in enumerate(c["bodies"]):
        m_th[body == b] = spec["density"] * spacing**3
        c_p[body == b] = spec["heat_capacity"]
    w = np.asarray(initial["w"], dtype=np.float64)
    h = np.zeros(n)
    pce.initial_enthalpy(np.asarray(initial["T"], dtype=np.float64), w, initial["phase"], c_p, m["melting_point"],
                         m["ice_heat_capacity"], m["water_heat_capacity"], m["latent_heat"], h)
    rho0, m_hat, radius = np.zeros(n), np.zeros(n), np.zeros(n)
    mdp.rest_density(w, initial["phase"], c["snow"]["density"], m["water_density"], np.asarray(initial["m"], float),
                     0.5 * spacing, rho0, m_hat, radius)
    phase = np.where(initial["phase"] == OBJECT, OBJECT,
                     np.where(w >= pce.WATER_FRACTION, WATER, initial["phase"])).astype(np.int8)
    return {"lam": lam, "m_th": m_th, "c_p": c_p, "w": w, "refrozen": np.asarray(initial["refrozen"], float), "h": h,
            "t_melt": np.full(n, m["melting_point"]), "rho0": rho0, "m_hat": m_hat, "phase": phase,
            "radius": radius}


ENTHALPY_FIELDS = (
    FieldSpec("h", 0, "float64", "J/kg", "specific enthalpy (snow: relative to ice at 0 °C unloaded; objects: c_b T); "
              "float64: melting moves it by a few J/kg per step against L = 3.3e5", True),
    FieldSpec("w", 0, "real", "", "liquid water (mass) fraction", True),
    FieldSpec("refrozen", 0, "real", "", "refrozen (mass) fraction: ice that was meltwater", True),
    FieldSpec("lam", 0, "real", "W/(m K)", "thermal conductivity", True),
    FieldSpec("m_th", 0, "real", "kg", "thermal mass (snow: the particle mass; body: rho_b s^3)", True),
    FieldSpec("c_p", 0, "real", "J/(kg K)", "heat capacity of the convection rate (snow: c_i; body: c_b)", True),
)


class EnthalpyRate(HeatRate):
    """dhdt = conduction (heat flux form of eq. 9) + convection (eq. 10) [W/kg]; replaces heat_rate."""

    name = "enthalpy_rate"
    fields = (
        *ENTHALPY_FIELDS, *MULTIPHASE_FIELDS,
        FieldSpec("dhdt", 0, "float64", "W/kg", "enthalpy rate of the step", False),
        FieldSpec("exposure", 0, "real", "", "fraction of the particle open to the air", False),
    )

    def __init__(self, sph: SPHParams, params: HeatParams, melting: MeltingParams):
        super().__init__(sph, params)
        self.melt = melting

    def apply(self, state, step: StepData):
        p = self.p
        t_air = air_temperature(p.air_temperature_curve, p.air_temperature, state.time)
        mp = self.melt  # the exposure reads the volume-fraction density: its kernel's calibration
        pce.enthalpy_rate(state.x, state.m, state.rho, state.rho_hat, state.T, state.lam, state.m_th, state.c_p,
                          step.nbr_start, step.nbr, p.radius, p.lap_coef, self.sph.rho0, mp.exposure_flat,
                          mp.exposure_lone, p.convection_rate, t_air, state.exposure, state.dhdt)

    def limits(self, state, step):
        rate = self.melt.alpha_max / (self.p.radius**2) * 20.0 + self.p.convection_rate
        return (("heat", 0.5 / rate if rate > 0 else math.inf),)


class PhaseChange(Stage):
    """h += dt dh/dt; T, w, refrozen, the melting point and the phase from h and the pressure, and
    the rest density of the new mixture; replaces temperature."""

    name = "phase_change"
    fields = (*ENTHALPY_FIELDS, *MULTIPHASE_FIELDS,
              FieldSpec("t_melt", 0, "real", "°C", "melting point at the particle's pressure", True))

    def __init__(self, params: MeltingParams):
        self.p = params

    def apply(self, state, step: StepData):
        p = self.p
        pce.phase_change(state.h, state.dhdt, step.dt, state.p, state.phase, state.c_p, p.t_m0, p.slope, p.c_ice,
                         p.c_water, p.latent, state.T, state.w, state.refrozen, state.t_melt)
        mdp.rest_density(state.w, state.phase, p.rho_snow, p.rho_water, state.m, p.radius, state.rho0, state.m_hat,
                         state.radius)


class WetYieldLaw(YieldLaw):
    """eta = mu_w + s(w) (1 + H r) eta_dry(gamma), capped (``pce.eta_wet``): wet snow weakens towards
    water, refrozen snow hardens."""

    def __init__(self, params: ViscosityParams, has_bodies: bool, h: float, melting: MeltingParams):
        super().__init__(params, has_bodies, h)
        self.melt = melting
        self._sigma = None
        self._m_reg = params.regularisation if params.law is hb.eta_papanastasiou else math.inf

    def bind(self, state, step: StepData):
        super().bind(state, step)
        if self._sigma is None or self._sigma.shape[0] != state.n:
            self._sigma = np.zeros(state.n, dtype=state.w.dtype)
        pce.wet_strength(state.w, state.refrozen, state.phase, self.melt.w_soft, self.melt.hardening, self._sigma)

    def _eta(self, gradv, phase, eta):
        p = self.p
        pce.eta_wet(gradv, p.mu, p.flow_index, p.yield_stress, self._m_reg, p.eta_max, self.melt.mu_water,
                    self._sigma, phase, eta)


class WetSintering(Sintering):
    """Sintering with the activity theta(T) g(w) (1 + B r) (``pce.wet_sintering_activity``)."""

    fields = (*Sintering.fields, *ENTHALPY_FIELDS)

    def __init__(self, sph: SPHParams, params: SinteringParams, melting: MeltingParams, bonds=None):
        super().__init__(sph, params, bonds)
        self.melt = melting

    def activity(self, state):
        p, mp = self.p, self.melt
        pce.wet_sintering_activity(state.T, state.w, state.refrozen, p.cold_limit, p.warm_limit, mp.w_peak, mp.peak,
                                   mp.w_slush, mp.bonding, state.theta)

