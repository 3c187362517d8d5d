"""The sintering stage (paper eq. 8): warm snow bonds to snow and to bodies.

See ``physics.sintering_takahashi`` for the force law and its reading of the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..physics import sintering_takahashi as sint
from ..state import FieldSpec
from .base import Stage, StepData
from .sph import SPHParams


@dataclass(frozen=True)
class SinteringParams:
    """Sintering (static).

    cold_limit, warm_limit [°C]: the activity theta(T) rises from 0 to 1 between them; contact:
    the contact distance s [m]; reach: the break distance (1 + sintering.reach) s [m].
    """

    cold_limit: float
    warm_limit: float
    contact: float
    reach: float

    @classmethod
    def from_config(cls, c: dict, sph: SPHParams) -> SinteringParams:
        si = c["sintering"]
        return cls(cold_limit=si["cold_limit"], warm_limit=si["warm_limit"], contact=sph.spacing,
                   reach=(1.0 + si["reach"]) * sph.spacing)


class Sintering(Stage):
    """acc += the sintering acceleration of every snow-snow and snow-object pair within reach."""

    name = "sintering"
    fields = (
        FieldSpec("q_sint", 0, "real", "N/m^4", "sintering coefficient of the particle's material", True),
        FieldSpec("theta", 0, "real", "", "sintering activity theta(T) of the step", False),
    )

    def __init__(self, sph: SPHParams, params: SinteringParams):
        self.sph, self.p = sph, params

    def activity(self, state):
        """theta of every particle (``stages.melting.WetSintering`` adds the liquid and refrozen fractions)."""
        sint.sintering_activity(state.T, self.p.cold_limit, self.p.warm_limit, state.theta)

    def apply(self, state, step: StepData):
        p, sph = self.p, self.sph
        self.activity(state)
        sint.sintering_acceleration(state.x, state.m, state.rho, state.theta, state.q_sint, state.body, step.nbr_start,
                                    step.nbr, sph.h * sph.h, sph.poly6_coef, p.contact, p.reach, state.acc)
