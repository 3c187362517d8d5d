"""Rigid-body stages: the snow's forces summed onto each body, the bodies moved, their particles placed.

See ``rigid_bodies`` for the bodies' state and integration.
"""

from __future__ import annotations

import numpy as np

from ..physics import integrator_symplectic_euler as integ
from ..schema import WALL_FACES
from ..state import FieldSpec
from .base import Stage, StepData
from .integrator import SimulationError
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
        bodies = state.bodies
        bodies.advance(step.dt, state.time, self.sph.gravity)
        if bodies.n:
            self._check_inside(bodies, state.time + step.dt)
        bodies.set_particles(state.body, state.r_local, state.x, state.v)

    def _check_inside(self, bodies, t: float):
        """SimulationError when a body's centre of mass has left the domain box: through a wall that
        is a step too fast for the contacts (a body tunnelled), through an open face a body the
        run can no longer follow; either way what follows would not be the scene's physics."""
        lo, hi = self.sph.lo, self.sph.hi
        out_lo, out_hi = bodies.X < lo, bodies.X > hi
        if not (out_lo.any() or out_hi.any()):
            return
        b = int(np.flatnonzero(out_lo.any(1) | out_hi.any(1))[0])
        a = int(np.flatnonzero(out_lo[b] | out_hi[b])[0])
        face = 2 * a + int(out_hi[b, a])
        kind = "wall" if self.sph.walled[face] else "open face"
        raise SimulationError(
            f"body {bodies.names[b]!r} left the domain through its {WALL_FACES[face]} {kind} at t = {t:.6g} s "
            f"(centre {np.round(bodies.X[b], 4).tolist()} m, velocity {np.round(bodies.V[b], 3).tolist()} m/s): "
            "enlarge the domain, or lower the body's speed")
