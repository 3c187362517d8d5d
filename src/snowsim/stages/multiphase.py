"""Density and pressure stages for snow and meltwater of one particle mass (melting.enabled).

The volume-fraction density and the energy-conserving pressure of
``physics.density_multiphase`` on the Wendland C2 kernel
(``physics.sph_kernels_wendland1995``: meltwater, 2.5x denser than the snow
that sets h, would pair up with poly6): ``DensityMultiphase`` sums rest volumes
(``rho_hat``, then the true ``rho``), ``EquationOfStateMultiphase`` makes p of
rho_hat, ``PressureGravityMultiphase`` is the explicit force and
``ImplicitPressureSolveMultiphase`` the backward-Euler one -- the conservative
force and solve of ``stages.pressure`` given the Wendland pair gradients of
m_hat, rho_hat and the mobility (m_hat / m) M.  The rest density, m_hat and the
contact radius follow the liquid fraction (``stages.melting.PhaseChange``).
"""

from __future__ import annotations

import numpy as np

from ..physics import density_multiphase as mdp
from ..physics import pressure_conservative as pc
from ..physics import pressure_mueller2003 as pm
from ..physics import sph_kernels_wendland1995 as wk
from ..physics.walls_bell2005 import WENDLAND, wall_density, wall_density_gradient
from ..state import FieldSpec
from .base import StepData
from .contacts import RADIUS
from .pressure import (
    Density,
    EquationOfState,
    ImplicitPressureSolve,
    ImplicitPressureSolveConservative,
    PressureGravityConservative,
)
from .sph import pair_buffer

ZERO3 = np.zeros(3)

MULTIPHASE_FIELDS = (
    FieldSpec("rho0", 0, "real", "kg/m^3", "rest density of the particle's mixture of ice and water", True),
    FieldSpec("m_hat", 0, "real", "kg", "snow-equivalent mass m rho_s / rho0 (the density sum's)", True),
    FieldSpec("rho_hat", 0, "real", "kg/m^3", "snow-equivalent density rho_s phi (the pressure's)", False),
    RADIUS,
)


class DensityMultiphase(Density):
    """rho_hat = sum_j m_hat_j W_ij + the walls' ghost density (Wendland); rho = rho0 rho_hat / rho_s."""

    fields = MULTIPHASE_FIELDS

    def __init__(self, sph, pressure, melting):
        super().__init__(sph, pressure)
        self.melt = melting

    def apply(self, state, step: StepData):
        sph, mp = self.sph, self.melt
        wk.density_summation(state.x, state.m_hat, step.nbr_start, step.nbr, sph.h, mp.kernel_coef, state.rho_hat)
        wall_density(state.x, sph.lo, sph.hi, sph.walled, sph.h, sph.spacing, mp.wall_plane, mp.wall_edge, sph.rho0,
                     state.rho_hat, WENDLAND)
        mdp.true_density(state.rho_hat, state.rho0, sph.rho0, state.rho)


class EquationOfStateMultiphase(EquationOfState):
    """p = k (rho_hat - rho_s) = k rho_s (phi - 1), clamped at 0 by default."""

    def apply(self, state, step: StepData):
        pm.equation_of_state(state.rho_hat, self.sph.rho0, self.pr.stiffness, self.pr.clamp_negative, state.p)


class WendlandGradients:
    """The multiphase force's gradients of a step: ``mgrad`` = m_hat_j grad_i W (Wendland) per pair and
    ``ghost_grad`` = grad_i rho_ghost (Wendland walls) per particle [kg/m^4]."""

    def __init__(self, n, real):
        self.mgrad = np.zeros((40 * n, 3), dtype=real)
        self.ghost_grad = np.zeros((n, 3), dtype=real)

    def compute(self, state, step: StepData, sph, mp) -> WendlandGradients:
        self.mgrad = pair_buffer(self.mgrad, step.nbr.shape[0])
        wk.pair_mass_gradients(state.x, state.m_hat, step.nbr_start, step.nbr, sph.h, mp.kernel_coef, self.mgrad)
        wall_density_gradient(state.x, sph.lo, sph.hi, sph.walled, sph.h, sph.spacing, mp.wall_plane, mp.wall_edge,
                              sph.rho0, self.ghost_grad, WENDLAND)
        return self


class PressureGravityMultiphase(PressureGravityConservative):
    """acc = (m_hat / m) (the conservative force of m_hat, rho_hat on the Wendland kernel) + g."""

    fields = MULTIPHASE_FIELDS

    def __init__(self, sph, pressure, time, melting):
        super().__init__(sph, pressure, time)
        self.melt = melting

    def allocate(self, n, real):
        self.grads = WendlandGradients(n, real)
        self._a = np.zeros((n, 3), dtype=real)

    def apply(self, state, step: StepData):
        g = self.grads.compute(state, step, self.sph, self.melt)
        pc.pressure_gravity_acceleration(state.rho_hat, state.p, step.nbr_start, step.nbr, g.mgrad, g.ghost_grad,
                                         ZERO3, self._a)
        mdp.scale_rows(self._a, state.m_hat, state.m, self.sph.gravity, state.acc)


class ImplicitPressureSolveMultiphase(ImplicitPressureSolveConservative):
    """The backward-Euler conservative solve with the Wendland gradients of m_hat, rho_hat and the
    mobility (m_hat / m) M."""

    fields = (*ImplicitPressureSolve.fields, *MULTIPHASE_FIELDS)

    def __init__(self, sph, pressure, melting):
        super().__init__(sph, pressure)
        self.melt = melting

    def allocate(self, n, real):
        ImplicitPressureSolve.allocate(self, n, real)
        self.grads = WendlandGradients(n, real)
        self._minv = np.zeros((n, 6), dtype=real)

    def _solve(self, state, step: StepData) -> int:
        pr, solver = self.pr, self.solver
        g = self.grads.compute(state, step, self.sph, self.melt)
        mdp.scaled_mobility(solver.minv, state.m_hat, state.m, self._minv)
        solver.minv = self._minv
        it = solver.solve_conservative(state.m_hat, state.rho_hat, step.v_star, state.phase, step.nbr_start,
                                       step.nbr, g.mgrad, g.ghost_grad, self.sph.rho0, pr.stiffness,
                                       pr.clamp_negative, step.dt, state.p)
        mdp.scale_rows(solver.a_p, state.m_hat, state.m, ZERO3, solver.a_p)  # the true acceleration into acc
        return it
