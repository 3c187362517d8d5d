"""Heat stages: conduction between all particles (eq. 9), convection with the air (eq. 10).

``HeatRate`` evaluates dT/dt at the start of the step (and each particle's
exposure to the air); ``TemperatureUpdate`` integrates T explicitly after the
drift.  The explicit diffusion bounds the step (``heat`` limit).  See
``physics.heat_conduction_convection``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics import heat_conduction_convection as hc
from ..physics import sph_kernels_mueller2003 as kern
from ..state import FieldSpec
from .base import Stage, StepData
from .sph import SPHParams


@dataclass(frozen=True)
class HeatParams:
    """Conduction and convection (static).

    radius: l, support of the conduction kernel, heat.kernel_ratio * s [m]; lap_coef: its
    Laplacian factor [1/m^6]; convection_rate: c A with A = pi s^2 [1/s]; air_temperature [°C]
    and air_temperature_curve ([t, T] pairs; empty: the constant); exposure_flat, exposure_lone:
    kernel-fill deficits of a flat surface and of a lone particle (``hc.exposure_calibration``);
    k_cond_max: the largest conduction coefficient of any particle [m^2/s] (the time-step limit).
    """

    radius: float
    lap_coef: float
    convection_rate: float
    air_temperature: float
    air_temperature_curve: tuple
    exposure_flat: float
    exposure_lone: float
    k_cond_max: float

    @classmethod
    def from_config(cls, c: dict, sph: SPHParams, k_cond: np.ndarray) -> HeatParams:
        heat = c["heat"]
        l = heat["kernel_ratio"] * sph.spacing  # noqa: E741 (the paper's name)
        f_flat, f_lone = hc.exposure_calibration(sph.spacing, sph.h, sph.mass, sph.rho0)
        return cls(radius=l, lap_coef=kern.visc_lap_coef(l), convection_rate=heat["convection"] * math.pi
                   * sph.spacing * sph.spacing, air_temperature=heat["air_temperature"],
                   air_temperature_curve=tuple(tuple(p) for p in heat["air_temperature_curve"]),
                   exposure_flat=f_flat, exposure_lone=f_lone, k_cond_max=float(max(k_cond.max(initial=0.0), 0.0)))


class HeatRate(Stage):
    """dTdt = conduction + convection with the air at this time; exposure = fraction open to the air."""

    name = "heat_rate"
    fields = (
        FieldSpec("k_cond", 0, "real", "m^2/s", "conduction coefficient", True),
        FieldSpec("dTdt", 0, "real", "K/s", "temperature rate of the step", False),
        FieldSpec("exposure", 0, "real", "", "fraction of the particle open to the air", False),
    )

    def __init__(self, sph: SPHParams, params: HeatParams):
        self.sph, self.p = sph, params

    def apply(self, state, step: StepData):
        p = self.p
        t_air = hc.air_temperature(p.air_temperature_curve, p.air_temperature, state.time)
        hc.heat_rate(state.x, state.m, state.rho, state.T, state.k_cond, step.nbr_start, step.nbr, p.radius,
                     p.lap_coef, self.sph.rho0, p.exposure_flat, p.exposure_lone, p.convection_rate, t_air,
                     state.exposure, state.dTdt)

    def limits(self, state, step):
        rate = self.p.k_cond_max / (self.p.radius**2) * 20.0 + self.p.convection_rate
        return (("heat", 0.5 / rate if rate > 0 else math.inf),)


class TemperatureUpdate(Stage):
    """T += dt dT/dt (explicit Euler)."""

    name = "temperature"

    def apply(self, state, step: StepData):
        hc.integrate_temperature(state.T, state.dTdt, step.dt)
