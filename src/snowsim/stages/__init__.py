"""The stages of a step and how a scene chooses them.

``build`` returns the ordered stage list of paper §2.6 for a model: the
variants (explicit or implicit pressure, contacts, viscosity) are looked up by
the scene's names in the registries below, and families that are off (heat,
sintering, viscosity, bodies) contribute no stage.  ``Simulation.step`` runs the
list as it is.  How to add a stage: docs/architecture.md.
"""

from __future__ import annotations

from .base import ContactLinearisation, Stage, StepData, StepStats
from .bodies import BodyForces, BodyMotion
from .contacts import (
    ContactAcceleration,
    ContactStart,
    ImplicitContactBuffers,
    ImplicitContactReaction,
    ImplicitContactSolve,
    PairContacts,
    WallContacts,
)
from .heat import HeatRate, TemperatureUpdate
from .hold import HoldAcceleration, HoldVelocity, NoSlipWeights
from .integrator import CommitVelocity, Drift, Kick, Kinematics, SimulationError, TimeStep
from .melting import EnthalpyRate, PhaseChange, WetSintering, WetYieldLaw
from .multiphase import (
    DensityMultiphase,
    EquationOfStateMultiphase,
    ImplicitPressureSolveMultiphase,
    PressureGravityMultiphase,
)
from .pressure import (
    Density,
    EquationOfState,
    Gravity,
    ImplicitPressureSolve,
    ImplicitPressureSolveConservative,
    PressureGravity,
    PressureGravityConservative,
)
from .sintering import BondReaction, Sintering
from .sph import CellSort, PairGradients
from .viscosity import ExplicitViscosity, ImplicitViscositySolve, ViscosityFromVelocity, ViscousOperator, YieldLaw

__all__ = ["ContactLinearisation", "SimulationError", "Stage", "StepData", "StepStats", "TimeStep", "build",
           "CONTACT_SOLVERS", "HEAT_MODELS", "IMPLICIT_PRESSURE_FORCES", "PRESSURE_FORCES", "PRESSURE_SOLVERS",
           "VISCOSITY_INTEGRATIONS"]


class Plan:
    """The stages of one step by where they go: ``forces`` (at the start-of-step state, before the
    time step; ``measure_first``: the kinematics are measured before the contact forces),
    ``solves`` (after the kick, in order), ``after_solves`` (once the velocity is final)."""

    def __init__(self):
        self.forces, self.solves, self.after_solves = [], [], []
        self.measure_first = False
        self.contact_buffers = None  # the implicit contacts' shared buffers (ImplicitContactBuffers), if any


PRESSURE_FORCES = {"symmetric": PressureGravity, "mueller2003": PressureGravity,
                   "conservative": PressureGravityConservative}
"""snow.pressure_force -> the explicit pressure's force stage (the implicit solver has its own)."""


def _explicit_pressure(model, plan: Plan):
    if model.melting is not None:  # snow and meltwater: the volume-fraction form (stages.multiphase)
        plan.forces += [EquationOfStateMultiphase(model.sph, model.pressure)]
        return [PressureGravityMultiphase(model.sph, model.pressure, model.time, model.melting)]
    plan.forces += [EquationOfState(model.sph, model.pressure)]
    return [PRESSURE_FORCES[model.pressure.form](model.sph, model.pressure, model.time)]


IMPLICIT_PRESSURE_FORCES = {"symmetric": ImplicitPressureSolve, "mueller2003": ImplicitPressureSolve,
                            "conservative": ImplicitPressureSolveConservative}
"""snow.pressure_force -> the implicit pressure's solve stage."""


def _implicit_pressure(model, plan: Plan):
    solve = (IMPLICIT_PRESSURE_FORCES[model.pressure.form](model.sph, model.pressure) if model.melting is None
             else ImplicitPressureSolveMultiphase(model.sph, model.pressure, model.melting))  # stages.multiphase
    plan.solves.append(("pressure", solve))
    return [Gravity(model.sph, model.pressure, model.time)]


PRESSURE_SOLVERS = {"explicit": _explicit_pressure, "implicit": _implicit_pressure}
"""simulation.pressure_solver -> adds its stages; returns the body-force stages (pressure and gravity)."""


def _explicit_contacts(model, plan: Plan, bodies: bool):
    stages = [WallContacts(model.sph, model.contacts)]
    return stages + ([PairContacts(model.sph, model.contacts)] if bodies else [])


def _implicit_contacts(model, plan: Plan, bodies: bool):
    b = plan.contact_buffers = ImplicitContactBuffers()
    plan.measure_first = True  # the force limit must not see the contact accelerations
    plan.solves.insert(0, ("contacts", ImplicitContactSolve(model.sph, model.contacts, b)))
    bonds = bodies and model.sintering_enabled  # the bonds to bodies go with the contacts (stages.sintering)
    plan.after_solves += ([ImplicitContactReaction(model.contacts, b)] if bodies else []) + (
        [BondReaction(model.sph, model.sintering, b)] if bonds else []) + [ContactAcceleration(b)]
    plan.forces.append(ContactStart(b, bonds))  # before the sintering, which adds the bonds' part
    stages = [WallContacts(model.sph, model.contacts, b)]
    return stages + ([PairContacts(model.sph, model.contacts, b)] if bodies else [])


CONTACT_SOLVERS = {"explicit": _explicit_contacts, "implicit": _implicit_contacts}
"""simulation.contact_solver -> adds its stages; returns the contact-force stages."""


def _yield_law(model, bodies: bool) -> YieldLaw:
    """The dry law, or with melting the wet one (liquid and refrozen fractions)."""
    if model.melting is None:
        return YieldLaw(model.viscosity, bodies, model.sph.h)
    return WetYieldLaw(model.viscosity, bodies, model.sph.h, model.melting)


def _explicit_viscosity(model, plan: Plan, bodies: bool):
    op = ViscousOperator(model.sph, model.viscosity)
    return [op, ExplicitViscosity(model.sph, model.viscosity, _yield_law(model, bodies), op)]


def _implicit_viscosity(model, plan: Plan, bodies: bool):
    law, op = _yield_law(model, bodies), ViscousOperator(model.sph, model.viscosity)
    plan.solves.append(("viscosity", ImplicitViscositySolve(model.viscosity, law, op, held=model.held)))
    return [op, ViscosityFromVelocity(law, op)]


VISCOSITY_INTEGRATIONS = {False: _explicit_viscosity, True: _implicit_viscosity}
"""snow.viscosity.integration == "implicit" -> adds its stages; returns the force stages."""


def _temperature_heat(model):
    return HeatRate(model.sph, model.heat), TemperatureUpdate()


def _enthalpy_heat(model):
    return EnthalpyRate(model.sph, model.heat, model.melting), PhaseChange(model.melting)


HEAT_MODELS = {False: _temperature_heat, True: _enthalpy_heat}
"""melting.enabled -> (the heat-rate stage, the stage after the drift that integrates it): the paper's
temperature (eq. 9-10), or the enthalpy with melting and refreezing (``stages.melting``)."""


def build(model) -> list[Stage]:
    """The ordered stages of one step for ``model`` (paper §2.6):

    sort + neighbours, density (+ equation of state), pair gradients, pressure and gravity,
    sintering, contacts, viscosity, heat rates; time step; kick; the implicit solves (contacts,
    pressure, viscosity) or the velocity taken as it is; contact reactions, forces on the bodies;
    drift, temperatures, body motion.  With fixed regions (``model.held``) the hold stages
    (``stages.hold``) keep their particles at rest.
    """
    sph, bodies = model.sph, model.n_bodies > 0
    visc_on = model.viscosity.enabled
    plan = Plan()
    pressure = PRESSURE_SOLVERS[model.pressure_solver](model, plan)
    contacts = CONTACT_SOLVERS[model.contact_solver](model, plan, bodies)
    viscosity = VISCOSITY_INTEGRATIONS[model.viscosity.implicit](model, plan, bodies) if visc_on else []
    density = Density(sph, model.pressure) if model.melting is None else DensityMultiphase(sph, model.pressure,
                                                                                           model.melting)
    forces = [CellSort(sph), density, *plan.forces, PairGradients(sph, visc_on and bodies),
              *([NoSlipWeights(sph.h)] if visc_on and model.held else []), *pressure]
    if model.sintering_enabled:
        bonds = plan.contact_buffers if bodies else None  # implicit contacts: the bonds to bodies with them
        forces.append(Sintering(sph, model.sintering, bonds) if model.melting is None
                      else WetSintering(sph, model.sintering, model.melting, bonds))
    heat_rate, heat_update = HEAT_MODELS[model.melting is not None](model) if model.heat_enabled else (None, None)
    held = model.held
    measure = ([HoldAcceleration()] if held else []) + [Kinematics()]
    forces += [*(measure if plan.measure_first else []), *contacts, *viscosity]
    if model.heat_enabled:
        forces.append(heat_rate)
    if not plan.measure_first:
        forces += measure
    solves = [HoldVelocity("v_star")] if held else []
    for name, s in plan.solves:
        solves.append(s)
        if held and name == "contacts":  # the contact step moved held particles pressed by a body
            solves.append(HoldVelocity("v_star"))
    if not any(name == "viscosity" for name, _ in plan.solves):
        solves.append(CommitVelocity())
    after = ([HoldVelocity("v")] if held else []) + [*plan.after_solves] + ([BodyForces(sph)] if bodies else [])
    after.append(Drift(sph))
    if model.heat_enabled:
        after.append(heat_update)
    if bodies:
        after.append(BodyMotion(sph))
    return [*forces, TimeStep(sph, model.time), Kick(), *solves, *after]
