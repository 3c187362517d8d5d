"""Kernel-gradient correction (Bonet & Lok 1999, CMAME 180, eq. 45-48) for the viscous stress.

The SPH gradient (eq. 6) of a linear field ``v = A x`` is ``A M_i``, not ``A``::

    M_i = sum_j (x_j - x_i) (x) V_j grad W_ij          (M_i = I in the continuum)

On the cubic lattice at h = 2 spacings ``M_i`` is about 0.95 I, so the two-pass
viscous operator (gradient, then the divergence of the stress) reads every
stress at about 0.90 (a shear flow's viscous force, a yield stress), and less
near a surface.  The corrected gradient ``L~_i = L_i M_i^-1`` is exact for
linear fields; the divergence is its exact negative adjoint in the V-weighted
inner product, so the operator stays symmetric and dissipative::

    f_i = sum_j (P_i + P_j) V_j grad W_ij,    P_i = tau_i M_i^-T

(``viscosity_herschel_bulkley.tensor_divergence_acceleration``; P is not
symmetric).  A particle whose M is nearly singular (a few neighbours on one
side) keeps the plain gradient.
"""

from numba import njit, prange

from . import FASTMATH

DET_FLOOR = 0.05
"""det(M_i) below this (1 in the continuum): the particle keeps M_i^-1 = I."""


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def correction_matrices(x, nbr_start, nbr, grad_w, minv):
    """minv[i] = M_i^-1, row-major 3x3 as 9, M_i = sum_j (x_j - x_i) (x) grad_w[k] (grad_w = V_j grad W_ij)."""
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        m00 = m01 = m02 = m10 = m11 = m12 = m20 = m21 = m22 = 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = x[j, 0] - xi
            dy = x[j, 1] - yi
            dz = x[j, 2] - zi
            gx, gy, gz = grad_w[k, 0], grad_w[k, 1], grad_w[k, 2]
            m00 += dx * gx
            m01 += dx * gy
            m02 += dx * gz
            m10 += dy * gx
            m11 += dy * gy
            m12 += dy * gz
            m20 += dz * gx
            m21 += dz * gy
            m22 += dz * gz
        c00 = m11 * m22 - m12 * m21
        c01 = m02 * m21 - m01 * m22
        c02 = m01 * m12 - m02 * m11
        det = m00 * c00 + m10 * c01 + m20 * c02
        if det < DET_FLOOR:
            for a in range(9):
                minv[i, a] = 0.0
            minv[i, 0] = minv[i, 4] = minv[i, 8] = 1.0
            continue
        inv = 1.0 / det
        minv[i, 0] = c00 * inv
        minv[i, 1] = c01 * inv
        minv[i, 2] = c02 * inv
        minv[i, 3] = (m12 * m20 - m10 * m22) * inv
        minv[i, 4] = (m00 * m22 - m02 * m20) * inv
        minv[i, 5] = (m02 * m10 - m00 * m12) * inv
        minv[i, 6] = (m10 * m21 - m11 * m20) * inv
        minv[i, 7] = (m01 * m20 - m00 * m21) * inv
        minv[i, 8] = (m00 * m11 - m01 * m10) * inv


@njit(inline="always", cache=True)
def times_minv(minv, i, a0, a1, a2):
    """The row vector (a0, a1, a2) times M_i^-1 (minv[i], row-major 3x3 as 9)."""
    return (a0 * minv[i, 0] + a1 * minv[i, 3] + a2 * minv[i, 6],
            a0 * minv[i, 1] + a1 * minv[i, 4] + a2 * minv[i, 7],
            a0 * minv[i, 2] + a1 * minv[i, 5] + a2 * minv[i, 8])


@njit(inline="always", cache=True)
def pair_corrected_gradient(minv, i, j, gx, gy, gz, half):
    """(M_i^-T + M_j^-T) g / 2 for the pair gradient g = V_j grad W_ij: the gradient vector with
    which a neighbour's velocity enters the corrected gradients of i and j (for the implicit
    operator's diagonal block, ``viscosity_herschel_bulkley.block_preconditioner``); half: 1/2 in
    the precision to compute in."""
    return (half * ((minv[i, 0] + minv[j, 0]) * gx + (minv[i, 3] + minv[j, 3]) * gy + (minv[i, 6] + minv[j, 6]) * gz),
            half * ((minv[i, 1] + minv[j, 1]) * gx + (minv[i, 4] + minv[j, 4]) * gy + (minv[i, 7] + minv[j, 7]) * gz),
            half * ((minv[i, 2] + minv[j, 2]) * gx + (minv[i, 5] + minv[j, 5]) * gy + (minv[i, 8] + minv[j, 8]) * gz))


@njit(inline="always", cache=True)
def store_corrected(p, i, minv, t00, t11, t22, t01, t02, t12):
    """p[i] = tau M_i^-T, row-major 3x3 as 9, for the symmetric tau (xx, yy, zz, xy, xz, yz) [Pa]."""
    for b in range(3):  # (M^-T)[c, b] = minv[b, c]
        c0, c1, c2 = minv[i, 3 * b], minv[i, 3 * b + 1], minv[i, 3 * b + 2]
        p[i, b] = t00 * c0 + t01 * c1 + t02 * c2
        p[i, 3 + b] = t01 * c0 + t11 * c1 + t12 * c2
        p[i, 6 + b] = t02 * c0 + t12 * c1 + t22 * c2


@njit(parallel=True, cache=True)
def corrected_stress(tau, minv, p):
    """p[i] = tau_i M_i^-T, row-major 3x3 as 9 (tau: xx, yy, zz, xy, xz, yz) [Pa]."""
    for i in prange(tau.shape[0]):
        store_corrected(p, i, minv, tau[i, 0], tau[i, 1], tau[i, 2], tau[i, 3], tau[i, 4], tau[i, 5])
