"""Bell-2005 contact stages: walls and snow-object pairs, explicit or linearly implicit.

Explicit (``simulation.contact_solver = "explicit"``): ``ExplicitContacts`` adds
the wall and pair forces to ``acc`` (the force on object particles to
``step.object_force``) and bounds the step by the spring's period,
``dt <= contact_factor sqrt(m / k_r)``.  Implicit: ``ImplicitContactForces``
evaluates the same forces at the start of the step into a buffer of its own
(the force limit does not see them), ``ImplicitContactSolve`` takes each snow
particle's backward-Euler contact step after the kick and hands its 3x3
linearisation to the pressure and viscosity solves (``step.contacts``), and
``ImplicitContactReaction`` puts the reaction on the object particles and adds
the contact accelerations to ``acc``.  See ``physics.contact_implicit_bell2005``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics.contact_implicit_bell2005 import implicit_contact_reaction, implicit_contact_velocity
from ..physics.coupling_bell2005 import coupling_forces
from ..physics.integrator_symplectic_euler import add_into
from ..physics.walls_bell2005 import wall_contact_acceleration
from ..state import FieldSpec
from .base import ContactLinearisation, Stage, StepData
from .sph import SPHParams

FRICTION = FieldSpec("friction", 0, "real", "", "contact friction coefficient (0 for snow: a pair takes the larger)",
                     True)
RADIUS = FieldSpec("radius", 0, "float64", "m", "contact radius: s/2 (meltwater packs closer, "
                   "stages.multiphase)", True)


@dataclass(frozen=True)
class ContactParams:
    """Bell-2005 contact law of walls and snow-object pairs (static).

    radius: contact radius s/2 of dry snow and objects [m] (each particle's: the ``radius`` field);
    k_r: spring stiffness domain.wall.stiffness * s [N/m]; zeta, zeta_t: normal and tangential
    damping ratios; wall_friction: Coulomb coefficient of the walls (a pair takes the larger of its
    particles' ``friction``); contact_factor: explicit step bound as a fraction of sqrt(m / k_r);
    approach_factor: the approach limit's fraction of a pair's contact distance (0: no limit);
    predictive: the implicit contacts also take the walls a particle reaches within the step
    (``contact_implicit_bell2005.implicit_contact_velocity``).
    """

    radius: float
    k_r: float
    zeta: float
    zeta_t: float
    wall_friction: float
    contact_factor: float
    approach_factor: float
    predictive: bool = True

    @classmethod
    def from_config(cls, c: dict, sph: SPHParams) -> ContactParams:
        wall = c["domain"]["wall"]
        return cls(radius=sph.radius, k_r=wall["stiffness"] * sph.spacing, zeta=wall["damping_ratio"],
                   zeta_t=wall["tangential_damping_ratio"], wall_friction=wall["friction"],
                   contact_factor=c["simulation"]["contact_factor"],
                   approach_factor=c["simulation"]["approach_factor"], predictive=bool(wall["predictive"]))


class ImplicitContactBuffers:
    """What the stages of the implicit contacts share: the explicit contact accelerations at the
    start of the step (acc_c [m/s^2], (n, 3)), the start-of-step velocities (v0 [m/s], (n, 3)),
    the object particles' contact damping (damp [N s/m], (n, 6)) and, with bonds to bodies
    (``stages.sintering``), the bonds' stiffness kmat [N/m], (n, 6), pull kw [N/s], (n, 3), damping
    cmat [N s/m], (n, 6), and its start-of-step force cw [N], (n, 3)
    (``sintering_takahashi.bond_linearisation``; None without)."""

    kmat = kw = cmat = cw = None

    def allocate(self, n, real, bonds=False):
        self.acc_c = np.zeros((n, 3), dtype=real)
        self.v0 = np.zeros((n, 3), dtype=real)
        self.damp = np.zeros((n, 6), dtype=real)
        if bonds:
            self.kmat = np.zeros((n, 6), dtype=real)
            self.kw = np.zeros((n, 3), dtype=real)
            self.cmat = np.zeros((n, 6), dtype=real)
            self.cw = np.zeros((n, 3), dtype=real)


class ContactStart(Stage):
    """Implicit contacts: zero their acceleration buffer and keep the start-of-step velocities
    (before every stage that adds to the buffer: the sintering's bonds to bodies, the contacts)."""

    name = "contact_start"

    def __init__(self, buffers: ImplicitContactBuffers, bonds: bool = False):
        self.b, self.bonds = buffers, bonds

    def allocate(self, n, real):
        self.b.allocate(n, real, self.bonds)

    def apply(self, state, step: StepData):
        self.b.acc_c[:] = 0.0
        self.b.v0[:] = state.v


def _acc_target(buffers, state):
    """Where contact accelerations go: the state's acc (explicit contacts) or the implicit buffer.
    (A function of the stage's buffers, not a closure kept on the stage: ``copy.deepcopy`` of a
    Simulation copies attributes but not what a lambda closes over, and a copied simulation wrote
    its contact forces into the original's buffer.)"""
    return state.acc if buffers is None else buffers.acc_c


class WallContacts(Stage):
    """Wall contact accelerations (``walls_bell2005``) added to ``acc`` (explicit contacts, whose
    step is then bound by the spring, ``dt <= contact_factor sqrt(m / k_r)``) or to the implicit
    contacts' buffer."""

    name = "wall_contacts"
    fields = (RADIUS,)

    def __init__(self, sph: SPHParams, contact: ContactParams, buffers: ImplicitContactBuffers | None = None):
        self.sph, self.c, self.b = sph, contact, buffers

    def apply(self, state, step: StepData):
        sph, c = self.sph, self.c
        wall_contact_acceleration(state.x, state.v, state.m, sph.lo, sph.hi, sph.walled, state.radius, c.k_r, c.zeta,
                                  c.wall_friction, c.zeta_t, _acc_target(self.b, state))

    def limits(self, state, step):
        if self.b is not None:
            return ()
        return (("contact", self.c.contact_factor * math.sqrt(self.sph.mass / self.c.k_r)),)


class PairContacts(Stage):
    """Snow-object contact forces (``coupling_bell2005``): snow rows into ``acc`` or the implicit
    contacts' buffer, the force on object particles into step.object_force.  Limit: the approach
    of snow-object pairs (``approach``)."""

    name = "pair_contacts"
    fields = (FRICTION, RADIUS)

    def __init__(self, sph: SPHParams, contact: ContactParams, buffers: ImplicitContactBuffers | None = None):
        self.sph, self.c, self.b = sph, contact, buffers

    def allocate(self, n, real):
        self._force_obj = np.zeros((n, 3), dtype=real)
        self._t_approach = np.zeros(n)

    def apply(self, state, step: StepData):
        c = self.c
        f = c.approach_factor
        coupling_forces(state.x, state.v, state.m, state.phase, state.friction, step.nbr_start, step.nbr, state.radius,
                        c.k_r, c.zeta, c.zeta_t, _acc_target(self.b, state), self._force_obj, f,
                        self._t_approach if f > 0.0 else None)
        step.object_force = self._force_obj

    def limits(self, state, step):
        """The approach limit (``coupling_bell2005.coupling_forces``' t_min, of this step's start):
        no snow-object pair closes by more than its gap and approach_factor of its contact
        distance in one step."""
        if self.c.approach_factor <= 0.0:
            return ()
        return (("approach", float(self._t_approach.min())),)


class ImplicitContactSolve(Stage):
    """step.v_star -> the velocity after each snow particle's backward-Euler contact step;
    step.contacts = its linearisation (``ContactLinearisation``)."""

    name = "implicit_contacts"
    fields = (FRICTION, RADIUS)

    def __init__(self, sph: SPHParams, contact: ContactParams, buffers: ImplicitContactBuffers):
        self.sph, self.c, self.b = sph, contact, buffers

    def allocate(self, n, real):
        z = lambda c: np.zeros((n, c), dtype=real)  # noqa: E731
        self._v_out = z(3)
        self._lin = ContactLinearisation(amat=z(6), minv=z(6))

    def apply(self, state, step: StepData):
        b, c, sph = self.b, self.c, self.sph
        v_out = self._v_out
        implicit_contact_velocity(state.x, b.v0, step.v_star, state.m, state.phase, state.friction, step.nbr_start,
                                  step.nbr, state.radius, c.k_r, c.zeta, c.zeta_t, sph.lo, sph.hi, sph.walled,
                                  c.wall_friction, b.acc_c, step.dt, v_out, self._lin.amat, self._lin.minv, b.kmat,
                                  b.kw, b.cmat, b.cw, c.predictive)
        self._v_out = step.v_star  # the two velocity buffers swap roles
        step.v_star = v_out
        step.contacts = self._lin


class ImplicitContactReaction(Stage):
    """With bodies: the implicit part of the pair forces, opposite, on the object particles (added
    to step.object_force) and their contact damping (step.object_damping), at the snow's
    end-of-step velocity."""

    name = "contact_reaction"
    fields = (RADIUS,)

    def __init__(self, contact: ContactParams, buffers: ImplicitContactBuffers):
        self.c, self.b = contact, buffers

    def apply(self, state, step: StepData):
        c, b = self.c, self.b
        implicit_contact_reaction(state.x, b.v0, state.v, state.m, state.phase, state.friction, step.nbr_start,
                                  step.nbr, state.radius, c.k_r, c.zeta, c.zeta_t, step.dt, step.object_force, b.damp)
        step.object_damping = b.damp


class ContactAcceleration(Stage):
    """acc += the implicit contacts' explicit accelerations (acc is the record of the step's forces;
    on object particles the walls' push is part of the force on the body)."""

    name = "contact_acceleration"

    def __init__(self, buffers: ImplicitContactBuffers):
        self.b = buffers

    def apply(self, state, step: StepData):
        add_into(state.acc, self.b.acc_c)
