"""Rigid-body stages: the snow's forces summed onto each body, the bodies moved, their particles placed.

See ``rigid_bodies`` for the bodies' state and integration.
"""

from __future__ import annotations

import numpy as np

from ..physics import integrator_symplectic_euler as integ
from ..state import FieldSpec
from .base import Stage, StepData
from .sph import SPHParams


class BodyForces(Stage):
    """Force and torque on every body: m (acc - g) of its particles (pressure, walls, ...) plus the
    contact forces step.object_force; with implicit contacts also its 6x6 contact damping."""

    name = "body_forces"

    def __init__(self, sph: SPHParams):
        self.sph = sph

    def allocate(self, n, real):
        self._f = np.zeros((n, 3), dtype=real)

    def apply(self, state, step: StepData):
        integ.object_particle_forces(state.m, state.acc, self.sph.gravity, state.phase, step.object_force, self._f)
        state.bodies.accumulate(state.x, state.body, self._f, step.object_damping)


class BodyMotion(Stage):
    """Integrate the bodies over the step (dynamic or scripted) and place their particles."""

    name = "body_motion"
    fields = (FieldSpec("r_local", 3, "real", "m", "body-frame offset of an object particle from its body's "
                        "centre of mass (0 for snow)", True),)

    def __init__(self, sph: SPHParams):
        self.sph = sph

    def apply(self, state, step: StepData):
        state.bodies.advance(step.dt, state.time, self.sph.gravity)
        state.bodies.set_particles(state.body, state.r_local, state.x, state.v)
