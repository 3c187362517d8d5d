"""Density and pressure stages (Müller 2003), explicit or backward Euler, and gravity.

Explicit (``simulation.pressure_solver = "explicit"``, the paper's scheme):
``Density`` -> ``EquationOfState`` -> ``PressureGravity`` (pressure force and
gravity into ``acc``); the step is bound by the CFL limit with the sound speed.
Implicit: ``Density`` -> ``Gravity`` (gravity alone into ``acc``), and after the
kick ``ImplicitPressureSolve`` (``physics.pressure_implicit_euler``), whose
step is bound by particle motion and an acoustic Courant number instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics import pressure_conservative as pc
from ..physics import pressure_implicit_euler as pie
from ..physics import pressure_mueller2003 as pm
from ..physics.integrator_symplectic_euler import add_into
from ..physics.walls_bell2005 import wall_density, wall_density_gradient, wall_edge_coef, wall_plane_coef
from ..state import FieldSpec
from .base import Stage, StepData
from .integrator import TimeStepParams
from .sph import SPHParams, pair_buffer


@dataclass(frozen=True)
class PressureParams:
    """Equation of state, pressure force and its solver (static).

    stiffness: k [m^2/s^2]; sound_speed: sqrt(k) [m/s]; clamp_negative: p >= 0; scale: factor of
    Müller's pressure sum (``pm.PRESSURE_FORMS``; 1 and unused for "conservative"); form:
    ``snow.pressure_force`` (its stages: ``stages.PRESSURE_FORCES``, ``IMPLICIT_PRESSURE_FORCES``);
    wall_plane_coef [kg/m^11], wall_edge_coef: calibration of the walls' ghost density
    (``walls_bell2005.wall_plane_coef``, ``wall_edge_coef``); implicit solve: tolerance (mean
    |residual| / rho0), min_iterations, max_iterations, courant (acoustic limit dt <= courant h / c).
    """

    stiffness: float
    sound_speed: float
    clamp_negative: bool
    scale: float
    form: str
    wall_plane_coef: float
    wall_edge_coef: float
    tolerance: float
    min_iterations: int
    max_iterations: int
    courant: float

    @classmethod
    def from_config(cls, c: dict, sph: SPHParams) -> PressureParams:
        snow, sim = c["snow"], c["simulation"]
        k = snow["stiffness"]
        plane = wall_plane_coef(sph.rho0, sph.spacing, sph.h, sph.mass)
        return cls(stiffness=k, sound_speed=math.sqrt(k), clamp_negative=snow["negative_pressure"] == "clamp",
                   scale=pm.PRESSURE_FORMS.get(snow["pressure_force"], 1.0), form=snow["pressure_force"],
                   wall_plane_coef=plane,
                   wall_edge_coef=wall_edge_coef(sph.rho0, sph.spacing, sph.h, sph.mass, plane),
                   tolerance=sim["pressure_tolerance"], min_iterations=sim["pressure_min_iterations"],
                   max_iterations=sim["pressure_max_iterations"], courant=sim["implicit_courant"])


class Density(Stage):
    """rho by summation over the neighbours (snow and object particles alike) plus the walls' ghost
    lattice (``walls_bell2005.wall_density``)."""

    name = "density"

    def __init__(self, sph: SPHParams, pressure: PressureParams):
        self.sph, self.pr = sph, pressure

    def apply(self, state, step: StepData):
        sph, pr = self.sph, self.pr
        pm.density_summation(state.x, state.m, step.nbr_start, step.nbr, sph.h * sph.h, sph.poly6_coef, state.rho)
        wall_density(state.x, sph.lo, sph.hi, sph.walled, sph.h, sph.spacing, pr.wall_plane_coef,
                     pr.wall_edge_coef, sph.rho0, state.rho)


class EquationOfState(Stage):
    """p = k (rho - rho0), clamped at 0 by default (explicit pressure)."""

    name = "equation_of_state"

    def __init__(self, sph: SPHParams, pressure: PressureParams):
        self.sph, self.pr = sph, pressure

    def apply(self, state, step: StepData):
        pm.equation_of_state(state.rho, self.sph.rho0, self.pr.stiffness, self.pr.clamp_negative, state.p)


class PressureGravity(Stage):
    """acc = pressure force / rho + g (overwrites acc); the explicit CFL limit
    ``dt <= cfl h / (c + |v|max)``."""

    name = "pressure_gravity"

    def __init__(self, sph: SPHParams, pressure: PressureParams, time: TimeStepParams):
        self.sph, self.pr, self.time = sph, pressure, time

    def apply(self, state, step: StepData):
        pm.pressure_gravity_acceleration(state.rho, state.p, step.nbr_start, step.nbr, step.grad_w, self.pr.scale,
                                         self.sph.gravity, state.acc)

    def limits(self, state, step):
        return (("cfl", self.time.cfl * self.sph.h / (self.pr.sound_speed + step.vmax)),)


class PressureGravityConservative(PressureGravity):
    """acc = the energy-conserving pressure force / rho + g (``physics.pressure_conservative``), the
    walls' ghost density with its force (``walls_bell2005.wall_density_gradient``)."""

    def allocate(self, n, real):
        self.grads = ConservativeGradients(n, real)

    def apply(self, state, step: StepData):
        g = self.grads.compute(state, step, self.sph, self.pr)
        pc.pressure_gravity_acceleration(state.rho, state.p, step.nbr_start, step.nbr, g.mgrad, g.ghost_grad,
                                         self.sph.gravity, state.acc)


class ConservativeGradients:
    """The energy-conserving force's gradients of a step: ``mgrad`` [kg/m^4], m_j grad_i W_poly6 per
    neighbour pair (``pressure_conservative.pair_mass_gradients``; grows with the neighbour list),
    and ``ghost_grad`` [kg/m^4], grad_i rho_ghost of the walls per particle
    (``walls_bell2005.wall_density_gradient``)."""

    def __init__(self, n, real):
        self.mgrad = np.zeros((40 * n, 3), dtype=real)
        self.ghost_grad = np.zeros((n, 3), dtype=real)

    def compute(self, state, step: StepData, sph: SPHParams, pr: PressureParams) -> ConservativeGradients:
        self.mgrad = pair_buffer(self.mgrad, step.nbr.shape[0])
        pc.pair_mass_gradients(state.x, state.m, step.nbr_start, step.nbr, sph.h * sph.h, sph.poly6_coef, self.mgrad)
        wall_density_gradient(state.x, sph.lo, sph.hi, sph.walled, sph.h, sph.spacing, pr.wall_plane_coef,
                              pr.wall_edge_coef, sph.rho0, self.ghost_grad)
        return self


class Gravity(Stage):
    """acc = g (overwrites acc): the implicit pressure adds its force after the kick.  Limits: a
    particle moves at most cfl spacings per step, and sound crosses at most ``courant`` h."""

    name = "gravity"

    def __init__(self, sph: SPHParams, pressure: PressureParams, time: TimeStepParams):
        self.sph, self.pr, self.time = sph, pressure, time

    def apply(self, state, step: StepData):
        pie.gravity_acceleration(self.sph.gravity, state.acc)

    def limits(self, state, step):
        vmax = step.vmax
        return (("cfl", self.time.cfl * self.sph.spacing / vmax if vmax > 0 else math.inf),
                ("acoustic", self.pr.courant * self.sph.h / self.pr.sound_speed))


class ImplicitPressureSolve(Stage):
    """Backward-Euler pressure on step.v_star (in place; through the contact mobility when the
    implicit contacts ran), p warm-started from the last step; its acceleration is added to acc."""

    name = "implicit_pressure"
    fields = (FieldSpec("p", 0, "real", "Pa", "pressure (the last step's is the solve's warm start)", True),)

    def __init__(self, sph: SPHParams, pressure: PressureParams):
        self.sph, self.pr = sph, pressure

    def allocate(self, n, real):
        pr = self.pr
        self.solver = pie.ImplicitPressure(n, real, pr.tolerance, pr.min_iterations, pr.max_iterations)
        self._identity = self.solver.minv  # the mobility without implicit contacts

    def apply(self, state, step: StepData):
        self.solver.minv = step.contacts.minv if step.contacts is not None else self._identity
        it = self._solve(state, step)
        add_into(state.acc, self.solver.a_p)  # the full acceleration (object rows: the force on the body)
        s = step.stats
        s.pressure_iterations += it
        s.pressure_iterations_max = max(s.pressure_iterations_max, it)
        s.pressure_unconverged += 0 if self.solver.last_converged else 1
        s.pressure_relaxation_min = min(s.pressure_relaxation_min, self.solver.last_omega)

    def _solve(self, state, step: StepData) -> int:
        """Müller's system; returns the sweeps."""
        pr = self.pr
        return self.solver.solve(state.rho, state.m, step.v_star, state.phase, step.nbr_start, step.nbr, step.grad_w,
                                 self.sph.rho0, pr.stiffness, pr.scale, pr.clamp_negative, step.dt, state.p)


class ImplicitPressureSolveConservative(ImplicitPressureSolve):
    """The backward-Euler solve of the energy-conserving force (``physics.pressure_conservative``):
    poly6 gradient, and the walls' ghost density with its force."""

    def allocate(self, n, real):
        super().allocate(n, real)
        self.grads = ConservativeGradients(n, real)

    def _solve(self, state, step: StepData) -> int:
        pr = self.pr
        g = self.grads.compute(state, step, self.sph, pr)
        return self.solver.solve_conservative(state.m, state.rho, step.v_star, state.phase, step.nbr_start, step.nbr,
                                              g.mgrad, g.ghost_grad, self.sph.rho0, pr.stiffness, pr.clamp_negative,
                                              step.dt, state.p)
