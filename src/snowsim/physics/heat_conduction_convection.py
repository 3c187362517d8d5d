"""Heat: conduction between all particles, eq. (9), and convection with the air, eq. (10).

Conduction (SPH Laplacian with the viscosity kernel of Müller 2003, radius l)::

    dT_i/dt = sum_j (k_i + k_j)/2 V_j (T_j - T_i) lap W_visc(r_ij, l),   V_j = m_j / rho_j

k acts as a diffusivity [m^2/s]: for T = |x|^2 the kernel's second moment gives
lap T = 6 exactly in the continuum.  The pair term V_i V_j (k_i + k_j)/2 L_ij
(T_j - T_i) is antisymmetric, so sum_i V_i T_i is conserved by conduction.

Convection (surface particles only)::

    dT_i/dt = c A o_i (T_e - T_i),   A = pi s^2 (surface of a sphere of diameter s)

Exposure o_i (fraction of the particle open to the air) from the kernel fill
deficit ``f_i = 1 - rho_i / rho_0`` (the share of the kernel not covered by
matter), mapped piecewise linearly through three calibration points:

* ``f_0 = EXPOSURE_DEADBAND`` -> o = 0 (the slight deficit of disordered or
  rounded interior particles does not count as air),
* ``f_flat`` -> o = 1/2: the deficit of the top layer of a cubic lattice (a flat
  free surface), computed from the lattice sum (``sph_kernels_mueller2003.flat_surface_density``),
* ``f_lone = 1 - m W_poly6(0) / rho_0`` -> o = 1: a lone particle,

clamped to [0, 1].  A particle deep in snow or in a body has o = 0, a lone
particle o = 1, a particle on a flat free surface 1/2 (tested).  The density includes the walls'
ghost lattice, so snow lying against a wall is not exposed there.
"""

import math

from numba import njit, prange

from . import FASTMATH
from .sph_kernels_mueller2003 import flat_surface_density, poly6_coef, visc_laplacian

EXPOSURE_DEADBAND = 0.02
"""Kernel-fill deficit (fraction of rho_0) below which a particle counts as not exposed."""


def exposure_calibration(spacing: float, h: float, mass: float, rho0: float) -> tuple[float, float]:
    """(f_flat, f_lone): the kernel-fill deficits of a flat lattice surface and of a lone particle."""
    f_flat = 1.0 - flat_surface_density(spacing, h, mass) / rho0
    f_lone = 1.0 - mass * poly6_coef(h) * h**6 / rho0
    return f_flat, f_lone


@njit(inline="always", cache=True)
def exposure_fraction(f, f_flat, f_lone):
    """o from the kernel-fill deficit f: 0 at the dead band, 1/2 at f_flat, 1 at f_lone."""
    f0 = EXPOSURE_DEADBAND
    if f <= f0:
        return 0.0
    if f <= f_flat:
        return 0.5 * (f - f0) / (f_flat - f0)
    return min(0.5 + 0.5 * (f - f_flat) / (f_lone - f_flat), 1.0)


@njit(inline="always", cache=True)
def conduction_sum(i, x, m, rho, T, coef, nbr_start, nbr, l, lap_coef):
    """sum_j (c_i + c_j)/2 V_j (T_j - T_i) lap W_visc(r_ij, l) over i's neighbours within l, V_j = m_j / rho_j:
    eq. (9) with the pair coefficient c (a diffusivity [m^2/s] here, a conductivity in
    ``phase_change_enthalpy``)."""
    l2 = l * l
    xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
    ti, ci = T[i], coef[i]
    acc = 0.0
    for k in range(nbr_start[i], nbr_start[i + 1]):
        j = nbr[k]
        dx = xi - x[j, 0]
        dy = yi - x[j, 1]
        dz = zi - x[j, 2]
        r2 = dx * dx + dy * dy + dz * dz
        if r2 < l2:  # the heat kernel's support, tested before the square root
            r = math.sqrt(r2)
            acc += 0.5 * (ci + coef[j]) * m[j] / rho[j] * (T[j] - ti) * visc_laplacian(r, l, lap_coef)
    return acc


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def heat_rate(x, m, rho, T, k_cond, nbr_start, nbr, l, lap_coef, rho0, f_flat, f_lone, conv_rate, t_air,
              exposure, dTdt):
    """dTdt[i] = conduction (9) + convection (10) [K/s]; exposure[i] = o_i.

    f_flat, f_lone: kernel-fill deficits of a flat surface and a lone particle;
    conv_rate: c A [1/s]; t_air: T_e [°C].
    """
    for i in prange(x.shape[0]):
        ti = T[i]
        acc = conduction_sum(i, x, m, rho, T, k_cond, nbr_start, nbr, l, lap_coef)
        o = exposure_fraction(1.0 - rho[i] / rho0, f_flat, f_lone)
        exposure[i] = o
        dTdt[i] = acc + conv_rate * o * (t_air - ti)


@njit(cache=True)
def integrate_temperature(T, dTdt, dt):
    """T += dt dT/dt (explicit Euler)."""
    for i in range(T.shape[0]):
        T[i] += dt * dTdt[i]


def air_temperature(curve, constant, t):
    """T_e at time t: piecewise linear through ``curve`` ([[t, T], ...]), held at its ends;
    the constant when the curve is empty."""
    if not curve:
        return constant
    if t <= curve[0][0]:
        return curve[0][1]
    for (t0, y0), (t1, y1) in zip(curve, curve[1:], strict=False):
        if t <= t1:
            return y0 + (y1 - y0) * (t - t0) / (t1 - t0)
    return curve[-1][1]
