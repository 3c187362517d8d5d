"""Smoothing kernels of Müller, Charypar & Gross 2003 (SCA), eq. (20)-(22).

All kernels vanish for r >= h.  With ``r = |x_i - x_j|``:

* poly6          ``W(r, h)      = 315 / (64 pi h^9) (h^2 - r^2)^3``      (density, sintering W)
* spiky gradient ``grad W(r, h) = -45 / (pi h^6) (h - r)^2 r_hat``        (pressure, eq. 3, eq. 6)
* viscosity Laplacian ``lap W(r, h) = 45 / (pi h^6) (h - r)``            (heat conduction, eq. 9)

The device functions take ``r^2`` or ``r`` and the precomputed constants so the
inner loops do no divisions by ``pi``.
"""

import math

import numpy as np
from numba import njit, prange

from . import FASTMATH, OBJECT


def poly6_coef(h: float) -> float:
    """Normalisation 315 / (64 pi h^9) of the poly6 kernel [1/m^3 / m^6]."""
    return 315.0 / (64.0 * math.pi * h**9)


def spiky_grad_coef(h: float) -> float:
    """Factor 45 / (pi h^6) of the spiky kernel gradient (sign applied in the function)."""
    return 45.0 / (math.pi * h**6)


def visc_lap_coef(h: float) -> float:
    """Factor 45 / (pi h^6) of the viscosity kernel Laplacian."""
    return 45.0 / (math.pi * h**6)


@njit(inline="always", cache=True)
def w_poly6(r2, h2, coef):
    """poly6 W for squared distance ``r2``: coef (h^2 - r^2)^3, 0 beyond h."""
    if r2 >= h2:
        return 0.0
    d = h2 - r2
    return coef * d * d * d


@njit(inline="always", cache=True)
def spiky_grad_scale(r, h, coef):
    """Scalar s with grad_i W_spiky(x_i - x_j) = s * (x_i - x_j).

    s = -coef (h - r)^2 / r for 0 < r < h, else 0 (the gradient at r = 0 is
    undefined and taken as 0: a particle exerts no force on itself).
    """
    if r >= h or r <= 0.0:
        return 0.0
    d = h - r
    return -coef * d * d / r


@njit(inline="always", cache=True)
def visc_laplacian(r, h, coef):
    """Viscosity-kernel Laplacian coef (h - r), 0 beyond h."""
    if r >= h:
        return 0.0
    return coef * (h - r)


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def pair_gradients(x, m, rho, phase, nbr_start, nbr, h, grad_coef, split, grad_w, grad_w_visc):
    """grad_w[k] = V_j grad_i W_spiky(x_i - x_j, h) for neighbour pair k = (i, j) [1/m].

    V_j = m_j / rho_j.  Computed once per step and shared by the pressure force,
    the velocity gradient (6) and the stress divergence (3).  With ``split``
    the same pass also writes ``grad_w_visc``: grad_w for pairs of one kind
    (snow-snow, object-object; ``phase == OBJECT`` marks object particles) and
    0 for snow-object pairs, the gradients the viscosity uses when there are bodies (see
    ``viscosity_herschel_bulkley.velocity_gradient``); without ``split``
    grad_w_visc is not touched (any array will do).
    """
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        snow_i = phase[i] != OBJECT
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            dz = zi - x[j, 2]
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            c = m[j] / rho[j] * spiky_grad_scale(r, h, grad_coef)
            gx = c * dx
            gy = c * dy
            gz = c * dz
            grad_w[k, 0] = gx
            grad_w[k, 1] = gy
            grad_w[k, 2] = gz
            if split:
                keep = 1.0 if (phase[j] != OBJECT) == snow_i else 0.0
                grad_w_visc[k, 0] = keep * gx
                grad_w_visc[k, 1] = keep * gy
                grad_w_visc[k, 2] = keep * gz


# Lattice sums: calibrations of the particle mass, the walls' ghost density and the exposure.

def lattice_mass(rho0: float, spacing: float, h: float) -> float:
    """Particle mass [kg] that makes the poly6 density of an infinite cubic
    lattice of the given spacing equal rho0 exactly:
    ``m = rho0 / sum_lattice W_poly6(|r|, h)`` (self included)."""
    k = int(math.ceil(h / spacing))
    r = np.arange(-k, k + 1) * spacing
    gx, gy, gz = np.meshgrid(r, r, r, indexing="ij")
    r2 = gx**2 + gy**2 + gz**2
    w = np.where(r2 < h * h, (h * h - r2) ** 3, 0.0).sum() * poly6_coef(h)
    return rho0 / w


def lattice_density(spacing: float, h: float, mass: float, open_axes: int) -> float:
    """poly6 density of a lattice particle whose lattice stops at its own layer
    along the first ``open_axes`` axes (0: bulk, 1: flat surface, 2: edge)."""
    k = int(math.ceil(h / spacing))
    full = np.arange(-k, k + 1) * spacing
    half = np.arange(0, k + 1) * spacing  # the particle's own layer and those on one side
    axes = [half if a < open_axes else full for a in range(3)]
    g = np.meshgrid(*axes, indexing="ij")
    r2 = sum(c**2 for c in g)
    return mass * poly6_coef(h) * np.where(r2 < h * h, (h * h - r2) ** 3, 0.0).sum()


def flat_surface_density(spacing: float, h: float, mass: float) -> float:
    """poly6 density of a particle in the top layer of a half-infinite cubic lattice [kg/m^3]."""
    return lattice_density(spacing, h, mass, 1)
