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

from . import FASTMATH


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
def sintering_acceleration(x, m, rho, theta, q, body, nbr_start, nbr, h2, poly6_coef, contact, reach, acc):
    """acc[i] += f_i^sint / rho_i [m/s^2]; contact = s, reach = (1 + beta) s [m].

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
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = x[j, 0] - xi
            dy = x[j, 1] - yi
            dz = x[j, 2] - zi
            r2 = dx * dx + dy * dy + dz * dz
            r = math.sqrt(r2)
            b = max(min(r - contact, reach - r), 0.0)  # 0 outside the band, so r > contact > 0 below
            other = 0.0 if (bi >= 0 and body[j] == bi) else 1.0
            d = max(h2 - r2, 0.0)  # poly6 without its coefficient (applied once below)
            c = other * (qi + q[j]) * (thi + theta[j]) * m[j] / rho[j] * b * (d * d * d) / max(r, contact)
            fx += c * dx
            fy += c * dy
            fz += c * dz
        inv = 0.25 * poly6_coef / rho[i]  # the two pair means (q_i + q_j)/2 and (theta_i + theta_j)/2
        acc[i, 0] += fx * inv
        acc[i, 1] += fy * inv
        acc[i, 2] += fz * inv
