"""Density and pressure stages for snow and meltwater of one particle mass (melting.enabled).

The volume-fraction density and pressure of ``physics.density_multiphase``:
``DensityMultiphase`` sums rest volumes (``rho_hat``, then the true ``rho``),
``EquationOfStateMultiphase`` makes p of rho_hat; the explicit force is Müller's
(``stages.pressure.PressureGravity``, which reads the true rho), the implicit one
``ImplicitPressureSolveMultiphase``.  The rest density, m_hat and the contact
radius follow the liquid fraction (``stages.melting.PhaseChange``).
"""

from __future__ import annotations

import numpy as np

from ..physics import density_multiphase as mdp
from ..physics import pressure_mueller2003 as pm
from ..physics.walls_bell2005 import wall_density
from ..state import FieldSpec
from .base import StepData
from .contacts import RADIUS
from .pressure import Density, EquationOfState, ImplicitPressureSolve

ZERO3 = np.zeros(3)

MULTIPHASE_FIELDS = (
    FieldSpec("rho0", 0, "real", "kg/m^3", "rest density of the particle's mixture of ice and water", True),
    FieldSpec("m_hat", 0, "real", "kg", "snow-equivalent mass m rho_s / rho0 (the density sum's)", True),
    FieldSpec("rho_hat", 0, "real", "kg/m^3", "snow-equivalent density rho_s phi (the pressure's)", False),
    RADIUS,
)


class DensityMultiphase(Density):
    """rho_hat = sum_j m_hat_j W_ij + the walls' ghost density; rho = rho0 rho_hat / rho_s."""

    fields = MULTIPHASE_FIELDS

    def apply(self, state, step: StepData):
        sph, pr = self.sph, self.pr
        pm.density_summation(state.x, state.m_hat, step.nbr_start, step.nbr, sph.h * sph.h, sph.poly6_coef,
                             state.rho_hat)
        wall_density(state.x, sph.lo, sph.hi, sph.walled, sph.h, sph.spacing, pr.wall_plane_coef,
                     pr.wall_edge_coef, sph.rho0, state.rho_hat)
        mdp.true_density(state.rho_hat, state.rho0, sph.rho0, state.rho)


class EquationOfStateMultiphase(EquationOfState):
    """p = k (rho_hat - rho_s) = k rho_s (phi - 1), clamped at 0 by default."""

    def apply(self, state, step: StepData):
        pm.equation_of_state(state.rho_hat, self.sph.rho0, self.pr.stiffness, self.pr.clamp_negative, state.p)


class ImplicitPressureSolveMultiphase(ImplicitPressureSolve):
    """Müller's backward-Euler solve with rho_hat, m_hat and the mobility (m_hat / m) M: its
    continuity equation moves rho_hat as rho, its acceleration is -grad p / rho."""

    fields = (*ImplicitPressureSolve.fields, *MULTIPHASE_FIELDS)

    def allocate(self, n, real):
        super().allocate(n, real)
        self._minv = np.zeros((n, 6), dtype=real)

    def _solve(self, state, step: StepData) -> int:
        pr, solver = self.pr, self.solver
        mdp.scaled_mobility(solver.minv, state.m_hat, state.m, self._minv)
        solver.minv = self._minv
        it = solver.solve(state.rho_hat, state.m_hat, step.v_star, state.phase, step.nbr_start, step.nbr,
                          step.grad_w, self.sph.rho0, pr.stiffness, pr.scale, pr.clamp_negative, step.dt, state.p)
        mdp.scale_rows(solver.a_p, state.m_hat, state.m, ZERO3, solver.a_p)  # the true acceleration into acc
        return it
