"""Density, equation of state and pressure force after Müller et al. 2003.

Density by summation (self included), poly6 kernel::

    rho_i = sum_j m_j W_poly6(r_ij, h)

Equation of state (SPEC, Müller eq. 12)::

    p_i = k (rho_i - rho_0),   optionally clamped to p_i >= 0

Pressure force per unit volume (Müller eq. 10, spiky gradient)::

    f_i^p = - sum_j m_j (p_i + p_j) / (2 rho_j) grad W_spiky(x_i - x_j, h) * scale

``scale = 1`` is Müller's formula as printed.  In the bulk it estimates
``grad p / 2`` (the p_i term sums to ~0), so the column stands at twice the
hydrostatic pressure.  ``scale = 2`` (the default variant ``"symmetric"``) is
the symmetric form ``sum_j V_j (p_i + p_j) grad W_ij`` that estimates
``grad p``; see docs/physics.md.  Both conserve linear momentum exactly: the
pair term m_i m_j (p_i + p_j) / (2 rho_i rho_j) grad W_ij is antisymmetric.

Gravity ``f_i^g = rho_i g`` is added as the acceleration ``g``.
"""

from numba import njit, prange

from . import FASTMATH
from .sph_kernels_mueller2003 import w_poly6

PRESSURE_FORMS = {
    "symmetric": 2.0,  # sum_j V_j (p_i + p_j) grad W: consistent estimate of grad p
    "mueller2003": 1.0,  # Müller 2003 eq. (10) as printed: estimates grad p / 2 in the bulk
}
"""Müller's pressure-force variants by scene name -> scale of his sum (the default force,
"conservative", is ``pressure_conservative``'s and has no scale)."""


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def density_summation(x, m, nbr_start, nbr, h2, poly6_coef, rho):
    """rho[i] = sum_j m_j W_poly6(|x_i - x_j|, h) [kg/m^3]."""
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        acc = 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            dz = zi - x[j, 2]
            acc += m[j] * w_poly6(dx * dx + dy * dy + dz * dz, h2, poly6_coef)
        rho[i] = acc


@njit(cache=True)
def equation_of_state(rho, rho0, stiffness, clamp_negative, p):
    """p[i] = k (rho_i - rho_0) [Pa], clamped at 0 when clamp_negative."""
    for i in range(rho.shape[0]):
        pi = stiffness * (rho[i] - rho0)
        if clamp_negative and pi < 0.0:
            pi = 0.0
        p[i] = pi


@njit(parallel=True, cache=True)
def pressure_gravity_acceleration(rho, p, nbr_start, nbr, grad_w, scale, gravity, acc):
    """acc[i] = f_i^p / rho_i + g [m/s^2] (overwrites acc).

    grad_w[k] = V_j grad W_ij, so m_j (p_i + p_j) / (2 rho_j) grad W_ij = (p_i + p_j) / 2 grad_w[k].
    """
    for i in prange(rho.shape[0]):
        pi = p[i]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            c = -0.5 * (pi + p[nbr[k]])
            fx += c * grad_w[k, 0]
            fy += c * grad_w[k, 1]
            fz += c * grad_w[k, 2]
        inv = scale / rho[i]
        acc[i, 0] = fx * inv + gravity[0]
        acc[i, 1] = fy * inv + gravity[1]
        acc[i, 2] = fz * inv + gravity[2]
