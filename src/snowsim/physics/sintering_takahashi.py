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
"""

import math

from numba import njit, prange

from .sph_kernels_mueller2003 import w_poly6


@njit(parallel=True, cache=True)
def sintering_activity(T, t_cold, t_warm, theta):
    """theta[i] = clamp((T_i - T_cold) / (T_warm - T_cold), 0, 1)."""
    inv = 1.0 / (t_warm - t_cold)
    for i in prange(T.shape[0]):
        theta[i] = min(max((T[i] - t_cold) * inv, 0.0), 1.0)


@njit(parallel=True, cache=True)
def sintering_acceleration(x, m, rho, theta, q, body, nbr_start, nbr, h2, poly6_coef, contact, reach, acc):
    """acc[i] += f_i^sint / rho_i [m/s^2]; contact = s, reach = (1 + beta) s [m].

    Only pairs with contact < r < reach pull (b_ij > 0): the band is tested on r^2
    before the square root.
    """
    contact2 = contact * contact
    reach2 = reach * reach
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        bi = body[i]
        thi = theta[i]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            th = 0.5 * (thi + theta[j])
            if th <= 0.0 or (bi >= 0 and body[j] == bi):
                continue
            dx = x[j, 0] - xi
            dy = x[j, 1] - yi
            dz = x[j, 2] - zi
            r2 = dx * dx + dy * dy + dz * dz
            if r2 <= contact2 or r2 >= reach2:
                continue
            r = math.sqrt(r2)
            b = min(r - contact, reach - r)
            c = 0.5 * (q[i] + q[j]) * m[j] / rho[j] * th * b * w_poly6(r2, h2, poly6_coef) / r
            fx += c * dx
            fy += c * dy
            fz += c * dz
        inv = 1.0 / rho[i]
        acc[i, 0] += fx * inv
        acc[i, 1] += fy * inv
        acc[i, 2] += fz * inv
