"""The Wendland C2 kernel (Wendland 1995) in 3-D: density sum and pair gradients.

::

    W(r, h) = 21 / (2 pi h^3) (1 - q)^4 (1 + 4 q),   q = r / h < 1
    grad_i W = -210 / (pi h^5) (1 - q)^3 (x_i - x_j)

Its Fourier transform is positive, so particles do not pair up at any
neighbour number (Dehnen & Aly 2012, MNRAS 425, "Improving convergence in
smoothed particle hydrodynamics simulations without pairing instability").
poly6 does pair them beyond about h = 2.2 spacings: meltwater, packed 2.5x
denser than the snow that sets h, sits at h = 2.7 of its own spacings.
"""

import math

import numpy as np
from numba import njit, prange

from . import FASTMATH


def wendland_coef(h: float) -> float:
    """21 / (2 pi h^3) [1/m^3]."""
    return 21.0 / (2.0 * math.pi * h**3)


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def density_summation(x, m, nbr_start, nbr, h, coef, rho):
    """rho[i] = sum_j m_j W(|x_i - x_j|, h) [kg/m^3]."""
    inv_h = 1.0 / h
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        acc = 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            dz = zi - x[j, 2]
            q = math.sqrt(dx * dx + dy * dy + dz * dz) * inv_h
            t = max(1.0 - q, 0.0)
            acc += m[j] * (t * t) * (t * t) * (1.0 + 4.0 * q)
        rho[i] = coef * acc


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def pair_mass_gradients(x, m, nbr_start, nbr, h, coef, mgrad):
    """mgrad[k] = m_j grad_i W(x_i - x_j) for neighbour pair k = (i, j) [kg/m^4] (0 for j = i)."""
    c20 = -20.0 * coef / (h * h)
    inv_h = 1.0 / h
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            dz = zi - x[j, 2]
            t = max(1.0 - math.sqrt(dx * dx + dy * dy + dz * dz) * inv_h, 0.0)
            c = c20 * m[j] * t * t * t
            mgrad[k, 0] = c * dx
            mgrad[k, 1] = c * dy
            mgrad[k, 2] = c * dz


def lattice_sum(spacing: float, h: float, open_axes: int = 0) -> float:
    """sum W over a cubic lattice [1/m^3] around one of its particles, stopping at the particle's
    own layer along the first ``open_axes`` axes (0: bulk, 1: flat surface, 2: edge)."""
    k = int(math.ceil(h / spacing))
    full = np.arange(-k, k + 1) * spacing
    half = np.arange(0, k + 1) * spacing
    g = np.meshgrid(*[half if a < open_axes else full for a in range(3)], indexing="ij")
    q = np.sqrt(sum(c**2 for c in g)) / h
    t = np.clip(1.0 - q, 0.0, None)
    return float(wendland_coef(h) * (t**4 * (1.0 + 4.0 * q)).sum())
