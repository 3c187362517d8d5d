"""Müller-2003 pressure integrated implicitly (backward Euler), solved by relaxed Jacobi.

The model is the one of ``pressure_mueller2003`` -- equation of state
``p_i = k (rho_i - rho_0)`` (clamped at 0 by default) and the pressure
acceleration ``a_i = -(scale / rho_i) sum_j (p_i + p_j)/2 V_j grad W_ij`` --
but the pressure is taken at the end of the step instead of the start, so the
time step is no longer bound by the sound speed sqrt(k) (the explicit CFL
limit ``dt <= cfl h / (c + |v|)``).  With v* the velocity after every other
force, the end-of-step velocity is ``v_i = v*_i + dt a_i(p)`` (snow only:
object particles move with their body) and the end-of-step density follows
from the SPH continuity equation ``D rho_i / Dt = rho_i sum_j (v_i - v_j) .
V_j grad W_ij``::

    rho_i(p) = rho_i + dt rho_i sum_j (v*_i - v*_j) . V_j grad W_ij
                     + dt^2 rho_i sum_j (a_i(p) - a_j(p)) . V_j grad W_ij

The pressure solves ``p_i / k = rho_i(p) - rho_0`` (with p_i >= 0 when
negative pressure is clamped).  The residual
``r_i = rho_i(p) - rho_0 - p_i / k`` [kg/m^3] is driven to zero by relaxed
(projected) Jacobi as in IISPH (Ihmsen, Cornelis, Solenthaler, Horvath,
Teschner 2014, eq. 10-13): ``p_i <- max(0, p_i + omega r_i / d_i)`` with the
diagonal ``d_i = -dr_i/dp_i``::

    d_i = 1/k + dt^2 scale/2 ( mu_i |sum_j V_j grad W_ij|^2
                              + m_i sum_j mu_j |V_j grad W_ij|^2 / m_j )

(mu_i = 1 for snow, 0 for object particles, whose velocity the pressure does
not change).  As k -> infinity this is IISPH's incompressibility solve; as
dt -> 0 one iteration gives the explicit equation of state at the predicted
density, i.e. the explicit scheme.  The wall ghost density (``walls_bell2005.
wall_density``) is part of rho_i and held fixed over the step; the walls push
through their contact springs as in the explicit scheme.

``ImplicitPressure.solve_conservative`` runs the same iteration on the system of the
energy-conserving force (``pressure_conservative``: poly6 gradient, the ghost density with
its force), the default ``snow.pressure_force``.
"""

import numpy as np
from numba import njit, prange

from . import FASTMATH, OBJECT
from . import pressure_conservative as pc
from .pressure_implicit_common import pair_sums, projected_update
from .pressure_mueller2003 import pressure_gravity_acceleration
from .sym3 import sym3_apply, sym3_quad

ZERO3 = np.zeros(3)


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def pressure_system(rho, m, v, phase, minv, nbr_start, nbr, grad_w, rho0, dt, scale, inv_k, source, diag):
    """source[i] = rho_i + dt rho_i sum_j (v_i - v_j) . grad_w_ij - rho_0 [kg/m^3]; diag[i] = d_i [kg/(m^3 Pa)].

    grad_w[k] = V_j grad W_ij of pair k = (i, j); v is the velocity after every force but pressure;
    minv: per-particle contact mobility (symmetric 3x3 as xx, xy, xz, yy, yz, zz), see ``solve``.
    """
    half = 0.5 * scale * dt * dt
    for i in prange(rho.shape[0]):
        div, gx, gy, gz, s2 = pair_sums(i, v, m, phase, minv, nbr_start, nbr, grad_w, 0.0, 0.0, 0.0, 0.0)
        gg = sym3_quad(minv, i, gx, gy, gz) if phase[i] != OBJECT else 0.0
        source[i] = rho[i] * (1.0 + dt * div) - rho0
        diag[i] = inv_k + half * (gg + m[i] * s2)


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def pressure_jacobi_sweep(rho, p, a_p, nbr_start, nbr, grad_w, source, diag, dt, inv_k, omega, clamp,
                          p_new):
    """One relaxed Jacobi sweep; returns (sum of |r_i| over active particles, active count).

    a_p: the velocity change per dt that p causes, M_i a_i(p) (``effective_acceleration``), 0 on
    object particles.
    r_i = source_i + dt^2 rho_i sum_j (a_i - a_j) . grad_w_ij - p_i / k; p_new_i = p_i + omega r_i / d_i,
    clamped at 0 when ``clamp``.  A particle is active unless it is clamped at p = 0 with r_i <= 0
    (it is expanding: no tension to find there).
    """
    dt2 = dt * dt
    err = 0.0
    count = 0
    for i in prange(rho.shape[0]):
        ax, ay, az = a_p[i, 0], a_p[i, 1], a_p[i, 2]
        d = 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            d += (ax - a_p[j, 0]) * grad_w[k, 0] + (ay - a_p[j, 1]) * grad_w[k, 1] + (az - a_p[j, 2]) * grad_w[k, 2]
        r = source[i] + dt2 * rho[i] * d - p[i] * inv_k
        p_new[i], active = projected_update(p[i], r, diag[i], omega, clamp)
        if active == 1:
            err += abs(r)
            count += 1
    return err, count


@njit(cache=True)
def effective_acceleration(a, minv, phase, out):
    """out[i] = M_i a_i for snow particles, 0 for object particles (whose velocity the body sets)."""
    for i in range(a.shape[0]):
        if phase[i] == OBJECT:
            out[i, 0] = 0.0
            out[i, 1] = 0.0
            out[i, 2] = 0.0
        else:
            out[i, 0], out[i, 1], out[i, 2] = sym3_apply(minv, i, a[i, 0], a[i, 1], a[i, 2])


@njit(cache=True)
def identity_rows(minv):
    """minv[i] = the 3x3 identity (xx, xy, xz, yy, yz, zz)."""
    for i in range(minv.shape[0]):
        minv[i, 0] = 1.0
        minv[i, 1] = 0.0
        minv[i, 2] = 0.0
        minv[i, 3] = 1.0
        minv[i, 4] = 0.0
        minv[i, 5] = 1.0


@njit(cache=True)
def clamp_start(p, clamp):
    """p[i] = max(p[i], 0) when clamp (the warm-start guess must be admissible)."""
    if clamp:
        for i in range(p.shape[0]):
            if p[i] < 0.0:
                p[i] = 0.0


class ImplicitPressure:
    """Buffers and iteration control of the backward-Euler pressure solve.

    tolerance: mean |r_i| over active particles relative to rho_0 at which the
    solve stops; min_iterations, max_iterations: bounds of the Jacobi sweeps.
    """

    OMEGA = 0.5
    """Jacobi relaxation (IISPH's value) where the system is dominated by its stiffness, at small steps."""

    FLOW_EIGENVALUE = 4.5
    """An upper estimate of lambda_max(D_f^-1 A_f) of the system's flow part (``relaxation``):
    3.7-3.8 measured in stomp (0.6 and 1.3 s), 4.0-4.25 in heat-drop at rest, 4.03 on a jittered,
    squeezed lattice (tests/test_implicit.py), 3.34 there with Müller's force (power iteration)."""

    STABILITY = 1.6
    """The largest omega lambda_max the relaxation allows: the sweeps diverge above 2."""

    @classmethod
    def relaxation(cls, diag, inv_k):
        """The Jacobi relaxation omega for this step's system, from its diagonal d_i [kg/(m^3 Pa)].

        Relaxed Jacobi converges only while omega lambda_max(D^-1 A) < 2.  The system is
        ``A = I/k + dt^2 A_f`` (its stiffness and the flow the pressure drives, module docstring), so
        ``D^-1 A`` is I for small steps and tends to ``D_f^-1 A_f``, whose largest eigenvalue is a
        property of the particle arrangement (about 4), as the step grows.  With ``theta = k d - 1 =
        dt^2 k d_f`` the eigenvalue follows ``(1 + lambda_f theta) / (1 + theta)`` (measured in heat-drop
        at rest, lambda_f = 4.25: 2.45 / 3.42 / 3.87 at acoustic Courant 1 / 2 / 3 against 2.45 / 3.48 /
        3.86 from theta = 0.81 C^2), so a fixed omega = 0.5 diverged from Courant 3.5 on (100 sweeps a
        step, the snow at rest stirred to 6 cm/s).  The largest theta of the step sets::

            omega = min(OMEGA, STABILITY (1 + theta) / (1 + FLOW_EIGENVALUE theta))

        (0.5 for small steps, 0.36 for large ones).
        """
        theta = max(float(diag.max()) / inv_k - 1.0, 0.0) if diag.shape[0] else 0.0
        return min(cls.OMEGA, cls.STABILITY * (1.0 + theta) / (1.0 + cls.FLOW_EIGENVALUE * theta))

    def __init__(self, n, dtype, tolerance, min_iterations, max_iterations):
        self.source = np.zeros(n, dtype=dtype)
        self.diag = np.zeros(n, dtype=dtype)
        self.p_new = np.zeros(n, dtype=dtype)
        self.a_p = np.zeros((n, 3), dtype=dtype)
        self.a_eff = np.zeros((n, 3), dtype=dtype)
        self.minv = np.zeros((n, 6), dtype=dtype)
        identity_rows(self.minv)
        self.tol = float(tolerance)
        self.min_iter = int(min_iterations)
        self.max_iter = int(max_iterations)
        self.last_iterations = 0
        self.last_error = 0.0
        self.last_converged = True
        self.last_omega = self.OMEGA  # the relaxation of the last solve (``relaxation``)

    def solve(self, rho, m, v, phase, nbr_start, nbr, grad_w, rho0, stiffness, scale, clamp, dt, p):
        """Solve for the end-of-step pressure p [Pa] of Müller's force (in place; its contents are the
        warm start); grad_w[k] = V_j grad W_spiky of pair k.

        ``self.minv`` is each particle's contact mobility M_i (identity unless
        ``contact_implicit_bell2005.implicit_contact_velocity`` wrote it this
        step): the pressure changes a snow particle's velocity by dt M_i a_i, so
        that it cannot push a particle through a wall or a body faster than the
        (implicit) contact springs allow.  On return ``self.a_p`` holds the
        pressure acceleration of p on every particle (object particles included,
        for the force on their body) and v (snow rows) has had dt M_i a_p added.
        Returns the number of sweeps.
        """
        inv_k = 1.0 / stiffness
        pressure_system(rho, m, v, phase, self.minv, nbr_start, nbr, grad_w, rho0, dt, scale, inv_k, self.source,
                        self.diag)

        def acceleration(p, out):
            pressure_gravity_acceleration(rho, p, nbr_start, nbr, grad_w, scale, ZERO3, out)

        def sweep(p, a_eff, omega, p_new):
            return pressure_jacobi_sweep(rho, p, a_eff, nbr_start, nbr, grad_w, self.source, self.diag, dt, inv_k,
                                         omega, clamp, p_new)

        return self._iterate(acceleration, sweep, v, phase, rho0, clamp, dt, inv_k, p)

    def solve_conservative(self, m, rho, v, phase, nbr_start, nbr, mgrad, ghost_grad, rho0, stiffness, clamp, dt, p):
        """As ``solve``, for the energy-conserving force of ``pressure_conservative``: mgrad[k] = m_j
        grad_i W_poly6 of pair k (``pair_mass_gradients``), ghost_grad[i] = grad_i rho_ghost [kg/m^4]
        of the walls."""
        inv_k = 1.0 / stiffness
        pc.implicit_system(m, rho, v, phase, self.minv, nbr_start, nbr, mgrad, ghost_grad, rho0, dt, inv_k,
                           self.source, self.diag)

        def acceleration(p, out):
            pc.pressure_gravity_acceleration(rho, p, nbr_start, nbr, mgrad, ghost_grad, ZERO3, out)

        def sweep(p, a_eff, omega, p_new):
            return pc.implicit_jacobi_sweep(rho, p, a_eff, nbr_start, nbr, mgrad, ghost_grad, self.source, self.diag,
                                            dt, inv_k, omega, clamp, p_new)

        return self._iterate(acceleration, sweep, v, phase, rho0, clamp, dt, inv_k, p)

    def _iterate(self, acceleration, sweep, v, phase, rho0, clamp, dt, inv_k, p):
        """The Jacobi iterations on the system already in source/diag, relaxed by ``relaxation``:
        acceleration(p, out) writes the pressure acceleration, sweep(p, a_eff, omega, p_new) returns
        (sum |r|, active count)."""
        omega = self.last_omega = self.relaxation(self.diag, inv_k)
        clamp_start(p, clamp)
        target = self.tol * rho0
        it = 0
        err = np.inf
        while it < self.max_iter:
            acceleration(p, self.a_p)
            effective_acceleration(self.a_p, self.minv, phase, self.a_eff)
            err_sum, count = sweep(p, self.a_eff, omega, self.p_new)
            p[:] = self.p_new
            it += 1
            err = err_sum / count if count > 0 else 0.0
            if it >= self.min_iter and err <= target:
                break
        self.last_iterations = it
        self.last_error = err / rho0
        self.last_converged = bool(err <= target)
        acceleration(p, self.a_p)
        effective_acceleration(self.a_p, self.minv, phase, self.a_eff)
        integ_add(v, self.a_eff, dt)
        return it


@njit(cache=True)
def integ_add(v, a, dt):
    """v += dt a for (n, 3) arrays."""
    for i in range(v.shape[0]):
        v[i, 0] += dt * a[i, 0]
        v[i, 1] += dt * a[i, 1]
        v[i, 2] += dt * a[i, 2]


@njit(cache=True)
def gravity_acceleration(gravity, acc):
    """acc[i] = g for every particle (overwrites acc) [m/s^2]."""
    for i in range(acc.shape[0]):
        acc[i, 0] = gravity[0]
        acc[i, 1] = gravity[1]
        acc[i, 2] = gravity[2]
