"""Contact between particles and the domain walls, Bell, Yu & Mucha 2005 (SPEC eq. 7).

A particle of radius r at distance d from a wall plane, with the wall's
inward normal n, overlaps by ``xi = max(0, r - d)`` and feels

* repulsion ``f_n = k_r xi n``,
* damping   ``f_d = -k_d (v . n) n``, with ``k_d = 2 zeta sqrt(k_r m)``,
* friction  ``f_u = -min(mu_f |f_n + f_d|, k_t |v_t|) v_t / |v_t|``,
  ``k_t = 2 zeta_t sqrt(k_r m)``, v_t the tangential velocity.

The normal part ``k_r xi - k_d v.n`` is clamped at 0 so a wall pushes but never
pulls (damping alone would glue a separating particle to the wall).  The same
pair law with an object particle as the partner is the snow-object coupling of
a later module.

``project_into_box`` is a safety net applied after the position update: a
particle that still ended up beyond a walled face is put back on the face with
its outward velocity removed.  The number of such corrections is counted in
the run summary; in a healthy run it stays 0.
"""

import math

import numpy as np
from numba import njit, prange

from .sph_kernels_mueller2003 import flat_surface_density, lattice_density


@njit(inline="always", cache=True)
def wall_face(face, xa, lo_a, hi_a):
    """(inward normal sign, distance [m]) of a particle to face 0..5 (x-, x+, y-, y+, z-, z+).

    xa, lo_a, hi_a: the particle's coordinate and the box's bounds along the face's axis
    ``face // 2``.  Scalars, not the arrays: with the arrays passed in, this helper made the
    serial wall loop 20x and the parallel one 2x slower, although it computes the same
    (measured; the cause lies in how Numba compiles the inlined call, not found in detail —
    ``pair_contact``, which also takes arrays, showed no such cost).
    """
    if face % 2 == 0:
        return 1.0, xa - lo_a
    return -1.0, hi_a - xa


@njit(parallel=True, cache=True)
def wall_contact_acceleration(x, v, m, lo, hi, walled, radius, k_r, zeta, mu_f, zeta_t, acc):
    """acc[i] += (f_n + f_d + f_u) / m_i summed over the walled faces [m/s^2].

    walled: shape (6,), 1 where face (x-, x+, y-, y+, z-, z+) is a wall; radius: each particle's
    contact radius [m], (n,).
    """
    for i in prange(x.shape[0]):
        mi = m[i]
        kd = 2.0 * zeta * math.sqrt(k_r * mi)
        kt = 2.0 * zeta_t * math.sqrt(k_r * mi)
        for face in range(6):
            if walled[face] == 0:
                continue
            a = face // 2
            sign, d = wall_face(face, x[i, a], lo[a], hi[a])
            xi = radius[i] - d
            if xi <= 0.0:
                continue
            vn = v[i, a] * sign
            fn = k_r * xi - kd * vn
            if fn < 0.0:
                fn = 0.0
            # tangential velocity: the two components other than axis a
            b = (a + 1) % 3
            c = (a + 2) % 3
            vb = v[i, b]
            vc = v[i, c]
            vt = math.sqrt(vb * vb + vc * vc)
            acc[i, a] += sign * fn / mi
            if vt > 0.0:
                ft = min(mu_f * fn, kt * vt)
                acc[i, b] -= ft * vb / (vt * mi)
                acc[i, c] -= ft * vc / (vt * mi)


@njit(cache=True)
def project_into_box(x, v, lo, hi, walled, flags):
    """Put particles beyond a walled face back on it; flags[i] = 1 where done."""
    for i in range(x.shape[0]):
        hit = 0
        for a in range(3):
            if walled[2 * a] != 0 and x[i, a] < lo[a]:
                x[i, a] = lo[a]
                if v[i, a] < 0.0:
                    v[i, a] = 0.0
                hit = 1
            if walled[2 * a + 1] != 0 and x[i, a] > hi[a]:
                x[i, a] = hi[a]
                if v[i, a] > 0.0:
                    v[i, a] = 0.0
                hit = 1
        flags[i] = hit


POLY6 = 0
"""``kernel`` of the ghost-density functions: poly6 (Müller 2003), whose plane integral is (h^2 - z^2)^4."""

WENDLAND = 1
"""``kernel`` of the ghost-density functions: Wendland C2 (``sph_kernels_wendland1995``; melting), whose
plane integral is T^5 - 3/2 T^6 + 4/7 T^7, T = 1 - z/h."""


@njit(inline="always", cache=True)
def _plane(z, h, kernel):
    """The kernel integrated over a plane at distance z < h, up to its constant."""
    if kernel == POLY6:
        q = h * h - z * z
        return q * q * q * q
    t = 1.0 - z / h
    t5 = t * t * t * t * t
    return t5 * (1.0 - 1.5 * t + (4.0 / 7.0) * t * t)


@njit(inline="always", cache=True)
def _plane_slope(z, h, kernel):
    """d/dz of ``_plane``."""
    if kernel == POLY6:
        q = h * h - z * z
        return -8.0 * z * q * q * q
    t = 1.0 - z / h
    t4 = t * t * t * t
    return -(5.0 - 9.0 * t + 4.0 * t * t) * t4 / h


@njit(inline="always", cache=True)
def _ghost_planes(d, h, spacing, kernel=POLY6):
    """sum_k plane(z_k) over ghost lattice planes z_k = d + s/2 + k s < h."""
    acc = 0.0
    z = max(d, 0.0) + 0.5 * spacing
    while z < h:
        acc += _plane(z, h, kernel)
        z += spacing
    return acc


@njit(inline="always", cache=True)
def _ghost_planes_slope(d, h, spacing, kernel=POLY6):
    """d/dd of ``_ghost_planes`` (0 for d < 0, where it is constant)."""
    if d < 0.0:
        return 0.0
    acc = 0.0
    z = d + 0.5 * spacing
    while z < h:
        acc += _plane_slope(z, h, kernel)
        z += spacing
    return acc


@njit(parallel=True, cache=True)
def wall_density_gradient(x, lo, hi, walled, h, spacing, plane_coef, edge_coef, rho0, grad, kernel=POLY6):
    """grad[i] = grad_i rho_ghost(x_i) [kg/m^4] (overwrites grad): the slope of ``wall_density``, whose
    pressure push makes the ghost density part of a conserved energy (``pressure_conservative``).

    rho_ghost = rho_0 (s1 - gamma s2), s1 = sum_k f_k, s2 = sum_{k<l} f_k f_l (``wall_density``), so
    d rho_ghost / d f_k = rho_0 (1 - gamma (s1 - f_k)), and f_k depends on the distance d_k to wall
    k (d_k = x_a - lo_a or hi_a - x_a).  Zero where the ghost density is 0 or clamped at 0.
    """
    for i in prange(x.shape[0]):
        grad[i, 0] = 0.0
        grad[i, 1] = 0.0
        grad[i, 2] = 0.0
        f0 = f1 = f2 = f3 = f4 = f5 = 0.0
        g0 = g1 = g2 = g3 = g4 = g5 = 0.0
        for face in range(6):
            if walled[face] == 0:
                continue
            a = face // 2
            sign, d = wall_face(face, x[i, a], lo[a], hi[a])
            if d < h:
                f = plane_coef * _ghost_planes(d, h, spacing, kernel) / rho0
                g = sign * plane_coef * _ghost_planes_slope(d, h, spacing, kernel) / rho0  # d d_k / d x_a = sign
                if face == 0:
                    f0, g0 = f, g
                elif face == 1:
                    f1, g1 = f, g
                elif face == 2:
                    f2, g2 = f, g
                elif face == 3:
                    f3, g3 = f, g
                elif face == 4:
                    f4, g4 = f, g
                else:
                    f5, g5 = f, g
        s1 = f0 + f1 + f2 + f3 + f4 + f5
        if s1 == 0.0:
            continue
        s2 = (f0 * (f1 + f2 + f3 + f4 + f5) + f1 * (f2 + f3 + f4 + f5) + f2 * (f3 + f4 + f5)
              + f3 * (f4 + f5) + f4 * f5)
        if s1 - edge_coef * s2 <= 0.0:
            continue
        grad[i, 0] = rho0 * ((1.0 - edge_coef * (s1 - f0)) * g0 + (1.0 - edge_coef * (s1 - f1)) * g1)
        grad[i, 1] = rho0 * ((1.0 - edge_coef * (s1 - f2)) * g2 + (1.0 - edge_coef * (s1 - f3)) * g3)
        grad[i, 2] = rho0 * ((1.0 - edge_coef * (s1 - f4)) * g4 + (1.0 - edge_coef * (s1 - f5)) * g5)


@njit(cache=True)
def wall_density(x, lo, hi, walled, h, spacing, plane_coef, edge_coef, rho0, rho, kernel=POLY6):
    """rho[i] += density of the (virtual) snow lattice continued beyond the walled faces.

    A ghost plane at distance z contributes ``plane_coef (h^2 - z^2)^4``, the
    poly6 kernel integrated over a plane of particles (areal density 1/s^2;
    ``kernel = WENDLAND``: the Wendland C2 kernel's plane integral);
    ``plane_coef`` is calibrated so that a particle of a lattice resting on a
    wall gets exactly rho_0 (``wall_plane_coef``).  Near an edge or a
    corner the ghost regions of two or three walls overlap; with f_k the
    ghost fraction (rho_k / rho_0) of wall k they are combined as
    ``rho_0 (sum_k f_k - gamma sum_{k<l} f_k f_l)`` (inclusion-exclusion with
    the overlap estimated from the product, gamma = ``edge_coef`` calibrated so
    that a lattice particle in an edge gets exactly rho_0,
    ``wall_edge_coef``).  Summing alone counts the overlap twice and
    pushes edge particles off the walls.  Without the ghost density, particles
    within h of a wall would lack density, carry no pressure and the interior
    would have to carry their weight.
    """
    for i in range(x.shape[0]):
        s1 = 0.0
        s2 = 0.0
        for face in range(6):
            if walled[face] == 0:
                continue
            a = face // 2
            d = x[i, a] - lo[a] if face % 2 == 0 else hi[a] - x[i, a]
            if d < h:
                f = plane_coef * _ghost_planes(d, h, spacing, kernel) / rho0
                s2 += s1 * f
                s1 += f
        if s1 > 0.0:
            rho[i] += rho0 * max(s1 - edge_coef * s2, 0.0)


# Calibration of ``wall_density`` (lattice sums, computed once per scene).

def wall_edge_coef(rho0: float, spacing: float, h: float, mass: float, plane_coef: float) -> float:
    """gamma of ``walls_bell2005.wall_density``: a lattice particle in the edge of two
    walls (s/2 from each) gets rho0 = rho_edge + rho0 (2 f - gamma f^2)."""
    k = int(math.ceil(h / spacing))
    z = spacing + spacing * np.arange(k + 2)
    f = plane_coef * np.where(z < h, (h * h - z * z) ** 4, 0.0).sum() / rho0
    edge = lattice_density(spacing, h, mass, 2) / rho0
    return (edge + 2 * f - 1.0) / (f * f)


def wall_plane_coef(rho0: float, spacing: float, h: float, mass: float) -> float:
    """Factor of ``walls_bell2005.wall_density`` that makes the first layer of a
    cubic lattice resting on a wall (centres s/2 from it) have density rho0:
    rho0 = (lattice sum over the half space) + coef * sum_k (h^2 - z_k^2)^4."""
    k = int(math.ceil(h / spacing))
    half = flat_surface_density(spacing, h, mass)
    z = 0.5 * spacing + 0.5 * spacing + spacing * np.arange(k + 2)
    planes = np.where(z < h, (h * h - z * z) ** 4, 0.0).sum()
    return (rho0 - half) / planes


def wall_coefs_wendland(rho0: float, spacing: float, h: float) -> tuple[float, float]:
    """(plane_coef, edge_coef) of ``wall_density`` with ``kernel = WENDLAND``, for a density summed with
    masses normalised so that the bulk lattice has rho0 (``density_multiphase``): the first layer on a
    wall and a particle in an edge get rho0 exactly (the calibration of ``wall_plane_coef`` and
    ``wall_edge_coef`` with the Wendland lattice sums)."""
    from .sph_kernels_wendland1995 import lattice_sum

    bulk = lattice_sum(spacing, h, 0)
    k = int(math.ceil(h / spacing))
    z = spacing + spacing * np.arange(k + 2)
    t = np.clip(1.0 - z / h, 0.0, None)
    planes = (t**5 * (1.0 - 1.5 * t + (4.0 / 7.0) * t * t)).sum()
    plane_coef = rho0 * (1.0 - lattice_sum(spacing, h, 1) / bulk) / planes
    f = plane_coef * planes / rho0
    edge = lattice_sum(spacing, h, 2) / bulk
    return plane_coef, (edge + 2 * f - 1.0) / (f * f)
