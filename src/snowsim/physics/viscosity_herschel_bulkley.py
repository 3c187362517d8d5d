"""Herschel-Bulkley viscosity, paper eq. (3)-(6), with named yield models.

Velocity gradient, eq. (6) (SPH gradient of v, spiky kernel)::

    (grad v)_i[a, b] = sum_j V_j (v_j - v_i)[a] (grad W_ij)[b],   V_j = m_j / rho_j

Rate of strain D = grad v + grad v^T (= 2 S of eq. 5), shear rate
``gamma = sqrt(D:D / 2)`` (equal to dv_x/dy in simple shear), stress
``tau = eta_eff(gamma) D`` with the effective viscosity of the yield model:

* ``papanastasiou`` (default, Papanastasiou 1987)::

      eta = mu gamma^(n-1) + tau_0 (1 - exp(-m gamma)) / gamma

* ``biviscous``: ``eta = mu gamma^(n-1) + tau_0 / gamma`` (plain Herschel-Bulkley)
* ``paper``: eq. (4) read literally: ``eta = mu gamma^(n-1) + tau_0 / gamma``
  where the material has yielded (``mu gamma^n > tau_0``), else ``eta = 0``
  (no stress at all below yield: unyielded snow flows inviscidly).

Every model is capped, ``eta <= eta_max``, so the operator stays bounded.  With
this convention mu [Pa s^n], n and tau_0 [Pa] are the rheometer values: in
simple shear |tau| = mu gamma^n + tau_0 above yield.

Stress divergence, eq. (3), symmetrised like the pressure force::

    f_i = sum_j V_j (tau_i + tau_j) . grad W_ij           [N/m^3]

This is the exact negative adjoint of the gradient (6) in the V-weighted inner
product, so sum_i V_i f_i . v_i = -1/2 sum_i V_i eta_i D_i:D_i <= 0 (it only
dissipates) and the pair forces are antisymmetric (linear momentum conserved).
Eq. (3) as printed has (tau_i + tau_j)/2, which estimates div(tau)/2; we drop
the 1/2 so that mu means what it means in a rheometer (docs/physics.md).

Time integration: explicit (time step limited by eta) or backward Euler,
``(m_i/dt) v_i - V_i f_i(v) = (m_i/dt) v*_i`` with eta lagged from the start of
the step, solved by Jacobi-preconditioned conjugate gradients: the operator is
symmetric positive definite, so the solve converges for any eta and dt.
"""

import math

import numpy as np
from numba import njit, prange

from . import FASTMATH
from . import kernel_correction_bonet1999 as kc
from . import viscosity_hourglass_ganzenmuller2015 as hg
from .integrator_symplectic_euler import dirichlet_rows, zero_rows
from .sym3 import add_isotropic_outer, scaled_or_identity, store6, sym3_apply, sym3_inverse
from .viscosity_hourglass_ganzenmuller2015 import XI_HALF

REFERENCE_STEPS = 8
"""How many steps the implicit solve may measure its tolerance against the residual at v* of an
earlier step instead of its own (``ImplicitViscosity.solve``, ``reference``): in a steady flow
that residual moves by a few per cent a step (heat-drop at rest: 4.1-4.9e2, 25 steps), and not
measuring it saves one operator application of the 4-8 of a quiet step."""

REFERENCE_WARM = 0.01
"""The warm start's residual (r.z) must be below this share of the reference for the step to count
as steady (heat-drop at rest: 0.5-2e-4; right after the impact, where the warm start still wins
but the flow changes, 0.01-0.3): the start from v*, whose residual is about the reference, would
not win, and only the reference was needed from it."""

REFERENCE_DT = 0.05
"""... and dt within this share of the reference's (the residual at v* changes with dt)."""

GAMMA_FLOOR = 1e-12
"""Shear rates below this [1/s] are treated as this (avoids 0/0)."""


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def velocity_gradient(v, nbr_start, nbr, grad_w, gradv, minv=None):
    """gradv[i] = (grad v)_i = sum_j (v_j - v_i) (x) V_j grad W_ij, row-major 3x3 as 9 [1/s], eq. (6);
    with minv ((n, 9), ``kernel_correction_bonet1999.correction_matrices``) the corrected gradient
    (grad v)_i M_i^-1.

    grad_w: V_j grad W_ij per neighbour pair (``sph_kernels_mueller2003.pair_gradients``),
    with snow-object pairs zeroed (``pair_gradients(..., split=True)``) when there are
    bodies: viscosity acts within the snow only, so a body is a free-slip
    boundary for it (tangential grip is the Bell friction, adhesion is
    sintering; a viscous no-slip would glue any snow to any body).
    """
    zero = np.zeros(1, dtype=v.dtype)[0]  # accumulate in the state's precision (float32: 1.65x faster, measured)
    for i in prange(v.shape[0]):
        ux, uy, uz = v[i, 0], v[i, 1], v[i, 2]
        g00 = zero
        g01 = zero
        g02 = zero
        g10 = zero
        g11 = zero
        g12 = zero
        g20 = zero
        g21 = zero
        g22 = zero
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            gx = grad_w[k, 0]
            gy = grad_w[k, 1]
            gz = grad_w[k, 2]
            wx = v[j, 0] - ux
            wy = v[j, 1] - uy
            wz = v[j, 2] - uz
            g00 += wx * gx
            g01 += wx * gy
            g02 += wx * gz
            g10 += wy * gx
            g11 += wy * gy
            g12 += wy * gz
            g20 += wz * gx
            g21 += wz * gy
            g22 += wz * gz
        if minv is not None:
            g00, g01, g02 = kc.times_minv(minv, i, g00, g01, g02)
            g10, g11, g12 = kc.times_minv(minv, i, g10, g11, g12)
            g20, g21, g22 = kc.times_minv(minv, i, g20, g21, g22)
        gradv[i, 0] = g00
        gradv[i, 1] = g01
        gradv[i, 2] = g02
        gradv[i, 3] = g10
        gradv[i, 4] = g11
        gradv[i, 5] = g12
        gradv[i, 6] = g20
        gradv[i, 7] = g21
        gradv[i, 8] = g22


@njit(inline="always", cache=True)
def shear_rate(g):
    """gamma = sqrt(D':D' / 2) with D = G + G^T and D' = D - tr(D) I / 3 its deviatoric part, for one
    flattened 3x3 G [1/s]: the von Mises measure of the shear rate (docs/physics.md, "Stress
    convention").  The volumetric rate tr(D) / 2 = div v is left out: the weakly compressible
    snow's acoustic breathing is not shear and must not yield it (with the full D a Bingham block
    crept, the faster the finer the particles)."""
    third = (g[0] + g[4] + g[8]) * (2.0 / 3.0)  # tr(D) / 3
    dxx = 2.0 * g[0] - third
    dyy = 2.0 * g[4] - third
    dzz = 2.0 * g[8] - third
    dxy = g[1] + g[3]
    dxz = g[2] + g[6]
    dyz = g[5] + g[7]
    dd = dxx * dxx + dyy * dyy + dzz * dzz + 2.0 * (dxy * dxy + dxz * dxz + dyz * dyz)
    return math.sqrt(0.5 * dd)


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def kernel_average_gradient(x, phase, nbr_start, nbr, h2, gradv, out):
    """out[i] = sum_j W_ij G_j / sum_j W_ij over the neighbours j of i's own phase (self included),
    W = (h^2 - r^2)^3 (poly6 up to its constant; a Shepard average) [1/s].

    The velocity gradient the yield law reads with ``snow.viscosity.shear_rate =
    "kernel_average"``: particle-scale noise in G cancels in the tensor average (it would not
    in the magnitude gamma), so eta = tau_0 / gamma is not lowered by it (docs/physics.md,
    "Does the yield stress hold?").  A constant G is kept exactly.  Summed in the state's
    precision, as the operator's pair loops are, with W scaled by h^-6 (no float32 underflow).
    """
    k2 = np.zeros(2, dtype=gradv.dtype)
    k2[0] = 1.0 / h2
    k2[1] = 1.0
    ih2, one = k2[0], k2[1]
    zero = one - one
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        g0 = g1 = g2 = g3 = g4 = g5 = g6 = g7 = g8 = zero
        wsum = zero
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            if phase[j] != phase[i]:
                continue
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            dz = zi - x[j, 2]
            d = one - (dx * dx + dy * dy + dz * dz) * ih2
            if d <= zero:
                continue
            w = d * d * d
            wsum += w
            g0 += w * gradv[j, 0]
            g1 += w * gradv[j, 1]
            g2 += w * gradv[j, 2]
            g3 += w * gradv[j, 3]
            g4 += w * gradv[j, 4]
            g5 += w * gradv[j, 5]
            g6 += w * gradv[j, 6]
            g7 += w * gradv[j, 7]
            g8 += w * gradv[j, 8]
        if wsum > zero:
            inv = one / wsum
            out[i, 0] = g0 * inv
            out[i, 1] = g1 * inv
            out[i, 2] = g2 * inv
            out[i, 3] = g3 * inv
            out[i, 4] = g4 * inv
            out[i, 5] = g5 * inv
            out[i, 6] = g6 * inv
            out[i, 7] = g7 * inv
            out[i, 8] = g8 * inv
        else:
            for c in range(9):
                out[i, c] = gradv[i, c]


@njit(parallel=True, cache=True)
def eta_papanastasiou(gradv, mu, n, tau0, m_reg, eta_max, eta):
    """eta = mu gamma^(n-1) + tau_0 (1 - e^(-m gamma)) / gamma, capped [Pa s]."""
    for i in prange(gradv.shape[0]):
        gam = max(shear_rate(gradv[i]), GAMMA_FLOOR)
        e = mu * gam ** (n - 1.0) + tau0 * (-math.expm1(-m_reg * gam)) / gam
        eta[i] = min(e, eta_max)


@njit(parallel=True, cache=True)
def eta_biviscous(gradv, mu, n, tau0, m_reg, eta_max, eta):
    """eta = min(mu gamma^(n-1) + tau_0 / gamma, eta_max) [Pa s] (m_reg unused)."""
    for i in prange(gradv.shape[0]):
        gam = max(shear_rate(gradv[i]), GAMMA_FLOOR)
        eta[i] = min(mu * gam ** (n - 1.0) + tau0 / gam, eta_max)


@njit(parallel=True, cache=True)
def eta_paper(gradv, mu, n, tau0, m_reg, eta_max, eta):
    """Literal eq. (4): HB viscosity where mu gamma^n > tau_0, else 0 [Pa s]."""
    for i in prange(gradv.shape[0]):
        gam = max(shear_rate(gradv[i]), GAMMA_FLOOR)
        if mu * gam**n > tau0:
            eta[i] = min(mu * gam ** (n - 1.0) + tau0 / gam, eta_max)
        else:
            eta[i] = 0.0


YIELD_MODELS = {
    "papanastasiou": eta_papanastasiou,
    "biviscous": eta_biviscous,
    "paper": eta_paper,
}
"""Yield models by scene name -> effective-viscosity kernel."""


@njit(parallel=True, cache=True)
def viscous_stress(gradv, eta, tau):
    """tau[i] = eta_i (G + G^T) as (xx, yy, zz, xy, xz, yz) [Pa]."""
    for i in prange(gradv.shape[0]):
        g = gradv[i]
        e = eta[i]
        tau[i, 0] = 2.0 * e * g[0]
        tau[i, 1] = 2.0 * e * g[4]
        tau[i, 2] = 2.0 * e * g[8]
        tau[i, 3] = e * (g[1] + g[3])
        tau[i, 4] = e * (g[2] + g[6])
        tau[i, 5] = e * (g[5] + g[7])


@njit(parallel=True, cache=True)
def strain_rate(gradv, strain):
    """strain[i] = D_i = G + G^T as (xx, yy, zz, xy, xz, yz) [1/s] (the hourglass control's input;
    ``viscous_stress`` is eta times it)."""
    for i in prange(gradv.shape[0]):
        g = gradv[i]
        strain[i, 0], strain[i, 1], strain[i, 2] = 2.0 * g[0], 2.0 * g[4], 2.0 * g[8]
        strain[i, 3], strain[i, 4], strain[i, 5] = g[1] + g[3], g[2] + g[6], g[5] + g[7]


@njit(inline="always", cache=True)
def store_acceleration(out, i, rho, fx, fy, fz, f_add):
    """out[i] = (f + f_add[i]) / rho_i [m/s^2] for the force density f [N/m^3] (f_add None: none)."""
    if f_add is not None:
        fx += f_add[i, 0]
        fy += f_add[i, 1]
        fz += f_add[i, 2]
    inv = 1.0 / rho[i]
    out[i, 0] = fx * inv
    out[i, 1] = fy * inv
    out[i, 2] = fz * inv


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def stress_divergence_acceleration(rho, tau, nbr_start, nbr, grad_w, out, f_add=None):
    """out[i] = f_i / rho_i with f_i = sum_j (tau_i + tau_j) . V_j grad W_ij [m/s^2]
    (grad_w as in ``velocity_gradient``), plus f_add[i] / rho_i if given
    (f_add: a force density [N/m^3])."""
    zero = np.zeros(1, dtype=tau.dtype)[0]  # accumulate in the state's precision
    for i in prange(rho.shape[0]):
        txx, tyy, tzz, txy, txz, tyz = tau[i, 0], tau[i, 1], tau[i, 2], tau[i, 3], tau[i, 4], tau[i, 5]
        fx = zero
        fy = zero
        fz = zero
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            gx = grad_w[k, 0]
            gy = grad_w[k, 1]
            gz = grad_w[k, 2]
            sxx = txx + tau[j, 0]
            syy = tyy + tau[j, 1]
            szz = tzz + tau[j, 2]
            sxy = txy + tau[j, 3]
            sxz = txz + tau[j, 4]
            syz = tyz + tau[j, 5]
            fx += sxx * gx + sxy * gy + sxz * gz
            fy += sxy * gx + syy * gy + syz * gz
            fz += sxz * gx + syz * gy + szz * gz
        store_acceleration(out, i, rho, fx, fy, fz, f_add)


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def tensor_divergence_acceleration(rho, p, nbr_start, nbr, grad_w, out, f_add=None):
    """out[i] = sum_j (P_i + P_j) . V_j grad W_ij / rho_i [m/s^2], P row-major 3x3 as 9 (the corrected
    stress tau M^-T, ``kernel_correction_bonet1999``), plus f_add[i] / rho_i if given."""
    zero = np.zeros(1, dtype=p.dtype)[0]
    for i in prange(rho.shape[0]):
        fx = zero
        fy = zero
        fz = zero
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            gx, gy, gz = grad_w[k, 0], grad_w[k, 1], grad_w[k, 2]
            fx += (p[i, 0] + p[j, 0]) * gx + (p[i, 1] + p[j, 1]) * gy + (p[i, 2] + p[j, 2]) * gz
            fy += (p[i, 3] + p[j, 3]) * gx + (p[i, 4] + p[j, 4]) * gy + (p[i, 5] + p[j, 5]) * gz
            fz += (p[i, 6] + p[j, 6]) * gx + (p[i, 7] + p[j, 7]) * gy + (p[i, 8] + p[j, 8]) * gz
        store_acceleration(out, i, rho, fx, fy, fz, f_add)


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def block_preconditioner(m, rho, eta, nbr_start, nbr, grad_w, dt, use_ac, ac, pinv, minv, x, eps2, beta):
    """pinv[i] = B_i^-1 (xx, xy, xz, yy, yz, zz), B_i the approximate 3x3 diagonal block of the
    implicit operator, for block-Jacobi preconditioning [s/kg]::

        B_i = (m_i/dt) C_i + V_i^2 sum_j (eta_i + eta_j) V_j (|g|^2 I + g g^T) / 2
                           + V_i eta_i (|s|^2 I + s s^T)
                           - beta 5 V_i sum_j (eta_i + eta_j) phi_ij^2 (x_ij (x) g_ij) / (r^2 + eps^2)

    g = grad W_ij, s = sum_j V_j grad W_ij.  The first sum is the path v_i -> G_j -> tau_j -> f_i
    (eta_j symmetrised); the s term the path v_i -> G_i -> tau_i -> f_i, 0 where the neighbourhood
    is symmetric and the largest part of the block at a free surface, where the first sum alone
    read 0.15-0.35 of the exact block.  With minv (the gradient correction,
    ``kernel_correction_bonet1999``; None: off) g is (M_i^-T + M_j^-T) grad W_ij / 2 in the first
    sum and s is M_i^-T s.  The last sum is the hourglass control of strength beta
    (``viscosity_hourglass_ganzenmuller2015``; x: positions): its direct pair part (x_ij (x) grad W_ij
    is symmetric negative semi-definite, grad W_ij = W'(r) x_ij / r, W' <= 0) times phi_ij^2, with

        phi_ij = 1 + (s . x_ij + V_i grad W_ij . x_ij) / 2,

    the derivative of its pair residual q_ij along x_ij once the gradients' own dependence on v_i
    is counted (q_ij subtracts the part of v_ij . x_ij that G_i and G_j predict, and both hold v_i);
    the pairs of other particles whose gradients hold v_i are left out.  Against the exact blocks
    (the operator applied to unit vectors; stomp after the knock, 4,383 particles) the trace reads
    0.96-1.09 of exact for 98 % of the particles, where the direct part alone read 1.12-1.32 and
    the surface 0.49; a solve from v* then took 26 CG iterations instead of 44 (exact blocks: 25)
    to the same error against a tight solution (``benchmarks/preconditioner_check.py``).  The s
    term is added only with the control (beta > 0).  With the paper's operator, whose layer zigzag
    has no stiffness, it raised a whole heat-drop run's CG iterations per step from 4.59 to 5.62
    (stomp: 7.41, against 6.37 before); with the control, phi^2 without the s term gave 6.09 in
    heat-drop against 4.81 with both and 4.99 with neither (stomp 9.06, 8.01, 10.09).  C_i = I,
    or the contact matrix ac[i] with ``use_ac``.  A block, unlike the scalar Jacobi diagonal used
    before, keeps the direction of a contact's stiffness (a particle pressed on a wall is stiff
    along the normal only: stomp with the implicit contacts, 10.6 -> 6.6 CG iterations per step).
    """
    # the pair sums in the state's precision (float32: 1.3x faster than float64 arithmetic, heat-drop
    # and stomp, 2 threads, 2026-12-22); the 3x3 block and its inverse in float64
    kk = np.zeros(4, dtype=grad_w.dtype)
    kk[0] = 0.5
    kk[1] = 1.0
    kk[2] = eps2
    kk[3] = -beta * XI_HALF
    half, one, e2, f_hg = kk[0], kk[1], kk[2], kk[3]
    zero = one - one
    for i in prange(m.shape[0]):
        b0 = b1 = b2 = b3 = b4 = b5 = zero
        vi = m[i] / rho[i]
        sx = sy = sz = zero  # s = sum_j V_j grad W_ij (with the control only, see above)
        if beta > 0.0:
            for k in range(nbr_start[i], nbr_start[i + 1]):
                sx += grad_w[k, 0]
                sy += grad_w[k, 1]
                sz += grad_w[k, 2]
            if minv is not None:  # M_i^-T s
                sx, sy, sz = (minv[i, 0] * sx + minv[i, 3] * sy + minv[i, 6] * sz,
                              minv[i, 1] * sx + minv[i, 4] * sy + minv[i, 7] * sz,
                              minv[i, 2] * sx + minv[i, 5] * sy + minv[i, 8] * sz)
        f_pair = f_hg / (half * vi)  # the pair part, scaled as the first sum (times 0.5 vi^2 below)
        ei = eta[i]
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            gx, gy, gz = grad_w[k, 0], grad_w[k, 1], grad_w[k, 2]  # V_j grad W_ij
            e = ei + eta[j]
            ivj = rho[j] / m[j]  # 1 / V_j
            if beta > 0.0:
                dx = xi - x[j, 0]
                dy = yi - x[j, 1]
                dz = zi - x[j, 2]
                phi = one + half * (sx * dx + sy * dy + sz * dz + vi * ivj * (gx * dx + gy * dy + gz * dz))
                cp = f_pair * e * phi * phi / (dx * dx + dy * dy + dz * dz + e2)
                b0 += cp * dx * gx
                b1 += cp * dx * gy
                b2 += cp * dx * gz
                b3 += cp * dy * gy
                b4 += cp * dy * gz
                b5 += cp * dz * gz
            if minv is not None:
                gx, gy, gz = kc.pair_corrected_gradient(minv, i, j, gx, gy, gz, half)
            c = e * ivj  # (eta_i + eta_j) / V_j, times V_j^2 |grad W|^2 below
            b0, b1, b2, b3, b4, b5 = add_isotropic_outer(b0, b1, b2, b3, b4, b5, c, gx, gy, gz)
        d0, d1, d2, d3, d4, d5 = float(b0), float(b1), float(b2), float(b3), float(b4), float(b5)
        if beta > 0.0:  # the s term, scaled as the sums (times 0.5 vi^2 below)
            d0, d1, d2, d3, d4, d5 = add_isotropic_outer(d0, d1, d2, d3, d4, d5, 2.0 * float(ei) / float(vi),
                                                         float(sx), float(sy), float(sz))
        f = 0.5 * float(vi) * float(vi)
        a0, a1, a2, a3, a4, a5 = scaled_or_identity(ac, i, float(m[i]) / dt, use_ac)
        a0 += f * d0
        a1 += f * d1
        a2 += f * d2
        a3 += f * d3
        a4 += f * d4
        a5 += f * d5
        store6(pinv, i, sym3_inverse(a0, a1, a2, a3, a4, a5))


@njit(parallel=True, cache=True)
def operator_finish(m, u, a_visc, inv_dt, use_ac, ac, out):
    """out_i = m_i (u_i / dt - a_visc_i): the implicit operator A u.

    With ``use_ac``: out_i = m_i (C_i u_i / dt - a_visc_i), C_i the symmetric
    3x3 matrix ac[i] = (xx, xy, xz, yy, yz, zz) of the implicit contacts
    (``contact_implicit_bell2005``), so the contacts and the viscosity are
    solved together; the operator stays symmetric positive definite.
    """
    for i in prange(u.shape[0]):
        ux, uy, uz = u[i, 0], u[i, 1], u[i, 2]
        if use_ac:
            ux, uy, uz = sym3_apply(ac, i, ux, uy, uz)
        out[i, 0] = m[i] * (ux * inv_dt - a_visc[i, 0])
        out[i, 1] = m[i] * (uy * inv_dt - a_visc[i, 1])
        out[i, 2] = m[i] * (uz * inv_dt - a_visc[i, 2])


@njit(parallel=True, cache=True)
def cg_init(m, v_star, inv_dt, use_ac, ac, au, pinv, given, r, z, p):
    """r = b - A u with b = m v*/dt (m C v*/dt with ``use_ac``); z = p = P r (P: ``block_preconditioner``).
    Returns (r.z, b.P b).

    Rows with given[i] != 0 (object particles, held particles: ``dirichlet_rows``) are given
    velocities, not unknowns: their residual is 0, so search directions never change them, and
    the free rows converge to A_ff u_f = b_f - A_fg u_g (the given velocities' pull on the free
    snow is in the residual's A u term).
    """
    rz = 0.0
    bb = 0.0
    for i in prange(r.shape[0]):
        free = 1.0 if given[i] == 0 else 0.0
        wx, wy, wz = v_star[i, 0], v_star[i, 1], v_star[i, 2]
        if use_ac:
            wx, wy, wz = sym3_apply(ac, i, wx, wy, wz)
        c = m[i] * inv_dt * free
        bx, by, bz = c * wx, c * wy, c * wz
        rx, ry, rz_ = bx - au[i, 0] * free, by - au[i, 1] * free, bz - au[i, 2] * free
        zx, zy, zz = sym3_apply(pinv, i, rx, ry, rz_)
        r[i, 0], r[i, 1], r[i, 2] = rx, ry, rz_
        z[i, 0], z[i, 1], z[i, 2] = zx, zy, zz
        p[i, 0], p[i, 1], p[i, 2] = zx, zy, zz
        rz += rx * zx + ry * zy + rz_ * zz
        px, py, pz = sym3_apply(pinv, i, bx, by, bz)
        bb += bx * px + by * py + bz * pz
    return rz, bb


@njit(parallel=True, cache=True)
def dot3(a, b):
    """sum of a * b over an (n, 3) pair."""
    acc = 0.0
    for i in prange(a.shape[0]):
        acc += a[i, 0] * b[i, 0] + a[i, 1] * b[i, 1] + a[i, 2] * b[i, 2]
    return acc


@njit(parallel=True, cache=True)
def cg_update(alpha, p, ap, pinv, given, u, r, z):
    """u += alpha p; r -= alpha A p (free rows only); z = P r.  Returns r.z."""
    rz = 0.0
    for i in prange(u.shape[0]):
        free = 1.0 if given[i] == 0 else 0.0
        for c in range(3):
            u[i, c] += alpha * p[i, c]
            r[i, c] -= alpha * ap[i, c] * free
        rx, ry, rz_ = r[i, 0], r[i, 1], r[i, 2]
        zx, zy, zz = sym3_apply(pinv, i, rx, ry, rz_)
        z[i, 0], z[i, 1], z[i, 2] = zx, zy, zz
        rz += rx * zx + ry * zy + rz_ * zz
    return rz


@njit(parallel=True, cache=True)
def cg_direction(beta, z, p):
    """p = z + beta p."""
    for i in prange(p.shape[0]):
        for c in range(3):
            p[i, c] = z[i, c] + beta * p[i, c]


@njit(cache=True)
def restore_momentum(m, v_star, u, given):
    """Shift the snow's u uniformly so that sum m u = sum m v* over the free rows (given[i] == 0).

    The exact backward-Euler solution conserves momentum (the pair forces are
    antisymmetric, so the rows of A sum to m u / dt); a truncated CG iterate
    does not quite.  A uniform shift has no velocity gradient, so it leaves the
    viscous force unchanged and only removes that momentum error.
    """
    mt = 0.0
    d = np.zeros(3)
    for i in range(m.shape[0]):
        if given[i] == 0:
            mt += m[i]
            for c in range(3):
                d[c] += m[i] * (v_star[i, c] - u[i, c])
    if mt > 0.0:
        for i in range(m.shape[0]):
            if given[i] == 0:
                for c in range(3):
                    u[i, c] += d[c] / mt


@njit(cache=True)
def warm_guess(v_star, a_prev, dt, given, u):
    """u = v* + dt a_prev on free rows (a_prev: the viscous acceleration of the last step), v* on given rows."""
    for i in range(u.shape[0]):
        c = dt if given[i] == 0 else 0.0
        for k in range(3):
            u[i, k] = v_star[i, k] + c * a_prev[i, k]


@njit(cache=True)
def viscous_change(v_star, u, inv_dt, given, a_out):
    """a_out = (u - v*) / dt on free rows, 0 on given rows: the viscous acceleration this step applied."""
    for i in range(u.shape[0]):
        c = inv_dt if given[i] == 0 else 0.0
        for k in range(3):
            a_out[i, k] = (u[i, k] - v_star[i, k]) * c


class TwoPassOperator:
    """The paper's viscous acceleration: the SPH velocity gradient (eq. 6), tau = eta D, and the
    stress divergence (eq. 3); with ``corrected`` the gradient and its adjoint divergence use the
    kernel-gradient correction (``kernel_correction_bonet1999``).  Alone it is blind to a velocity
    that alternates from one particle layer to the next; ``hourglass`` > 0 adds the control that
    damps it (``viscosity_hourglass_ganzenmuller2015``).  ``bind`` is called once per step, before
    any other method."""

    def __init__(self, n, dtype, h, corrected=False, hourglass=0.0):
        self.gradv = np.zeros((n, 9), dtype=dtype)
        self.tau = np.zeros((n, 6), dtype=dtype)
        self.corrected = corrected
        # M^-1 and P = tau M^-T of the correction (1-row stand-ins when it is off)
        self.minv = np.zeros((n if corrected else 1, 9), dtype=dtype)
        self.pt = np.zeros((n if corrected else 1, 9), dtype=dtype)
        self.beta = float(hourglass)  # strength of the hourglass control (hg.hourglass_stress), 0: none
        self.eps2 = hg.EPS2_OF_H2 * h * h
        self.f_hg = np.zeros((n, 3) if self.beta > 0.0 else (1, 3), dtype=dtype)
        self.strain = np.zeros((n, 6) if self.beta > 0.0 else (1, 6), dtype=dtype)  # D = G + G^T, for the control
        self._x = np.zeros((1, 3), dtype=dtype)
        self._held = None  # int8 mask of held particles (stages.hold), None: none

    def bind(self, x, nbr_start, nbr, grad_w, held=None):
        """This step's positions, neighbour pairs (the correction matrices) and held particles (int8,
        ``stages.hold``; None: none)."""
        self._x = x
        self._held = held
        if self.corrected:
            kc.correction_matrices(x, nbr_start, nbr, grad_w, self.minv)

    def gradient(self, v, nbr_start, nbr, grad_w, out):
        """out = the velocity gradient the stress and the yield law read [1/s], (n, 9)."""
        velocity_gradient(v, nbr_start, nbr, grad_w, out, self.minv if self.corrected else None)

    def acceleration(self, rho, eta, v, nbr_start, nbr, grad_w, out, gradv=None):
        """out = div(eta D(v)) / rho [m/s^2]; gradv, if given, is ``gradient(v)`` already computed."""
        if gradv is None:
            self.gradient(v, nbr_start, nbr, grad_w, self.gradv)
            gradv = self.gradv
        if self.beta > 0.0:  # the control's pair loop builds the stress (tau, or P when corrected)
            strain_rate(gradv, self.strain)
            hg.hourglass_stress(self._x, eta, v, self.strain, self._held, nbr_start, nbr, grad_w, self.eps2,
                                self.beta, self.tau, self.f_hg, self.corrected, self.minv, self.pt)
        else:
            viscous_stress(gradv, eta, self.tau)
            if self.corrected:
                kc.corrected_stress(self.tau, self.minv, self.pt)
        f_hg = self.f_hg if self.beta > 0.0 else None  # the control's direct pair part
        if self.corrected:
            tensor_divergence_acceleration(rho, self.pt, nbr_start, nbr, grad_w, out, f_hg)
        else:
            stress_divergence_acceleration(rho, self.tau, nbr_start, nbr, grad_w, out, f_hg)

    def preconditioner(self, m, rho, eta, nbr_start, nbr, grad_w, dt, use_ac, ac, pinv):
        """pinv = the inverse diagonal blocks of the implicit operator (``block_preconditioner``)."""
        block_preconditioner(m, rho, eta, nbr_start, nbr, grad_w, dt, use_ac, ac, pinv,
                             self.minv if self.corrected else None, self._x, self.eps2, self.beta)


class ImplicitViscosity:
    """Backward-Euler viscosity solve; buffers allocated once.

    Solves ``(m_i/dt) u_i - V_i f_i(u) = (m_i/dt) v*_i`` for u (the new
    velocity) with eta fixed, by preconditioned conjugate gradients.
    """

    def __init__(self, n, dtype, tolerance, max_iterations, operator):
        z3 = lambda: np.zeros((n, 3), dtype=dtype)  # noqa: E731
        self.r, self.z, self.p, self.ap, self.a_visc = z3(), z3(), z3(), z3(), z3()
        self._r0, self._z0, self._p0 = z3(), z3(), z3()  # r, z, p at u = v*, while a warm start is tried
        # the viscous acceleration (TwoPassOperator), bound to the step by its owner
        self.op = operator
        # the eta updates' velocity gradient (the two-pass operator's own buffer: it reuses the gradient)
        self.gradv = self.op.gradv
        self.pinv = np.zeros((n, 6), dtype=dtype)
        self.tol = float(tolerance)
        self.floor = (100.0 * float(np.finfo(dtype).eps)) ** 2
        self.max_iter = int(max_iterations)
        self.last_iterations = 0
        self.last_converged = True
        self.last_eta_updates = 0
        self.last_reference_reused = False  # the last solve took its tolerance from a recent step (``reference``)
        self._no_ac = np.zeros((1, 6), dtype=dtype)
        self._given = np.zeros(n, dtype=np.int8)  # 1: a row whose velocity is given (dirichlet_rows)
        self._noslip = None  # the no-slip extension of held rows (wall_noslip_adami2012), per solve
        self._use_ac = False
        self._ac = self._no_ac

    def _apply(self, m, rho, eta, nbr_start, nbr, grad_w, inv_dt, u, out):
        ns = self._noslip
        if ns is not None:  # the held rows of u (not unknowns) carry the extended velocity P u
            ns.extend(u)
        self.op.acceleration(rho, eta, u, nbr_start, nbr, grad_w, self.a_visc)
        if ns is not None:
            ns.gather(m, self.a_visc)
        operator_finish(m, u, self.a_visc, inv_dt, self._use_ac, self._ac, out)
        if ns is not None:
            zero_rows(out, self._given)

    def _iterate(self, m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, u, rz, target, it):
        """CG iterations from the state in r, z, p until r.z <= target or max_iter; returns (r.z, it)."""
        while rz > target and it < self.max_iter:
            self._apply(m, rho, eta, nbr_start, nbr, grad_w, inv_dt, self.p, self.ap)
            pap = dot3(self.p, self.ap)
            if not pap > 0.0:
                break
            alpha = rz / pap
            rz_new = cg_update(alpha, self.p, self.ap, self.pinv, given, u, self.r, self.z)
            cg_direction(rz_new / rz, self.z, self.p)
            rz = rz_new
            it += 1
        return rz, it

    def solve(self, m, rho, eta, nbr_start, nbr, grad_w, dt, v_star, u, phase, a_prev=None, contact=None,
              yield_law=None, eta_updates=0, held=None, noslip=None, reference=None):
        """Overwrite u with the solution; v_star is the right-hand side velocity.

        Rows with phase OBJECT keep u = v* (object particles; viscosity does not
        couple them to the snow), and so do held particles (``held`` given, held[i] != 0:
        ``stages.hold``; they are coupled, so the free snow feels them as a no-slip boundary at
        their velocity v*, and the momentum is not restored: the ground takes momentum).
        noslip (``wall_noslip_adami2012.NoSlipWall``), if given with held: the held rows enter the
        viscous operator at the extended velocity of the free flow (a no-slip wall without the
        kink of a zero velocity); u's held rows are left at that velocity (the caller holds them).

        The tolerance is relative to the residual at u = v* (the viscous force at v*).  a_prev, if given, is the viscous
        acceleration of the previous step (same particle order): the solve then
        starts from u = v* + dt a_prev when that residual is smaller (warm
        start; in a slowly changing flow it is much smaller), and a_prev is
        overwritten with this step's (u - v*)/dt.

        reference, if given with a_prev, is ``[rz, age, dt]`` carried between steps by the caller
        (``State.viscosity_reference``; ``[0.0, 0, 0.0]``: none yet): the residual at v* (r.z) of the
        step ``age`` steps back, at that dt.  While it is younger than ``REFERENCE_STEPS``, dt is
        within ``REFERENCE_DT`` of its own and the warm start's residual is below ``REFERENCE_WARM``
        of it, the tolerance is taken relative to it and the residual at v* is not measured (one
        operator application fewer); otherwise it is measured, and becomes the reference.

        The result is shifted so that the snow's momentum equals that of v*.  Returns the iteration count;
        ``last_converged`` says whether the tolerance was met.

        contact, if given, is the (n, 6) matrix C of the implicit contacts
        (``contact_implicit_bell2005.implicit_contact_velocity``, v* then being
        its result): the solve is then ``(m_i/dt) C_i (u_i - v*_i) - V_i f_i(u) = 0``,
        contacts and viscosity together, and the momentum is not restored (the
        walls take momentum).

        yield_law, if given with eta_updates > 0, recomputes eta in place from a
        velocity gradient, ``yield_law.evaluate(gradv, phase, eta)`` (the scene's
        yield model, ``stages.viscosity.YieldLaw``): after the solve, eta
        is taken from the new u and the solve continues from u, up to
        ``eta_updates`` times, until u already satisfies the tolerance with the
        eta of its own shear rate (Picard iteration on eta: eta consistent with
        the end-of-step flow instead of lagged from the start of the step, which
        a large step needs for the yield stress to act as it does with small
        steps).  ``last_eta_updates`` counts the updates made.

        The operator (``TwoPassOperator``) must be bound to this step's positions and pairs (its
        ``bind``) before the solve.
        """
        inv_dt = 1.0 / dt
        given = self._given
        if given.shape[0] != phase.shape[0]:
            given = self._given = np.zeros(phase.shape[0], dtype=np.int8)
        dirichlet_rows(phase, phase if held is None else held, held is not None, given)
        self._noslip = noslip if held is not None else None
        self._use_ac = contact is not None
        self._ac = contact if contact is not None else self._no_ac
        self.op.preconditioner(m, rho, eta, nbr_start, nbr, grad_w, dt, self._use_ac, self._ac, self.pinv)
        ref = reference
        self.last_reference_reused = False
        if (a_prev is not None and ref is not None and ref[0] > 0.0 and ref[1] < REFERENCE_STEPS
                and abs(dt - ref[2]) <= REFERENCE_DT * ref[2]):
            # a steady flow: start from the warm guess, measured against a recent step's residual at v*
            rz, bb = self._start(m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, v_star, u, a_prev, dt)
            if rz <= REFERENCE_WARM * ref[0]:
                ref[1] += 1
                self.last_reference_reused = True
                return self._finish(m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, v_star, u, phase, a_prev,
                                    yield_law, eta_updates, held, rz, max((self.tol**2) * ref[0], self.floor * bb))
            self._keep()  # not steady after all: measure at v* too, and keep the better start
            rz_warm = rz
            rz, bb = self._start(m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, v_star, u)
        else:
            rz_warm = None
            rz, bb = self._start(m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, v_star, u)
        if ref is not None:
            ref[0], ref[1], ref[2] = rz, 0, dt
        # stop when the preconditioned residual has dropped by ``tol`` relative to the
        # residual at u = v* (the viscous force at v*), or is at the rounding level of b
        target = max((self.tol**2) * rz, self.floor * bb)
        if a_prev is not None and rz > target:
            if rz_warm is None:  # the start from v* kept, the warm guess measured
                self._keep()
                rz_warm, _ = self._start(m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, v_star, u, a_prev, dt)
                self._swap()
            if rz_warm < rz:  # the kept start is the warm one
                self._swap()
                warm_guess(v_star, a_prev, dt, given, u)
                rz = rz_warm
            else:  # the old change is no help (e.g. right after an impact): start from v*
                u[:] = v_star
        return self._finish(m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, v_star, u, phase, a_prev, yield_law,
                            eta_updates, held, rz, target)

    def _start(self, m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, v_star, u, a_prev=None, dt=0.0):
        """u = v* (or the warm guess v* + dt a_prev) and r, z, p of that start; returns (r.z, b.P b)."""
        if a_prev is None:
            u[:] = v_star
        else:
            warm_guess(v_star, a_prev, dt, given, u)
        self._apply(m, rho, eta, nbr_start, nbr, grad_w, inv_dt, u, self.ap)
        return cg_init(m, v_star, inv_dt, self._use_ac, self._ac, self.ap, self.pinv, given, self.r, self.z, self.p)

    def _keep(self):
        """Keep r, z, p of the current start while another is measured."""
        self._r0[:], self._z0[:], self._p0[:] = self.r, self.z, self.p

    def _swap(self):
        """Exchange the current start's r, z, p with the kept ones."""
        self.r, self._r0 = self._r0, self.r
        self.z, self._z0 = self._z0, self.z
        self.p, self._p0 = self._p0, self.p

    def _finish(self, m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, v_star, u, phase, a_prev, yield_law,
                eta_updates, held, rz, target):
        rz, it = self._iterate(m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, u, rz, target, 0)
        self.last_eta_updates = 0
        for _ in range(eta_updates if yield_law is not None else 0):
            if self._noslip is not None:
                self._noslip.extend(u)
            self.op.gradient(u, nbr_start, nbr, grad_w, self.gradv)
            yield_law.evaluate(self.gradv, phase, eta)
            self.last_eta_updates += 1
            self.op.acceleration(rho, eta, u, nbr_start, nbr, grad_w, self.a_visc, self.gradv)
            if self._noslip is not None:
                self._noslip.gather(m, self.a_visc)
            operator_finish(m, u, self.a_visc, inv_dt, self._use_ac, self._ac, self.ap)
            rz, _ = cg_init(m, v_star, inv_dt, self._use_ac, self._ac, self.ap, self.pinv, given, self.r, self.z,
                            self.p)
            if rz <= target:  # u is the solution for the eta of its own shear rate
                break
            rz, it = self._iterate(m, rho, eta, nbr_start, nbr, grad_w, inv_dt, given, u, rz, target, it)
        if not self._use_ac and held is None:
            restore_momentum(m, v_star, u, given)
        if a_prev is not None:
            viscous_change(v_star, u, inv_dt, given, a_prev)
        self.last_iterations = it
        self.last_converged = bool(rz <= target)
        return it
