"""Herschel-Bulkley viscosity stages: explicit, or backward Euler by conjugate gradients.

Explicit (``snow.viscosity.integration = "explicit"``): ``ExplicitViscosity``
evaluates the stress of the start-of-step velocity and adds its divergence to
``acc``; the step is bound by ``dt <= viscous_factor h^2 min(rho / eta)``.
Implicit: ``ViscosityFromVelocity`` evaluates eta of the start-of-step velocity
(skipped when the last solve left the eta of that velocity, ``State.eta_of_v``),
and ``ImplicitViscositySolve`` solves for the end-of-step velocity with the
contacts' linearisation in its mass term (``physics.viscosity_herschel_bulkley``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics import integrator_symplectic_euler as integ
from ..physics import viscosity_herschel_bulkley as hb
from ..state import FieldSpec
from .base import Stage, StepData
from .sph import SPHParams


def viscous_operator(params: ViscosityParams, n: int, real, h: float):
    """The viscous acceleration's operator: the paper's two-pass form, kernel-gradient corrected with
    ``snow.viscosity.gradient_correction`` and with the hourglass control of
    ``snow.viscosity.hourglass_control`` (``physics.viscosity_hourglass_ganzenmuller2015``)."""
    return hb.TwoPassOperator(n, real, h, params.corrected, params.hourglass)


class ViscousOperator(Stage):
    """Owns the viscous operator (``viscous_operator``) that the viscosity stages share, and binds it to
    this step's positions, pairs and held particles (the correction builds its matrices, the hourglass
    control reads x)."""

    name = "viscous_operator"

    def __init__(self, sph: SPHParams, params: ViscosityParams):
        self.sph, self.p = sph, params
        self.op = None

    def allocate(self, n, real):
        self.op = viscous_operator(self.p, n, real, self.sph.h)

    def apply(self, state, step: StepData):
        self.op.bind(state.x, step.nbr_start, step.nbr, step.grad_v, state.held if step.noslip is not None else None)


@dataclass(frozen=True)
class ViscosityParams:
    """Yield law and its solver (static).

    law: yield-model kernel (``hb.YIELD_MODELS``); mu: consistency [Pa s^n]; flow_index: n;
    yield_stress: tau_0 [Pa]; regularisation: Papanastasiou m [s]; eta_max: cap [Pa s];
    enabled: mu > 0 or tau_0 > 0; implicit: backward Euler; tolerance, max_iterations: of the
    CG solve; warm_start: start it from the last step's viscous change; eta_updates: most eta
    updates per solve (``schema``: -1 is resolved by the scene loader); viscous_factor:
    explicit step bound, of h^2 rho / eta; averaged: the yield law reads the kernel-averaged
    velocity gradient (``snow.viscosity.shear_rate = "kernel_average"``); corrected: the
    kernel-gradient correction; hourglass: the strength of the hourglass control (``viscous_operator``).
    """

    law: object
    mu: float
    flow_index: float
    yield_stress: float
    regularisation: float
    eta_max: float
    enabled: bool
    implicit: bool
    tolerance: float
    max_iterations: int
    warm_start: bool
    eta_updates: int
    viscous_factor: float
    averaged: bool
    corrected: bool
    hourglass: float

    @classmethod
    def from_config(cls, c: dict) -> ViscosityParams:
        v = c["snow"]["viscosity"]
        return cls(law=hb.YIELD_MODELS[v["model"]], mu=v["consistency"], flow_index=v["flow_index"],
                   yield_stress=v["yield_stress"], regularisation=v["regularisation"], eta_max=v["max_viscosity"],
                   enabled=v["consistency"] > 0 or v["yield_stress"] > 0, implicit=v["integration"] == "implicit",
                   tolerance=v["tolerance"], max_iterations=v["max_iterations"], warm_start=v["warm_start"],
                   eta_updates=v["eta_updates"], viscous_factor=c["simulation"]["viscous_factor"],
                   averaged=v["shear_rate"] == "kernel_average", corrected=v["gradient_correction"],
                   hourglass=v["hourglass_control"])


class YieldLaw:
    """eta of a velocity gradient by the scene's yield model; 0 on object particles (bodies carry no
    viscous stress).  ``evaluate`` is what the implicit solve calls for its eta updates.  With
    ``averaged`` the law reads the kernel average of the gradient (``hb.kernel_average_gradient``)
    over the positions and neighbours ``bind`` gave it this step."""

    def __init__(self, params: ViscosityParams, has_bodies: bool, h: float):
        self.p = params
        self._objects = has_bodies
        self._h2 = h * h
        self._avg = None
        self._held = None

    def bind(self, state, step: StepData):
        """The positions and neighbour list of this step (for the kernel average), and the held
        particles when the no-slip extension runs (``stages.hold``)."""
        self._held = state.held if step.noslip is not None else None
        if self.p.averaged:
            self._x, self._phase, self._nbr_start, self._nbr = state.x, state.phase, step.nbr_start, step.nbr

    def evaluate(self, gradv, phase, eta):
        p = self.p
        if p.averaged:
            if self._avg is None or self._avg.shape != gradv.shape:
                self._avg = np.zeros_like(gradv)
            hb.kernel_average_gradient(self._x, self._phase, self._nbr_start, self._nbr, self._h2, gradv, self._avg)
            gradv = self._avg
        self._eta(gradv, phase, eta)
        if self._held is not None:
            # held particles carry no stress of their own: their extended velocity shapes the free
            # snow's gradient, but their own gradient (one-sided, read against the deeper held layers
            # at rest) would put the kink back into the wall's stress (physics.wall_noslip_adami2012)
            integ.zero_rows(eta, self._held)

    def _eta(self, gradv, phase, eta):
        """eta of the gradient the law reads (``stages.melting.WetYieldLaw`` replaces this)."""
        p = self.p
        p.law(gradv, p.mu, p.flow_index, p.yield_stress, p.regularisation, p.eta_max, eta)
        if self._objects:
            integ.zero_on_objects(eta, phase)


def _extended(v, noslip, scratch):
    """v, or with held particles (noslip given) a copy whose held rows carry the extended velocity
    of the free flow (``physics.wall_noslip_adami2012``): the velocity the viscous stress reads."""
    if noslip is None:
        return v
    scratch[:] = v
    noslip.extend(scratch)
    return scratch


class ExplicitViscosity(Stage):
    """acc += div(tau) / rho with tau = eta(gamma) D of the start-of-step velocity."""

    name = "viscosity"

    def __init__(self, sph: SPHParams, params: ViscosityParams, law: YieldLaw, operator: ViscousOperator):
        self.sph, self.p, self.law, self.operator = sph, params, law, operator

    def allocate(self, n, real):
        self._gradv = np.zeros((n, 9), dtype=real)
        self._a_visc = np.zeros((n, 3), dtype=real)
        self._v_ext = np.zeros((n, 3), dtype=real)

    def apply(self, state, step: StepData):
        op = self.operator.op
        v = _extended(state.v, step.noslip, self._v_ext)
        op.gradient(v, step.nbr_start, step.nbr, step.grad_v, self._gradv)
        self.law.bind(state, step)
        self.law.evaluate(self._gradv, state.phase, state.eta)
        op.acceleration(state.rho, state.eta, v, step.nbr_start, step.nbr, step.grad_v, self._a_visc, self._gradv)
        if step.noslip is not None:
            step.noslip.gather(state.m, self._a_visc)
        integ.add_into(state.acc, self._a_visc)

    def limits(self, state, step):
        return (("viscosity", self.p.viscous_factor * self.sph.h * self.sph.h * integ.min_ratio(state.rho, state.eta)),)


class ViscosityFromVelocity(Stage):
    """eta of the start-of-step velocity for the implicit solve, unless the last solve left it
    (``State.eta_of_v``)."""

    name = "eta"

    def __init__(self, law: YieldLaw, operator: ViscousOperator):
        self.law, self.operator = law, operator

    def allocate(self, n, real):
        self._gradv = np.zeros((n, 9), dtype=real)
        self._v_ext = np.zeros((n, 3), dtype=real)

    def apply(self, state, step: StepData):
        self.law.bind(state, step)  # the implicit solve's eta updates evaluate the law too
        if state.eta_of_v:
            return
        v = _extended(state.v, step.noslip, self._v_ext)
        self.operator.op.gradient(v, step.nbr_start, step.nbr, step.grad_v, self._gradv)
        self.law.evaluate(self._gradv, state.phase, state.eta)


class ImplicitViscositySolve(Stage):
    """v = the backward-Euler solution from step.v_star (with the contacts' matrices when they are
    implicit); with eta updates, eta is left consistent with v and carried to the next step."""

    name = "implicit_viscosity"

    def __init__(self, params: ViscosityParams, law: YieldLaw, operator: ViscousOperator, held: bool = False):
        self.p, self.law, self.held = params, law, held  # held: held particles are given rows (stages.hold)
        self.operator = operator
        carried = params.eta_updates > 0
        self.fields = ((FieldSpec("eta", 0, "real", "Pa s", "effective viscosity (carried: that of v)", True),)
                       if carried else ())
        if params.warm_start:
            self.fields += (FieldSpec("a_visc", 3, "real", "m/s^2", "viscous acceleration of the last implicit "
                                      "solve (its warm start)", True),)

    def allocate(self, n, real):
        self.solver = hb.ImplicitViscosity(n, real, self.p.tolerance, self.p.max_iterations, self.operator.op)

    def apply(self, state, step: StepData):
        p, solver = self.p, self.solver
        it = solver.solve(state.m, state.rho, state.eta, step.nbr_start, step.nbr, step.grad_v, step.dt, step.v_star,
                          state.v, state.phase, state.a_visc if p.warm_start else None,
                          step.contacts.amat if step.contacts is not None else None, self.law, p.eta_updates,
                          state.held if self.held else None, step.noslip, state.viscosity_reference)
        state.eta_of_v = solver.last_eta_updates > 0
        s = step.stats
        s.eta_updates += solver.last_eta_updates
        s.viscosity_reference_steps += 1 if solver.last_reference_reused else 0
        s.cg_iterations += it
        s.cg_iterations_max = max(s.cg_iterations_max, it)
        s.cg_unconverged += 0 if solver.last_converged else 1

