"""Snow-object coupling, eq. (7), after Bell, Yu & Mucha 2005.

For a snow particle i and an object particle j (each of radius r = s/2) with
overlap ``xi = 2r - |x_ij|`` > 0 and normal ``n = (x_i - x_j)/|x_ij|``:

* repulsion ``f_n = k_r xi n``, damping ``f_d = -k_d (v_ij . n) n``
  (normal part clamped at 0: contact pushes, never pulls);
* friction ``f_u = -min(mu_f |f_n + f_d|, k_t |v_t|) v_t/|v_t|``, v_t the
  tangential part of v_ij = v_i - v_j, mu_f the body's friction;
* ``k_d = 2 zeta sqrt(k_r m)``, ``k_t = 2 zeta_t sqrt(k_r m)`` with m the mean
  SPH mass of the pair.

The pair force is antisymmetric (f_ji = -f_ij), so the equal and opposite force
acts on the object particle, and from there (with its torque) on the body.
Pairs of two snow or two object particles are skipped.
"""

import math

from numba import njit, prange

from . import OBJECT


@njit(inline="always", cache=True)
def pair_contact(x, v, m, i, j, radius, k_r, zeta, zeta_t):
    """Bell-2005 contact of particles i and j (contact radii ``radius[i]``, ``radius[j]`` [m]), seen from i.

    Returns (overlap xi [m], n = (x_i - x_j)/|x_ij|, w = v_i - v_j [m/s], v_n = w . n [m/s],
    k_d, k_t [N s/m] of the mean mass, f_n = k_r xi - k_d v_n [N], unclamped); xi <= 0 when
    the particles do not touch (the other values are then not computed).
    """
    dx = x[i, 0] - x[j, 0]
    dy = x[i, 1] - x[j, 1]
    dz = x[i, 2] - x[j, 2]
    r = math.sqrt(dx * dx + dy * dy + dz * dz)
    ov = radius[i] + radius[j] - r
    if ov <= 0.0 or r <= 0.0:
        return -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    nx, ny, nz = dx / r, dy / r, dz / r
    wx = v[i, 0] - v[j, 0]
    wy = v[i, 1] - v[j, 1]
    wz = v[i, 2] - v[j, 2]
    vn = wx * nx + wy * ny + wz * nz
    root = math.sqrt(k_r * 0.5 * (m[i] + m[j]))
    kd = 2.0 * zeta * root
    return ov, nx, ny, nz, wx, wy, wz, vn, kd, 2.0 * zeta_t * root, k_r * ov - kd * vn


@njit(inline="always", cache=True)
def pair_approach(x, v, i, j, radius, fraction):
    """(max(g_ij, 0) + fraction d_ij) / c_ij [s] for a pair closing at c_ij > 0, else inf (``coupling_forces``)."""
    dx = x[i, 0] - x[j, 0]
    dy = x[i, 1] - x[j, 1]
    dz = x[i, 2] - x[j, 2]
    r = math.sqrt(dx * dx + dy * dy + dz * dz)
    if r <= 0.0:
        return math.inf
    closing = -((v[i, 0] - v[j, 0]) * dx + (v[i, 1] - v[j, 1]) * dy + (v[i, 2] - v[j, 2]) * dz) / r
    if closing <= 0.0:
        return math.inf
    d = radius[i] + radius[j]
    return (max(r - d, 0.0) + fraction * d) / closing


@njit(parallel=True, cache=True)
def coupling_forces(x, v, m, phase, friction, nbr_start, nbr, radius, k_r, zeta, zeta_t, acc, force_obj, fraction=0.0,
                    t_min=None):
    """Snow i: acc[i] += F_i / m_i.  Object i: force_obj[i] = F_i [N] (overwritten).

    t_min, if given (None: not computed), receives the approach time of every snow particle in the
    same pass: t_min[i] = min over the object neighbours j closing on i of
    (max(g_ij, 0) + fraction d_ij) / c_ij [s], with d_ij = radius_i + radius_j the contact
    distance, g_ij = |x_ij| - d_ij the gap and c_ij = -(v_i - v_j) . x_ij / |x_ij| > 0 the closing
    speed: the time in which the pair closes its gap and then ``fraction`` of its contact
    distance.  Object particles, and snow with no closing object neighbour, get inf.  The bound
    min_i t_min[i] is a contact Courant condition (as in discrete-element methods): no step carries
    a body more than ``fraction`` of a contact distance into the snow it meets.  The contacts, and
    the solves after them, see the start-of-step contact set and the body's start-of-step
    velocity, so what a step skips of an impact is lost to them (docs/physics.md#contact-approach).
    """
    for i in prange(x.shape[0]):
        snow_i = phase[i] != OBJECT
        fx = 0.0
        fy = 0.0
        fz = 0.0
        best = math.inf
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            if (phase[j] != OBJECT) == snow_i:
                continue
            if t_min is not None and snow_i:
                best = min(best, pair_approach(x, v, i, j, radius, fraction))
            ov, nx, ny, nz, wx, wy, wz, vn, kd, kt, fn = pair_contact(x, v, m, i, j, radius, k_r, zeta, zeta_t)
            if ov <= 0.0:
                continue
            if fn < 0.0:
                fn = 0.0
            tx, ty, tz = wx - vn * nx, wy - vn * ny, wz - vn * nz
            vt = math.sqrt(tx * tx + ty * ty + tz * tz)
            fx += fn * nx
            fy += fn * ny
            fz += fn * nz
            if vt > 0.0:
                ft = min(max(friction[i], friction[j]) * fn, kt * vt) / vt
                fx -= ft * tx
                fy -= ft * ty
                fz -= ft * tz
        if t_min is not None:
            t_min[i] = best
        if snow_i:
            acc[i, 0] += fx / m[i]
            acc[i, 1] += fy / m[i]
            acc[i, 2] += fz / m[i]
        else:
            force_obj[i, 0] = fx
            force_obj[i, 1] = fy
            force_obj[i, 2] = fz
