"""Pieces shared by the two backward-Euler pressure systems (``pressure_implicit_euler``: Müller's
force, ``pressure_conservative``: the energy-conserving one): their per-particle pair sums and
the relaxed, projected Jacobi update (IISPH: Ihmsen et al. 2014, eq. 13)."""

from numba import njit

from . import OBJECT
from .sym3 import sym3_quad


@njit(inline="always", cache=True)
def pair_sums(i, v, m, phase, minv, nbr_start, nbr, w, div, sx, sy, sz):
    """For particle i and the per-pair gradients w[k] (pair k = (i, j)), added to the given starts
    div, (sx, sy, sz): (div + sum_j (v_i - v_j) . w_ij, s + sum_j w_ij as three numbers,
    sum_j w_ij . M_j w_ij / m_j over snow neighbours j)."""
    vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
    s2 = 0.0
    for k in range(nbr_start[i], nbr_start[i + 1]):
        j = nbr[k]
        wx, wy, wz = w[k, 0], w[k, 1], w[k, 2]
        div += (vx - v[j, 0]) * wx + (vy - v[j, 1]) * wy + (vz - v[j, 2]) * wz
        sx += wx
        sy += wy
        sz += wz
        if phase[j] != OBJECT:
            s2 += sym3_quad(minv, j, wx, wy, wz) / m[j]
    return div, sx, sy, sz, s2


@njit(inline="always", cache=True)
def projected_update(p_i, r, d_i, omega, clamp):
    """(p_new, active): p_new = p_i + omega r / d_i, clamped at 0 when ``clamp``; a particle clamped
    at 0 with r <= 0 is expanding (no tension to find there) and not active (active = 0)."""
    pn = p_i + omega * r / d_i
    active = 1
    if clamp and pn <= 0.0:
        pn = 0.0
        if r <= 0.0:
            active = 0
    return pn, active
