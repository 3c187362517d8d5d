"""The static model of a run: one parameter record per force family, built from the resolved scene.

Each record lives next to the stages that use it (``stages.*``) and is built
there from the scene configuration; its calibrations (lattice sums) live next
to their kernels (``physics.*``).  Defaults live only in ``schema``.  The
time-varying particle state is ``state.State``.
"""

from __future__ import annotations

from dataclasses import dataclass

from .metrics import MetricsParams
from .scene import Scene
from .stages.contacts import ContactParams
from .stages.heat import HeatParams
from .stages.integrator import TimeStepParams
from .stages.melting import MeltingParams, initial_fields
from .stages.pressure import PressureParams
from .stages.sintering import SinteringParams
from .stages.sph import SPHParams
from .stages.viscosity import ViscosityParams
from .state import State, initial_particles


@dataclass(frozen=True)
class Model:
    """Parameters of a run (static): the records of the force families and the solvers chosen.

    sph: discretisation and domain; time: time-step control and output timing; pressure,
    viscosity, contacts, heat, sintering: the families' parameters; pressure_solver,
    contact_solver: ``"explicit"`` or ``"implicit"`` (viscosity: ``viscosity.implicit``);
    heat_enabled, sintering_enabled: whether those stages run; melting: the enthalpy model's
    parameters (None when melting.enabled is false); metrics: what the adhesion metrics measure
    with; n_bodies: rigid bodies; held: some regions are fixed (``regions[].fixed``, ``stages.hold``).
    """

    sph: SPHParams
    time: TimeStepParams
    pressure: PressureParams
    pressure_solver: str
    viscosity: ViscosityParams
    contacts: ContactParams
    contact_solver: str
    heat: HeatParams
    heat_enabled: bool
    sintering: SinteringParams
    sintering_enabled: bool
    melting: MeltingParams | None
    metrics: MetricsParams
    n_bodies: int
    held: bool = False


def build(scene: Scene) -> tuple[Model, dict, object]:
    """(Model, initial per-particle values, rigid bodies) of a validated scene."""
    c = scene.config
    sph = SPHParams.from_config(c)
    initial, bodies = initial_particles(c, sph.spacing, sph.mass, c["simulation"]["seed"])
    melting = MeltingParams.from_config(c, initial, sph) if c["melting"]["enabled"] else None
    if melting is not None:
        initial.update(initial_fields(c, initial, sph.spacing))
    model = Model(
        sph=sph,
        time=TimeStepParams.from_config(c),
        pressure=PressureParams.from_config(c, sph),
        pressure_solver=c["simulation"]["pressure_solver"],
        viscosity=ViscosityParams.from_config(c),
        contacts=ContactParams.from_config(c, sph),
        contact_solver=c["simulation"]["contact_solver"],
        heat=HeatParams.from_config(c, sph, initial["k_cond"]),
        heat_enabled=c["heat"]["enabled"],
        sintering=SinteringParams.from_config(c, sph),
        sintering_enabled=c["sintering"]["enabled"],
        melting=melting,
        metrics=MetricsParams.from_config(c, sph),
        n_bodies=bodies.n,
        held=any(r["fixed"] for r in c["regions"]),
    )
    return model, initial, bodies


__all__ = ["Model", "State", "build"]
