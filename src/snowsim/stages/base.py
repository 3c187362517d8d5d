"""The stage protocol and what the stages of one step hand each other.

A *stage* is one entry of the step's ordered list (paper §2.6): it owns its
parameter record and its scratch buffers, declares the per-particle fields it
needs (``fields``, see ``state.FieldSpec``), may bound the time step
(``limits``) and applies itself to the state (``apply``).  Explicit and
implicit variants of a force are different stages, chosen once when the
simulation is built (``stages.build``); a stage never branches on a scene flag
in ``apply``.  A launcher (``apply``) passes flat arrays to compiled kernels
(``snowsim.physics``); a second backend replaces launchers, not the step.

What one stage produces for a later one travels in ``StepData`` -- the
neighbour list, the pair gradients, the chosen dt, the velocity after the
explicit forces, the contact linearisation -- never in another stage's
private buffer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..state import FieldSpec


@dataclass
class StepStats:
    """Counters accumulated over a run (summary.json)."""

    steps: int = 0
    dt_min: float = math.inf
    dt_max: float = 0.0
    dt_sum: float = 0.0
    cg_iterations: int = 0
    cg_iterations_max: int = 0
    cg_unconverged: int = 0
    eta_updates: int = 0
    viscosity_reference_steps: int = 0  # implicit viscosity solves measured against a recent step's residual at v*
    pressure_iterations: int = 0
    pressure_iterations_max: int = 0
    pressure_unconverged: int = 0
    pressure_relaxation_min: float = math.inf  # the smallest Jacobi relaxation omega of a step
    wall_corrections: int = 0
    limiter_counts: dict = field(default_factory=dict)

    def add_dt(self, dt: float, limiter: str):
        self.steps += 1
        self.dt_min = min(self.dt_min, dt)
        self.dt_max = max(self.dt_max, dt)
        self.dt_sum += dt
        self.limiter_counts[limiter] = self.limiter_counts.get(limiter, 0) + 1


@dataclass
class ContactLinearisation:
    """The implicit contacts' per-particle 3x3 matrices, for the solves after them.

    amat: A_i = I + dt/m_i (contact damping and stiffness), (n, 6) as (xx, xy, xz, yy, yz, zz),
    added to the implicit viscosity's mass term; minv: A_i^-1, (n, 6), the mobility through
    which the implicit pressure moves particle i (identity away from contacts and on objects).
    See ``physics.contact_implicit_bell2005``.
    """

    amat: np.ndarray
    minv: np.ndarray


@dataclass
class StepData:
    """What the stages of one step hand each other (reset by ``begin`` every step).

    t_limit: the step may not pass this time [s]; nbr_start, nbr: neighbour list in CSR form
    (``physics.neighbours_grid``); grad_w: V_j grad W_ij per pair [1/m], (pairs, 3); grad_v:
    the pair gradients the viscosity uses (grad_w with snow-object pairs zeroed when there are
    bodies); vmax [m/s], amax [m/s^2]: the largest speed and explicit acceleration; dt [s] and
    the name of the limit that set it; v_star: the velocity after the forces integrated so far
    [m/s], (n, 3); contacts: the implicit contacts' linearisation (None without them);
    object_force: the contact forces on object particles [N], (n, 3) (None without bodies);
    object_damping: their 3x3 contact damping [N s/m], (n, 6), for the bodies' implicit update
    (None without implicit contacts); noslip: this step's no-slip extension of the held particles'
    velocity for the viscous stress (``physics.wall_noslip_adami2012.NoSlipWall``; None without
    fixed regions); stats: the run's counters.
    """

    stats: StepStats
    t_limit: float = math.inf
    nbr_start: np.ndarray | None = None
    nbr: np.ndarray | None = None
    grad_w: np.ndarray | None = None
    grad_v: np.ndarray | None = None
    vmax: float = 0.0
    amax: float = 0.0
    dt: float = 0.0
    limiter: str = ""
    v_star: np.ndarray | None = None
    contacts: ContactLinearisation | None = None
    object_force: np.ndarray | None = None
    object_damping: np.ndarray | None = None
    noslip: object | None = None

    def begin(self, t_limit: float):
        self.t_limit = t_limit
        self.contacts = None
        self.object_damping = None


class Stage:
    """Base of every stage: no fields, no buffers, no time-step limit.

    fields: the per-particle fields the stage reads or writes (``state.FieldSpec``); buffers are
    allocated in ``allocate`` (called once, with the particle count and the real type);
    ``limits`` returns named time-step limits [s] (the name goes to summary.json's
    ``dt_limiters``); ``apply`` does the stage's work on the state.
    """

    name = "stage"
    fields: tuple[FieldSpec, ...] = ()

    def allocate(self, n: int, real) -> None:
        pass

    def limits(self, state, step: StepData) -> tuple[tuple[str, float], ...]:
        return ()

    def apply(self, state, step: StepData) -> None:
        raise NotImplementedError

    def __repr__(self):
        return f"<stage {self.name}>"
