"""Viscous force as a sum of central pair forces (Monaghan 2005, Rep. Prog. Phys. 68, eq. 6.19-6.21).

The paper's viscous force is two SPH passes: the velocity gradient (eq. 6) and
the divergence of the stress built from it (eq. 3,
``viscosity_herschel_bulkley``).  That operator is blind to a velocity that
alternates from one particle layer to the next (a 2-spacing zigzag): the SPH
gradient of it is zero, so it carries no stress and nothing damps it (measured
on the lattice at h = 2 spacings: the two-pass response to a zigzag across the
layers is 2e-7 of the grid Laplacian's).  Sheared snow feeds that mode; the
layers then slide in pairs and the flow runs fast (tests/test_viscous_operator.py).

This operator writes the same stress as one pass of pair forces along the line
between the particles::

    a_i = (5 / rho_i) sum_j V_j (eta_i + eta_j) (v_ij . x_ij) / (r_ij^2 + eps^2) grad W_ij,
    v_ij = v_i - v_j,  x_ij = x_i - x_j,  eps^2 = 0.01 h^2

Its continuum limit for a constant eta is ``(eta / rho)(lap v + 2 grad div v)``
(Taylor expansion with the kernel's fourth moment, ``int r W'(r) dV = -3``;
the factor 5 is Monaghan's ``xi / 2 = d + 2`` in 3-D), i.e. ``div(2 eta D) /
rho`` of an incompressible flow, and with the pair mean of eta it is a flux
form (each pair exchanges momentum along its line, in proportion to its normal
rate of strain), so a step in eta (a plug edge) carries shear and normal
stresses alike.  It damps every relative motion that changes a pair's
distance, the zigzag included, conserves linear and angular momentum, and
dissipates: ``sum_i m_i a_i . v_i = -(5/2) sum_ij V_i V_j (eta_i + eta_j)
(v_ij . x_ij)^2 |W'| / (r (r^2 + eps^2)) <= 0``.  As a linear map of v it is
symmetric negative semi-definite in the mass inner product, so the implicit
solve keeps its conjugate gradients.

The yield law still reads the SPH velocity gradient (eq. 6) for its shear
rate; only the force changes.  grad_w: ``V_j grad W_ij`` per neighbour pair,
snow-object pairs zeroed (``sph_kernels_mueller2003.pair_gradients(...,
split=True)``), as the two-pass operator reads it.
"""

import numpy as np
from numba import njit, prange

from . import FASTMATH
from .sym3 import store6, sym3_inverse

XI_HALF = 5.0
"""Monaghan's xi / 2 = d + 2 in three dimensions: the pair form's factor for div(2 eta D)."""

EPS2_OF_H2 = 0.01
"""eps^2 / h^2 in the pair form's denominator (keeps it finite for particles that nearly touch)."""


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def pair_viscous_acceleration(x, rho, eta, v, nbr_start, nbr, grad_w, eps2, out):
    """out[i] = (5 / rho_i) sum_j (eta_i + eta_j) (v_ij . x_ij) / (r^2 + eps^2) V_j grad W_ij [m/s^2]."""
    zero = np.zeros(1, dtype=v.dtype)[0]  # accumulate in the state's precision
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        ux, uy, uz = v[i, 0], v[i, 1], v[i, 2]
        ei = eta[i]
        fx = zero
        fy = zero
        fz = zero
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            dz = zi - x[j, 2]
            c = (ei + eta[j]) * ((ux - v[j, 0]) * dx + (uy - v[j, 1]) * dy + (uz - v[j, 2]) * dz) / (
                dx * dx + dy * dy + dz * dz + eps2)
            fx += c * grad_w[k, 0]
            fy += c * grad_w[k, 1]
            fz += c * grad_w[k, 2]
        s = XI_HALF / rho[i]
        out[i, 0] = s * fx
        out[i, 1] = s * fy
        out[i, 2] = s * fz


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def blended_block_preconditioner(x, m, rho, eta, nbr_start, nbr, grad_w, eps2, w_two, w_pair, dt, use_ac, ac, pinv):
    """pinv[i] = B_i^-1 (xx, xy, xz, yy, yz, zz) [s/kg], B_i the 3x3 diagonal block of the implicit operator
    ``(m_i/dt) C_i u_i - m_i (w_two a_two + w_pair a_pair)_i``::

        B_i = (m_i/dt) C_i + w_two V_i^2 sum_j (eta_i + eta_j) V_j (|g|^2 I + g g^T) / 2      (approximate)
                           - w_pair 5 V_i sum_j (eta_i + eta_j) (x_ij (x) g_ij) / (r^2 + eps^2)   (exact)

    with g_ij = grad W_ij (the first term is ``viscosity_herschel_bulkley.block_preconditioner``'s;
    x_ij (x) grad W_ij is symmetric negative semi-definite: grad W_ij = W'(r) x_ij / r, W' <= 0;
    C_i = I, or the contact matrix ac[i] with ``use_ac``)."""
    for i in prange(m.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        b0, b1, b2, b3, b4, b5 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        vi = m[i] / rho[i]
        f_two = w_two * 0.5 * vi * vi
        f_pair = -w_pair * XI_HALF * vi
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            dz = zi - x[j, 2]
            e = eta[i] + eta[j]
            gx, gy, gz = grad_w[k, 0], grad_w[k, 1], grad_w[k, 2]  # V_j grad W_ij
            c2 = f_two * e * rho[j] / m[j]
            g2 = gx * gx + gy * gy + gz * gz
            cp = f_pair * e / (dx * dx + dy * dy + dz * dz + eps2)
            b0 += c2 * (g2 + gx * gx) + cp * dx * gx
            b1 += c2 * gx * gy + cp * dx * gy
            b2 += c2 * gx * gz + cp * dx * gz
            b3 += c2 * (g2 + gy * gy) + cp * dy * gy
            b4 += c2 * gy * gz + cp * dy * gz
            b5 += c2 * (g2 + gz * gz) + cp * dz * gz
        md = m[i] / dt
        if use_ac:
            a0, a1, a2 = md * ac[i, 0], md * ac[i, 1], md * ac[i, 2]
            a3, a4, a5 = md * ac[i, 3], md * ac[i, 4], md * ac[i, 5]
        else:
            a0, a1, a2, a3, a4, a5 = md, 0.0, 0.0, md, 0.0, md
        store6(pinv, i, sym3_inverse(a0 + b0, a1 + b1, a2 + b2, a3 + b3, a4 + b4, a5 + b5))


class BlendedOperator:
    """The viscous acceleration ``(1 - f) a_two_pass + f a_pair`` (f = ``snow.viscosity.pair_fraction``
    in (0, 1]): the paper's two-pass operator with a fraction of the pair form, which damps the
    zigzag the two-pass operator cannot see; f = 1 is the pair form alone (one pass).  For
    ``stages.viscosity`` and ``viscosity_herschel_bulkley.ImplicitViscosity``; ``bind`` gives it this
    step's positions."""

    def __init__(self, n, dtype, h, pair_fraction, two_pass):
        self.eps2 = EPS2_OF_H2 * h * h
        self.f = float(pair_fraction)
        self.two = two_pass  # viscosity_herschel_bulkley.TwoPassOperator
        self.gradv = two_pass.gradv
        self._x = np.zeros((1, 3), dtype=dtype)
        self._a = np.zeros((n, 3), dtype=dtype)

    def bind(self, x):
        self._x = x

    def acceleration(self, rho, eta, v, nbr_start, nbr, grad_w, out, gradv=None):
        """out = the viscous acceleration of v with eta [m/s^2]; gradv, if given, is v's SPH gradient."""
        pair_viscous_acceleration(self._x, rho, eta, v, nbr_start, nbr, grad_w, self.eps2, out)
        if self.f < 1.0:
            self.two.acceleration(rho, eta, v, nbr_start, nbr, grad_w, self._a, gradv)
            blend_into(self._a, self.f, out)

    def preconditioner(self, m, rho, eta, nbr_start, nbr, grad_w, dt, use_ac, ac, pinv):
        blended_block_preconditioner(self._x, m, rho, eta, nbr_start, nbr, grad_w, self.eps2, 1.0 - self.f, self.f,
                                     dt, use_ac, ac, pinv)


@njit(parallel=True, cache=True)
def blend_into(a_two, f, out):
    """out = (1 - f) a_two + f out."""
    g = 1.0 - f
    for i in prange(out.shape[0]):
        out[i, 0] = g * a_two[i, 0] + f * out[i, 0]
        out[i, 1] = g * a_two[i, 1] + f * out[i, 1]
        out[i, 2] = g * a_two[i, 2] + f * out[i, 2]
