"""An energy-conserving explicit pressure force: the gradient of the energy the density defines.

With the summation density ``rho_i = sum_j m_j W_poly6(r_ij) + rho_ghost(x_i)``
(``pressure_mueller2003.density_summation`` and the walls' ghost lattice,
``walls_bell2005.wall_density``) and the equation of state ``p = k (rho - rho_0)``
(clamped at 0: no tension), the internal energy ``E = sum_i m_i u(rho_i)`` with
``du/drho = p / rho^2`` is a function of the positions alone.  Its negative gradient is
the pressure force (Monaghan 1992; Price 2012, J. Comput. Phys. 231, eq. 3.37)::

    a_i = - sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad_i W_poly6(x_i - x_j, h)
          - (p_i / rho_i^2) grad_i rho_ghost(x_i)                   (walls_bell2005)

so that, with gravity, kinetic + potential + internal energy is conserved by the
semi-discrete equations, and symplectic Euler keeps it bounded.  Müller's force
(``pressure_mueller2003``) takes the gradient of the *spiky* kernel against the
*poly6* density and leaves the ghost density without a force: neither is the
gradient of an energy, and a collapsing column gained kinetic energy exponentially
(+0.65 J where 0.15 J of potential energy was released, 8,000 particles; measured
with ``benchmarks/energy_collapse.py``, docs/physics.md "Energy").
"""

from numba import njit, prange


@njit(parallel=True, cache=True)
def pressure_gravity_acceleration(x, m, rho, p, nbr_start, nbr, h2, poly6_coef, gravity, acc):
    """acc[i] = - sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad_i W_poly6 + g [m/s^2] (overwrites acc).

    grad_i W_poly6(r) = -6 coef (h^2 - r^2)^2 (x_i - x_j) for r < h.
    """
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        qi = p[i] / (rho[i] * rho[i])
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            if j == i:
                continue
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            dz = zi - x[j, 2]
            d = h2 - (dx * dx + dy * dy + dz * dz)
            if d <= 0.0:
                continue
            # - m_j (q_i + q_j) grad W = + 6 coef m_j (q_i + q_j) d^2 (x_i - x_j)
            c = 6.0 * poly6_coef * m[j] * (qi + p[j] / (rho[j] * rho[j])) * d * d
            fx += c * dx
            fy += c * dy
            fz += c * dz
        acc[i, 0] = fx + gravity[0]
        acc[i, 1] = fy + gravity[1]
        acc[i, 2] = fz + gravity[2]
