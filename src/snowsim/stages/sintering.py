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
    the contact distance s [m]; reach: the break distance (1 + sintering.reach) s [m]; damping:
    the bonds to bodies' damping ratio zeta (implicit contacts only).
    """

    cold_limit: float
    warm_limit: float
    contact: float
    reach: float
    damping: float

    @classmethod
    def from_config(cls, c: dict, sph: SPHParams) -> SinteringParams:
        si = c["sintering"]
        return cls(cold_limit=si["cold_limit"], warm_limit=si["warm_limit"], contact=sph.spacing,
                   reach=(1.0 + si["reach"]) * sph.spacing, damping=si["damping_ratio"])


class Sintering(Stage):
    """acc += the sintering acceleration of every snow-snow and snow-object pair within reach.

    bonds (the implicit contacts' buffers, ``ImplicitContactBuffers``; None: explicit): the pairs
    with an object particle go to the contacts' acceleration buffer instead, and their stiffness
    to the contacts' step (``sintering_takahashi``, "Bonds to bodies"); ``BondReaction`` puts the
    implicit part on the bodies."""

    name = "sintering"
    fields = (
        FieldSpec("q_sint", 0, "real", "N/m^4", "sintering coefficient of the particle's material", True),
        FieldSpec("theta", 0, "real", "", "sintering activity theta(T) of the step", False),
    )

    def __init__(self, sph: SPHParams, params: SinteringParams, bonds=None):
        self.sph, self.p, self.bonds = sph, params, bonds

    def activity(self, state):
        """theta of every particle (``stages.melting.WetSintering`` adds the liquid and refrozen fractions)."""
        sint.sintering_activity(state.T, self.p.cold_limit, self.p.warm_limit, state.theta)

    def apply(self, state, step: StepData):
        p, sph = self.p, self.sph
        self.activity(state)
        b = self.bonds
        h2 = sph.h * sph.h
        sint.sintering_acceleration(state.x, state.m, state.rho, state.theta, state.q_sint, state.body, step.nbr_start,
                                    step.nbr, h2, sph.poly6_coef, p.contact, p.reach, state.acc,
                                    None if b is None else b.acc_c)
        if b is not None:
            sint.bond_linearisation(state.x, state.v, state.m, state.rho, state.theta, state.q_sint, state.body,
                                    step.nbr_start, step.nbr, h2, sph.poly6_coef, p.contact, p.reach, p.damping,
                                    b.kmat, b.kw, b.cmat, b.cw)


class BondReaction(Stage):
    """With bonds to bodies taken implicitly (``Sintering`` with bonds): their implicit part,
    opposite, on the object particles (step.object_force) and its damping (step.object_damping),
    at the snow's end-of-step velocity; after ``ImplicitContactReaction``, which sets both."""

    name = "bond_reaction"

    def __init__(self, sph: SPHParams, params: SinteringParams, buffers):
        self.sph, self.p, self.b = sph, params, buffers

    def apply(self, state, step: StepData):
        p, sph, b = self.p, self.sph, self.b
        sint.bond_reaction(state.x, b.v0, state.v, state.m, state.rho, state.theta, state.q_sint, state.body,
                           step.nbr_start, step.nbr, sph.h * sph.h, sph.poly6_coef, p.contact, p.reach, p.damping,
                           step.dt, step.object_force, b.damp)
