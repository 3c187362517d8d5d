"""Sintering force, paper eq. (8) (Takahashi & Fujishiro), as SPEC decides it.

::

    f_i = sum_j (q_i + q_j)/2 V_j theta_ij b_ij W_poly6(r_ij, h) (x_j - x_i)/|x_ij|     [N/m^3]

* direction: attraction of i towards j;
* ``theta_ij = (theta(T_i) + theta(T_j)) / 2`` with the sintering activity
  ``theta(T) = clamp((T - T_cold) / (T_warm - T_cold), 0, 1)``: 0 at or below
  the cold limit (dry cold snow does not stick), 1 from the warm limit (0 °C,
  wet snow) up.  The paper writes theta(T_j); the pair mean keeps the pair
  force antisymmetric (momentum conserved) and stands for the temperature of
  the neck between the two grains;
* ``b_ij = max(0, min(r_ij - s, (1 + beta) s - r_ij))``: the "penetration"
  (めり込み量) read as the stretch of the sintered neck between two grains in
  contact (contact distance s, the spacing).  It is 0 at contact, rises as
  the grains are pulled apart and falls back to 0 at the break distance
  (1 + beta) s: the force reaches only particles in or just beyond contact.
  A law that grew as grains are pressed together (the literal overlap) made
  snow collapse onto itself (measured: a resting block blew up after 0.4 s);
  this one holds grains at contact and never pulls them closer;
* q [N/m^4]: sintering coefficient of each material (snow, each body).

Snow-snow and snow-object pairs attract; pairs inside one body are skipped.
With the Bell-2005 contact repulsion below r = s this gives a bond with a
finite strength, beta s / 2 times the rest of the pair term: slow loads are
carried, a hard jerk tears it.

Bonds to bodies, linearly implicit (with ``simulation.contact_solver = "implicit"``).  A
body bonds far more strongly than snow to snow (stomp: 24x), and integrated explicitly
its bond is a stiff spring: the force limit held stomp's steps at 1.5 ms and, lifted,
the sole kept 44 instead of 53 particles at 2 ms and 24 at 3 ms.  The snow-object pairs
then go the way of the implicit contacts (``contact_implicit_bell2005``): their force
at the start of the step goes to the contacts' buffer (the force limit does not see
it) and each snow particle's contact step also takes the bond's stiffness::

    F_ij = C_ij b(r) (h^2 - r^2)^3 n_ij,    C_ij = poly6 (q_i + q_j)(theta_i + theta_j) V_i V_j / 4
    K_ij = dF/dr|_+ n n^T + (|F| / r) (I - n n^T)                         [N/m]

(n_ij = x_ij / r; ``F`` the pair's radial force, ``K`` its stiffness against a
displacement of i with j held).  The radial part is taken where it is positive only
(the rising half of b and the kernel's fall), so the 3x3 contact system stays positive
definite; the falling half of the band and the break stay explicit.  The transverse
part is the geometric stiffness of a pull |F| at distance r.  m dv_i = dt [F_i -
dt K_i (v_i - u_j + dv_i)] is then stable at any step for a particle held by its bond
(tests/test_sintering.py).

The bond is a spring without loss, and a body is a free-slip boundary for the snow's viscosity,
so a body resting on its bonds alone swayed across them for seconds (heat-drop's box: +-2 mm at
up to 5 cm/s; docs/physics.md#bond-damping).  With the implicit contacts each snow-body bond
therefore also has a dashpot across it (a Kelvin-Voigt neck)::

    F_d = -c_eff (I - n n^T) (v_i - v_j),   c = 2 zeta sqrt(k_s m_ij),   k_s = |F| / b = C' (h^2 - r^2)^3
    c_eff = min(c, k_t s / |v_t|)

(zeta = ``sintering.damping_ratio``, m_ij the pair's mean mass, C' the pull's coefficient): across
the bond only, so the pull-off stays the spring law's, and capped like the contacts' Coulomb
friction, so that it never holds more than the bond's pull (a jerk still tears snow off).  It
enters the contact step and the body's damping as ``dt K`` does.
"""

import math

from numba import njit, prange

from . import FASTMATH
from .sym3 import normal_tangential


@njit(inline="always", cache=True)
def activity(T, t_cold, inv_span):
    """theta(T) = clamp((T - T_cold) / (T_warm - T_cold), 0, 1); inv_span = 1 / (T_warm - T_cold)."""
    return min(max((T - t_cold) * inv_span, 0.0), 1.0)


@njit(cache=True)
def sintering_activity(T, t_cold, t_warm, theta):
    """theta[i] = clamp((T_i - T_cold) / (T_warm - T_cold), 0, 1)."""
    inv = 1.0 / (t_warm - t_cold)
    for i in range(T.shape[0]):
        theta[i] = activity(T[i], t_cold, inv)


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def sintering_acceleration(x, m, rho, theta, q, body, nbr_start, nbr, h2, poly6_coef, contact, reach, acc,
                           acc_body=None):
    """acc[i] += f_i^sint / rho_i [m/s^2]; contact = s, reach = (1 + beta) s [m].

    acc_body (None: acc): where the pairs with an object particle in them (snow-object, and
    object-object of two bodies) add theirs instead -- the implicit contacts' buffer, for
    the bonds to bodies integrated with the contacts (module docstring).

    Written without branches on the pair: b_ij = max(0, ...) is 0 outside the
    band contact < r < reach, theta = 0 makes the term 0, and a pair inside one
    body is multiplied by 0.  About 40 % of the neighbour pairs of a packing
    fall in the band (beta = 0.5), so a band test mispredicts often; the
    branch-free loop ran 1.5-2x faster on the stomp scene (docs/performance.md).
    """
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        bi = body[i]
        thi = theta[i]
        qi = q[i]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        ox = 0.0  # the pairs with an object particle
        oy = 0.0
        oz = 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = x[j, 0] - xi
            dy = x[j, 1] - yi
            dz = x[j, 2] - zi
            r2 = dx * dx + dy * dy + dz * dz
            r = math.sqrt(r2)
            b = max(min(r - contact, reach - r), 0.0)  # 0 outside the band, so r > contact > 0 below
            bj = body[j]
            other = 0.0 if (bi >= 0 and bj == bi) else 1.0
            d = max(h2 - r2, 0.0)  # poly6 without its coefficient (applied once below)
            c = other * (qi + q[j]) * (thi + theta[j]) * m[j] / rho[j] * b * (d * d * d) / max(r, contact)
            if acc_body is None:  # pruned at compile time: the loop of all pairs in one sum
                fx += c * dx
                fy += c * dy
                fz += c * dz
            else:
                co = c if (bi >= 0 or bj >= 0) else 0.0
                cs = c - co
                fx += cs * dx
                fy += cs * dy
                fz += cs * dz
                ox += co * dx
                oy += co * dy
                oz += co * dz
        inv = 0.25 * poly6_coef / rho[i]  # the two pair means (q_i + q_j)/2 and (theta_i + theta_j)/2
        acc[i, 0] += fx * inv
        acc[i, 1] += fy * inv
        acc[i, 2] += fz * inv
        if acc_body is not None:
            acc_body[i, 0] += ox * inv
            acc_body[i, 1] += oy * inv
            acc_body[i, 2] += oz * inv


@njit(inline="always", cache=True)
def bond_stiffness(x, m, rho, theta, q, i, j, h2, poly6_coef, contact, reach, zeta):
    """The bond of pair (i, j) as a spring and dashpot: (k_n, k_t, n_x, n_y, n_z, c) with K_ij = k_n n n^T +
    k_t (I - n n^T) [N/m] its stiffness against a displacement of i (j held), n = x_ij / r, and c =
    2 zeta sqrt(k_s m_ij) [N s/m] its damping (k_s = |F| / b the neck's secant stiffness, m_ij the
    pair's mean mass; module docstring); all 0 outside the band contact < r < reach."""
    dx = x[i, 0] - x[j, 0]
    dy = x[i, 1] - x[j, 1]
    dz = x[i, 2] - x[j, 2]
    r2 = dx * dx + dy * dy + dz * dz
    r = math.sqrt(r2)
    rise = r - contact
    fall = reach - r
    b = min(rise, fall)
    d = h2 - r2
    if b <= 0.0 or d <= 0.0:
        return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0
    c = (0.25 * poly6_coef * (q[i] + q[j]) * (theta[i] + theta[j]) * m[i] / rho[i] * m[j] / rho[j])
    slope = 1.0 if rise < fall else -1.0  # db/dr
    ks = c * d * d * d  # |F| / b
    f = ks * b  # the pull |F|
    kn = c * d * d * (slope * d - 6.0 * r * b)  # d|F|/dr
    inv_r = 1.0 / r
    damping = 2.0 * zeta * math.sqrt(ks * 0.5 * (m[i] + m[j]))
    return max(kn, 0.0), f * inv_r, dx * inv_r, dy * inv_r, dz * inv_r, damping


@njit(inline="always", cache=True)
def dashpot(c, kt, contact, nx, ny, nz, wx, wy, wz):
    """The bond's dashpot across it at the relative velocity w [m/s]: min(c, |F| / |w_t|) [N s/m], the
    viscous coefficient c capped so that its force stays below the bond's pull |F| (>= kt s), as the
    contacts' friction min(k_t, mu f_n / |v_t|): it stills a swaying body but cannot hold snow that a
    jerk tears off."""
    wn = wx * nx + wy * ny + wz * nz
    tx, ty, tz = wx - wn * nx, wy - wn * ny, wz - wn * nz
    vt = math.sqrt(tx * tx + ty * ty + tz * tz)
    cap = kt * contact  # a lower bound of |F| = kt r in the band
    if c * vt > cap:
        return cap / vt
    return c


@njit(inline="always", cache=True)
def spring_apply(kn, kt, nx, ny, nz, wx, wy, wz):
    """(k_n n n^T + k_t (I - n n^T)) w."""
    s = (kn - kt) * (wx * nx + wy * ny + wz * nz)
    return kt * wx + s * nx, kt * wy + s * ny, kt * wz + s * nz


@njit(parallel=True, cache=True)
def bond_linearisation(x, v, m, rho, theta, q, body, nbr_start, nbr, h2, poly6_coef, contact, reach, zeta, kmat, kw,
                       cmat, cw):
    """Per snow particle i, the stiffness and damping of its bonds to object particles and their pull:
    kmat[i] = sum_j K_ij (xx, xy, xz, yy, yz, zz) [N/m], kw[i] = sum_j K_ij (v_i - v_j) [N/s],
    cmat[i] = sum_j c_ij (I - n n^T) [N s/m], cw[i] = sum_j c_ij (I - n n^T) (v_i - v_j) [N]
    (``bond_stiffness``; v: the start-of-step velocities).  Object rows are 0.  The implicit
    contacts add (dt^2 kmat + dt cmat) / m to their matrix and -(dt^2 kw + dt cw) / m to their
    right-hand side."""
    for i in prange(x.shape[0]):
        k0 = k1 = k2 = k3 = k4 = k5 = 0.0
        c0 = c1 = c2 = c3 = c4 = c5 = 0.0
        wx = wy = wz = 0.0
        ux = uy = uz = 0.0
        if body[i] < 0:
            for k in range(nbr_start[i], nbr_start[i + 1]):
                j = nbr[k]
                if body[j] < 0:
                    continue
                kn, kt, nx, ny, nz, c = bond_stiffness(x, m, rho, theta, q, i, j, h2, poly6_coef, contact, reach,
                                                       zeta)
                e = normal_tangential(kn, kt, nx, ny, nz)
                k0, k1, k2 = k0 + e[0], k1 + e[1], k2 + e[2]
                k3, k4, k5 = k3 + e[3], k4 + e[4], k5 + e[5]
                rx, ry, rz = v[i, 0] - v[j, 0], v[i, 1] - v[j, 1], v[i, 2] - v[j, 2]
                c = dashpot(c, kt, contact, nx, ny, nz, rx, ry, rz)
                e = normal_tangential(0.0, c, nx, ny, nz)
                c0, c1, c2 = c0 + e[0], c1 + e[1], c2 + e[2]
                c3, c4, c5 = c3 + e[3], c4 + e[4], c5 + e[5]
                ex, ey, ez = spring_apply(kn, kt, nx, ny, nz, rx, ry, rz)
                wx += ex
                wy += ey
                wz += ez
                ex, ey, ez = spring_apply(0.0, c, nx, ny, nz, rx, ry, rz)
                ux += ex
                uy += ey
                uz += ez
        kmat[i, 0], kmat[i, 1], kmat[i, 2], kmat[i, 3], kmat[i, 4], kmat[i, 5] = k0, k1, k2, k3, k4, k5
        cmat[i, 0], cmat[i, 1], cmat[i, 2], cmat[i, 3], cmat[i, 4], cmat[i, 5] = c0, c1, c2, c3, c4, c5
        kw[i, 0], kw[i, 1], kw[i, 2] = wx, wy, wz
        cw[i, 0], cw[i, 1], cw[i, 2] = ux, uy, uz


@njit(parallel=True, cache=True)
def bond_reaction(x, v, v_new, m, rho, theta, q, body, nbr_start, nbr, h2, poly6_coef, contact, reach, zeta, dt,
                  force_obj, damp):
    """force_obj[i] += the implicit part of the bonds on object particle i [N]; damp[i] += sum_j (dt K_ij + C_ij)
    [N s/m], C_ij = c_ij (I - n n^T) the bond's dashpot.

    v: start-of-step velocities, v_new: the snow's velocities after the step's solves.  Snow
    particle j received -(dt K_ij + C_ij) (v_j - v_i + dv_j) on top of the bond's start-of-step
    force (``bond_linearisation``); the object particle i takes the opposite, and ``-(dt K_ij +
    C_ij) dv_i`` more if its own velocity changes by dv_i (damp, for ``RigidBodies.advance``; as
    ``contact_implicit_bell2005.implicit_contact_reaction``).  Snow rows are not touched.
    """
    for i in prange(x.shape[0]):
        if body[i] < 0:
            continue
        fx = fy = fz = 0.0
        d0 = d1 = d2 = d3 = d4 = d5 = 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            if body[j] >= 0:
                continue
            kn, kt, nx, ny, nz, c = bond_stiffness(x, m, rho, theta, q, j, i, h2, poly6_coef, contact, reach, zeta)
            c = dashpot(c, kt, contact, nx, ny, nz, v[j, 0] - v[i, 0], v[j, 1] - v[i, 1], v[j, 2] - v[i, 2])
            kn = dt * kn  # the spring over the step and the dashpot across the bond: dt K + c (I - n n^T)
            kt = dt * kt + c
            wx = v_new[j, 0] - v[i, 0]  # (v_j - v_i) + dv_j
            wy = v_new[j, 1] - v[i, 1]
            wz = v_new[j, 2] - v[i, 2]
            ex, ey, ez = spring_apply(kn, kt, nx, ny, nz, wx, wy, wz)
            fx += ex
            fy += ey
            fz += ez
            e = normal_tangential(kn, kt, nx, ny, nz)
            d0, d1, d2 = d0 + e[0], d1 + e[1], d2 + e[2]
            d3, d4, d5 = d3 + e[3], d4 + e[4], d5 + e[5]
        force_obj[i, 0] += fx
        force_obj[i, 1] += fy
        force_obj[i, 2] += fz
        damp[i, 0] += d0
        damp[i, 1] += d1
        damp[i, 2] += d2
        damp[i, 3] += d3
        damp[i, 4] += d4
        damp[i, 5] += d5
