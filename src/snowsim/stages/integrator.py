"""Symplectic Euler and the adaptive time step: the stages that measure, choose dt, kick and drift.

``Kinematics`` measures |v|max and |a|max of the explicit forces (it stands after
the forces whose accelerations bound the step: before the implicit contacts'
explicit part, which the force limit must not see).  ``TimeStep`` takes the
smallest of its own limits (``dt_max``, the force limit
``force_factor sqrt(h / |a|max)``) and those of every stage, in stage order,
and equalises the steps to the next frame time.  ``Kick`` gives
v* = v + dt acc, ``Drift`` x += dt v (the new v) and puts particles beyond a
walled face back (counted in ``wall_corrections``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics import integrator_symplectic_euler as integ
from ..physics.walls_bell2005 import project_into_box
from .base import Stage, StepData


class SimulationError(RuntimeError):
    """The run became unstable (NaN, time step below dt_min); the message says why."""


@dataclass(frozen=True)
class TimeStepParams:
    """Time-step control and the run's output timing (static).

    dt_max, dt_min [s]: bounds of the step; cfl: Courant factor (explicit: of h / (c + |v|);
    implicit pressure: spacings moved per step); force_factor: of sqrt(h / |a|max);
    duration [s] and fps [1/s] of a run; max_growth: largest ratio of a step to the one before
    (0: none).
    """

    dt_max: float
    dt_min: float
    cfl: float
    force_factor: float
    duration: float
    fps: float
    max_growth: float = 0.0

    @classmethod
    def from_config(cls, c: dict) -> TimeStepParams:
        sim = c["simulation"]
        return cls(dt_max=sim["dt_max"], dt_min=sim["dt_min"], cfl=sim["cfl"], force_factor=sim["force_factor"],
                   duration=sim["duration"], fps=sim["fps"], max_growth=sim["max_step_growth"])


class Kinematics(Stage):
    """step.vmax, step.amax = max |v|, max |acc| (NaN if any is not finite)."""

    name = "kinematics"

    def apply(self, state, step: StepData):
        step.vmax, step.amax = integ.max_speed_and_acceleration(state.v, state.acc)


class TimeStep(Stage):
    """Chooses step.dt: the smallest limit of ``dt_max``, the force limit and every stage's
    ``limits`` (of the stages it is bound to, ``bind``, in their order), then equal steps to
    ``step.t_limit`` (the next frame time).  Raises SimulationError on a non-finite state or a
    step below dt_min."""

    name = "time_step"

    def __init__(self, sph, time: TimeStepParams):
        self.sph, self.time, self.stages = sph, time, ()

    def bind(self, stages):
        """The stages whose limits bound the step (the simulation's whole list)."""
        self.stages = tuple(s for s in stages if s is not self)

    def apply(self, state, step: StepData):
        tp = self.time
        vmax, amax = step.vmax, step.amax
        if not (math.isfinite(vmax) and math.isfinite(amax)):
            raise SimulationError(f"non-finite velocity or acceleration at t = {state.time:.6g} s "
                                  f"(step {state.steps}): the run blew up")
        limits = {"dt_max": tp.dt_max,
                  "force": tp.force_factor * math.sqrt(self.sph.h / amax) if amax > 0 else math.inf}
        if tp.max_growth > 0.0 and state.last_dt > 0.0:
            limits["growth"] = tp.max_growth * state.last_dt
        for stage in self.stages:
            limits.update(stage.limits(state, step))
        limiter = min(limits, key=limits.get)
        dt = limits[limiter]
        if dt < tp.dt_min:
            raise SimulationError(
                f"required time step {dt:.3g} s (limited by {limiter}; |v|max = {vmax:.3g} m/s, "
                f"|a|max = {amax:.3g} m/s^2) is below simulation.dt_min = {tp.dt_min:.3g} s at "
                f"t = {state.time:.6g} s: the run is unstable (lower the stiffness or the velocities, "
                f"or lower dt_min if this is intended)")
        remaining = step.t_limit - state.time
        if remaining < dt * 1.000001:
            dt, limiter = remaining, "frame"
        elif math.isfinite(remaining):
            # equal steps to t_limit (a frame time) instead of full steps and a short remainder: an
            # abrupt change of dt set the implicit solves back by 10-20 CG iterations and 3-5
            # pressure sweeps each time (docs/performance.md, "Frame times and the time step")
            dt = remaining / math.ceil(remaining / (dt * 1.000001))
        step.dt, step.limiter = dt, limiter


class Kick(Stage):
    """step.v_star = v + dt acc: the explicit forces of the step (the implicit ones follow)."""

    name = "kick"

    def allocate(self, n, real):
        self._v_star = np.zeros((n, 3), dtype=real)

    def apply(self, state, step: StepData):
        integ.kick(state.v, state.acc, step.dt, self._v_star)
        step.v_star = self._v_star


class CommitVelocity(Stage):
    """v = step.v_star (when no implicit viscosity solve writes v)."""

    name = "commit_velocity"

    def apply(self, state, step: StepData):
        state.v[:] = step.v_star


class Drift(Stage):
    """x += dt v; particles beyond a walled face are put back on it (counted)."""

    name = "drift"

    def __init__(self, sph):
        self.sph = sph

    def allocate(self, n, real):
        self._flags = np.zeros(n, dtype=np.int8)

    def apply(self, state, step: StepData):
        integ.drift(state.x, state.v, step.dt)
        project_into_box(state.x, state.v, self.sph.lo, self.sph.hi, self.sph.walled, self._flags)
        step.stats.wall_corrections += int(self._flags.sum())
