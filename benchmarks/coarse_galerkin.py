"""The analytic Galerkin coarse operator of the implicit viscosity solve (``two_level_check.py --analytic``):
the two-level preconditioner's coarse matrix without applying the operator.  Block Jacobi plus a
Galerkin correction on aggregates of particles (additive two-level Schwarz; Toselli & Widlund 2005,
ch. 3; smoothed-free aggregation as in Vanek, Mandel & Brezina 1996, with piecewise-constant P).

Block Jacobi (``viscosity_herschel_bulkley.block_preconditioner``) sees one particle at a time:
a smooth error -- a whole region of snow moving a little too fast, the error a yielded layer
leaves -- is reduced by a few percent per CG iteration at most, and is what a truncated solve
leaves behind.  The coarse space is the velocities constant on aggregates (the free particles in
cubes of ``edge`` spacings), ``P`` the prolongation, and the preconditioner::

    z = B^-1 r + P A_c^-1 P^T r,      A_c = P^T A P  (3 unknowns per aggregate)

symmetric positive definite for any SPD ``A_c``, so CG keeps its guarantees.  A_c is built
analytically, not by applying the operator: with ``w . A u = sum_i m_i w_i.C_i u_i / dt +
1/2 sum_k V_k eta_k D(u)_k : D(w)_k`` (the two-pass operator is the exact adjoint pair of its
gradient, ``viscosity_herschel_bulkley``), and the gradient at particle k of the indicator of
aggregate a::

    gamma_ka = M_k^-T sum_j (chi_a(j) - chi_a(k)) V_j grad W_kj       (M^-T: the gradient correction)

the blocks are::

    A_c[(a, c), (b, d)] = sum_k V_k eta_k [delta_cd gamma_ka . gamma_kb + gamma_ka,d gamma_kb,c]
                          + delta_ab sum_{k in a} m_k C_k[c, d] / dt

Only particles whose neighbourhood straddles aggregates have a gamma != 0.  The hourglass
control is left out of A_c (it acts on the particle-scale zigzag, which block Jacobi already
handles; a brute-force Galerkin A_c with it gave the same errors, ``benchmarks/two_level_check.py``).
Given rows (object and held particles) are in no aggregate.
"""


import numpy as np
from numba import njit

from snowsim.physics import kernel_correction_bonet1999 as kc

MAX_LOCAL = 27
"""The most aggregates one particle's neighbourhood may touch (a kernel of radius h = 2 spacings
reaches at most 8 cubes of 3 or more spacings; 27 covers any edge >= h)."""


@njit(cache=False)
def _slot(local, gam, nl, a):
    """(the row of aggregate a in local / gam, opened with gam = 0 if new; -1 when full, nl) and the new nl."""
    for t in range(nl):
        if local[t] == a:
            return t, nl
    if nl == local.shape[0]:
        return -1, nl
    local[nl] = a
    gam[nl, 0] = gam[nl, 1] = gam[nl, 2] = 0.0
    return nl, nl + 1


@njit(cache=False)
def coarse_matrix(m, rho, eta, nbr_start, nbr, grad_w, minv, agg, dt, use_ac, ac, out):
    """out = A_c, shape (3 na, 3 na), float64 (module docstring); minv None: no gradient correction."""
    out[:] = 0.0
    local = np.empty(MAX_LOCAL, dtype=np.int64)
    gam = np.empty((MAX_LOCAL, 3))
    for k in range(m.shape[0]):
        ak = agg[k]
        if ak >= 0:  # the mass term
            md = m[k] / dt
            for c in range(3):
                for d in range(3):
                    cd = 1.0 if c == d else 0.0
                    if use_ac:
                        i6 = (0, 1, 2, 1, 3, 4, 2, 4, 5)[3 * c + d]
                        cd = ac[k, i6]
                    out[3 * ak + c, 3 * ak + d] += md * cd
        e = eta[k]
        if e <= 0.0:
            continue
        # the aggregates of k's neighbourhood and sum_{j in a} V_j grad W_kj for each
        nl = 0
        sx = sy = sz = 0.0
        for q in range(nbr_start[k], nbr_start[k + 1]):
            j = nbr[q]
            gx, gy, gz = grad_w[q, 0], grad_w[q, 1], grad_w[q, 2]
            sx += gx
            sy += gy
            sz += gz
            a = agg[j]
            if a < 0:
                continue
            slot, nl = _slot(local, gam, nl, a)
            if slot < 0:
                continue  # more than MAX_LOCAL aggregates: cannot happen for edge >= h
            gam[slot, 0] += gx
            gam[slot, 1] += gy
            gam[slot, 2] += gz
        if ak >= 0:  # - chi_a(k) s_k for k's own aggregate
            slot, nl = _slot(local, gam, nl, ak)
            gam[slot, 0] -= sx
            gam[slot, 1] -= sy
            gam[slot, 2] -= sz
        if minv is not None:
            for t in range(nl):
                gam[t, 0], gam[t, 1], gam[t, 2] = kc.times_minv(minv, k, gam[t, 0], gam[t, 1], gam[t, 2])
        w = m[k] / rho[k] * e
        for t in range(nl):
            a = local[t]
            for u in range(nl):
                b = local[u]
                dot = gam[t, 0] * gam[u, 0] + gam[t, 1] * gam[u, 1] + gam[t, 2] * gam[u, 2]
                if dot == 0.0 and gam[t, 0] == 0.0 and gam[t, 1] == 0.0 and gam[t, 2] == 0.0:
                    continue
                for c in range(3):
                    out[3 * a + c, 3 * b + c] += w * dot
                    for d in range(3):
                        out[3 * a + c, 3 * b + d] += w * gam[t, d] * gam[u, c]
