"""Hourglass control of the two-pass viscous operator (after Ganzenmüller 2015, Comput. Struct. 150),
with the central pair form of Monaghan (2005, Rep. Prog. Phys. 68, eq. 6.19-6.21).

The paper's viscous force is two SPH passes: the velocity gradient (eq. 6) and
the divergence of the stress built from it (eq. 3, ``viscosity_herschel_bulkley``).
That operator has a null mode: a velocity that alternates from one particle
layer to the next (a 2-spacing zigzag) has a zero SPH gradient on the lattice,
so it carries no stress and nothing damps it (measured at h = 2 spacings: the
two-pass response to it is 2e-7 of the grid Laplacian's).  Sheared snow feeds
that mode: in a channel the layers slide in pairs and the flow runs at twice its
speed (tests/test_viscous_operator.py, docs/physics.md#viscous-operator).

Monaghan's pair form damps it: central pair forces with the stiffness

    k_ij = 5 V_i V_j (eta_i + eta_j) |W'(r)| / (r (r^2 + eps^2)),   eps^2 = 0.01 h^2

(its continuum limit for a constant eta is ``(eta/rho)(lap v + 2 grad div v)``;
5 is Monaghan's ``xi / 2 = d + 2`` in 3-D).  Used alone it reads a lattice shear
at 0.65 of the continuum (its nearest neighbours see no normal strain in a
shear).  Hourglass control applies it only to what the gradient does not explain:
per pair the normal relative velocity less the gradients' prediction,

    q_ij = v_ij . x_ij - x_ij . (G_i + G_j) x_ij / 2,      v_ij = v_i - v_j,  x_ij = x_i - x_j,

which is 0 for any field G represents exactly (linear, and quadratic on a
symmetric neighbourhood), with the dissipation ``Phi = (beta/4) sum_ij k_ij q_ij^2``.
The force ``-dPhi/dv`` damps the zigzag at 0.65 beta of a grid Laplacian and
leaves the smooth flow alone (with the kernel-gradient correction,
``kernel_correction_bonet1999``, the lattice reads a Poiseuille profile at 0.997
against 1.000 without the control).  As a sum of squares it is symmetric
positive semi-definite, so the implicit solve keeps its conjugate gradients, and
it conserves linear momentum.

grad_w: ``V_j grad W_ij`` per neighbour pair, snow-object pairs zeroed
(``sph_kernels_mueller2003.pair_gradients(..., split=True)``), as the two-pass
operator reads it.
"""

import numpy as np
from numba import njit, prange

from . import FASTMATH
from .kernel_correction_bonet1999 import store_corrected

XI_HALF = 5.0
"""Monaghan's xi / 2 = d + 2 in three dimensions: the pair form's factor for div(2 eta D)."""

EPS2_OF_H2 = 0.01
"""eps^2 / h^2 in the pair form's denominator (keeps it finite for particles that nearly touch)."""


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def hourglass_stress(x, eta, v, strain, held, nbr_start, nbr, grad_w, eps2, beta, tau, f_out, corrected, minv, p):
    """The pair form applied to what the velocity gradient does not explain (hourglass control):
    the zigzag damping of the two-pass operator without its lattice bias.

    Per pair, the normal relative velocity less its part that the gradients predict::

        q_ij = v_ij . x_ij - x_ij . (G_i + G_j) x_ij / 2     (0 for any field the gradient G
                                                                 represents exactly, linear or quadratic)

    and the dissipation ``Phi = (beta/4) sum_ij k_ij q_ij^2`` with the pair form's stiffness
    ``k_ij = 5 V_i V_j (eta_i + eta_j) |W'| / (r (r^2 + eps^2))``.  Its force ``-dPhi/dv`` is a direct
    pair part, written here (f_out, a force density [N/m^3]), and a part through G: the stress divergence (the
    gradient's negative adjoint, plain or corrected) of ``-1/2 sum_j beta k_ij q_ij x_ij (x) x_ij / V_i
    = +1/2 sum_j c_ij x_ij (x) grad_w_ij``, with ``c_ij = 5 beta (eta_i + eta_j) q_ij / (r^2 + eps^2)``.
    The operator stays symmetric positive semi-definite (a sum of squares).

    strain: the rate of strain D = G + G^T the stress is built from, (xx, yy, zz, xy, xz, yz)
    (``viscosity_herschel_bulkley.strain_rate``); x . G x = x . D x / 2 needs only it.  The stress
    written is eta_i D_i plus the control's part through G: to tau ((n, 6), as ``viscous_stress``),
    or with ``corrected`` as P_i = tau_i M_i^-T to p ((n, 9), ``kernel_correction_bonet1999.corrected_stress``
    fused here; tau is then not written).
    held (int8, 1: a held particle, ``stages.hold``; None: there are none): pairs with a held
    particle carry no control.  The held particles' extended velocity (``wall_noslip_adami2012``) is
    a mirror of the free flow's kernel average, not its linear continuation, so any gradient's
    prediction misses it and the control would grip the flow: the first layers of a channel ran
    37 % slow with the held particle's gradient and 14 % with the free one's alone; without the
    pairs, 3 % (the profile's RMS error 5.0 -> 2.9 %).
    """
    # constants in the state's precision: with float32 arithmetic and the held test pruned this loop
    # runs 1.37x faster than in float64 with a run-time held test (1 thread, 2,197 particles, measured)
    k3 = np.zeros(3, dtype=v.dtype)
    k3[0] = 0.25
    k3[1] = 0.5
    k3[2] = eps2
    quarter, half, e2 = k3[0], k3[1], k3[2]
    zero = quarter - quarter
    cb = beta * XI_HALF
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        ux, uy, uz = v[i, 0], v[i, 1], v[i, 2]
        s0, s1, s2, s3, s4, s5 = strain[i, 0], strain[i, 1], strain[i, 2], strain[i, 3], strain[i, 4], strain[i, 5]
        ei = eta[i]
        fx = fy = fz = zero
        t0 = t1 = t2 = t3 = t4 = t5 = zero
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            dz = zi - x[j, 2]
            # x . (G_i + G_j) x / 2 = (x . (D_i + D_j) x) / 4
            pred = (quarter * ((s0 + strain[j, 0]) * dx * dx + (s1 + strain[j, 1]) * dy * dy
                               + (s2 + strain[j, 2]) * dz * dz)
                    + half * ((s3 + strain[j, 3]) * dx * dy + (s4 + strain[j, 4]) * dx * dz
                              + (s5 + strain[j, 5]) * dy * dz))
            q = (ux - v[j, 0]) * dx + (uy - v[j, 1]) * dy + (uz - v[j, 2]) * dz - pred
            c = (ei + eta[j]) * q / (dx * dx + dy * dy + dz * dz + e2)
            if held is not None:  # pruned at compile time when there are no held particles
                if held[i] != 0 or held[j] != 0:  # no control across a held particle
                    c = zero
            gx, gy, gz = grad_w[k, 0], grad_w[k, 1], grad_w[k, 2]
            fx += c * gx
            fy += c * gy
            fz += c * gz
            t0 += c * dx * gx
            t1 += c * dy * gy
            t2 += c * dz * gz
            t3 += c * dx * gy
            t4 += c * dx * gz
            t5 += c * dy * gz
        f_out[i, 0] = cb * fx
        f_out[i, 1] = cb * fy
        f_out[i, 2] = cb * fz
        h = 0.5 * cb
        r00 = ei * s0 + h * t0
        r11 = ei * s1 + h * t1
        r22 = ei * s2 + h * t2
        r01 = ei * s3 + h * t3
        r02 = ei * s4 + h * t4
        r12 = ei * s5 + h * t5
        if corrected:
            store_corrected(p, i, minv, r00, r11, r22, r01, r02, r12)
        else:
            tau[i, 0], tau[i, 1], tau[i, 2], tau[i, 3], tau[i, 4], tau[i, 5] = r00, r11, r22, r01, r02, r12
