"""Held (fixed) snow: the particles of regions with ``fixed = true`` never move.

A held particle is snow in every other respect: it has a density and a
pressure, carries stress, conducts heat and sinters, so the free snow next to
it sees a full kernel of material and a no-slip, rough boundary -- frozen
ground, a rough wall, the floor of a channel (the closed-form flows of
``tests/test_fixed_regions.py``).  This is the fixed "dummy particle" boundary of
SPH (Morris, Fox & Zhu 1997; Adami, Hu & Adams 2012): for the viscous stress the
boundary particles carry the velocity extended from the free flow and no stress
of their own (``physics.wall_noslip_adami2012``).

Holding is done where the velocity is made, not by undoing motion afterwards:

* ``HoldAcceleration`` (before the kinematics are measured): acc = 0, so the
  forces on the ground (its weight, the walls it rests on) bound no step;
* ``HoldVelocity("v_star")`` after the kick and after the implicit contact
  step: v* = 0;
* the implicit viscosity solve takes held rows as given velocities (Dirichlet
  rows of the conjugate gradients, ``ImplicitViscositySolve``), so the free
  snow's solution is the one with the ground at rest;
* ``NoSlipWeights`` (with viscosity, after the neighbour search): the viscous
  stress reads held particles at the velocity that continues the free flow
  through the wall (``physics.wall_noslip_adami2012``), not at 0, so the wall
  holds the flow with the full shear stress of a no-slip boundary;
* ``HoldVelocity("v")`` once the velocity is final: v = 0 before the drift and
  the contact reactions.

The implicit pressure solve does not yet hold particles (its Jacobi sweeps move
every material particle); a scene with fixed regions and
``simulation.pressure_solver = "implicit"`` is refused (``scene.validate``).
"""

from __future__ import annotations

from ..physics.integrator_symplectic_euler import zero_rows
from ..physics.wall_noslip_adami2012 import NoSlipWall
from ..state import FieldSpec
from .base import Stage, StepData

HELD = FieldSpec("held", 0, "int8", "", "1: held in place (a particle of a fixed region, regions[].fixed), 0: free",
                 True)


class HoldAcceleration(Stage):
    """acc = 0 on held particles."""

    name = "hold_acceleration"
    fields = (HELD,)

    def apply(self, state, step: StepData):
        zero_rows(state.acc, state.held)


class HoldVelocity(Stage):
    """step.v_star (``which = "v_star"``) or state.v (``"v"``) = 0 on held particles."""

    fields = (HELD,)

    def __init__(self, which: str):
        if which not in ("v_star", "v"):
            raise ValueError(f"HoldVelocity holds 'v_star' or 'v', not {which!r}")
        self.which = which
        self.name = f"hold_{which}"

    def apply(self, state, step: StepData):
        zero_rows(step.v_star if self.which == "v_star" else state.v, state.held)


class NoSlipWeights(Stage):
    """step.noslip = this step's extension of the held particles' velocity into the viscous stress
    (``physics.wall_noslip_adami2012``)."""

    name = "noslip_weights"
    fields = (HELD,)

    def __init__(self, h: float):
        self.h = h

    def allocate(self, n, real):
        self._wall = NoSlipWall(n, real)

    def apply(self, state, step: StepData):
        self._wall.update(state.x, state.phase, state.held, step.nbr_start, step.nbr, self.h)
        step.noslip = self._wall
