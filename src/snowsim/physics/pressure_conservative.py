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

Implicit (backward Euler, ``simulation.pressure_solver = "implicit"``): the same force at the
end-of-step pressure, and the end-of-step density from the exact time derivative of the
summation density, ``D rho_i / Dt = sum_j m_j (v_i - v_j) . G_ij + v_i . g_i`` with
``G_ij = grad_i W_poly6(x_i - x_j)`` and ``g_i = grad_i rho_ghost(x_i)`` (the walls are at
rest): the adjoint of the force, as the continuity equation of ``pressure_implicit_euler`` is
of Müller's.  With ``a_i(p)`` the pressure acceleration above and v* the velocity after every
other force::

    rho_i(p) = rho_i + dt [sum_j m_j (v*_i - v*_j) . G_ij + g_i . v*_i]
                     + dt^2 [sum_j m_j (a_i - a_j) . G_ij + g_i . a_i]

and ``p_i / k = rho_i(p) - rho_0`` is solved by relaxed Jacobi
(``pressure_implicit_euler.ImplicitPressure``) with the diagonal ``d_i = -dr_i/dp_i``::

    d_i = 1/k + (dt / rho_i)^2 (S_i . M_i S_i + m_i sum_j m_j G_ij . M_j G_ij),
    S_i = sum_j m_j G_ij + g_i

(M_i: the contact mobility of a snow particle, 0 for object particles, whose velocity the
pressure does not change).
"""

from numba import njit, prange

from . import FASTMATH, OBJECT
from .pressure_implicit_common import pair_sums, projected_update
from .sym3 import sym3_quad


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def pair_mass_gradients(x, m, nbr_start, nbr, h2, poly6_coef, mgrad):
    """mgrad[k] = m_j G_ij = m_j grad_i W_poly6(x_i - x_j) for neighbour pair k = (i, j) [kg/m^4];
    grad_i W_poly6 = -6 coef (h^2 - r^2)^2 (x_i - x_j) for r < h, else 0 (and 0 for j = i).

    Computed once per step and read by the force and the implicit solve's every sweep.
    """
    c6 = 6.0 * poly6_coef
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            dz = zi - x[j, 2]
            d = h2 - (dx * dx + dy * dy + dz * dz)
            c = -c6 * m[j] * d * d if d > 0.0 else 0.0
            mgrad[k, 0] = c * dx
            mgrad[k, 1] = c * dy
            mgrad[k, 2] = c * dz


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def pressure_gravity_acceleration(rho, p, nbr_start, nbr, mgrad, ghost_grad, gravity, acc):
    """acc[i] = - sum_j (q_i + q_j) m_j G_ij - q_i g_i + g [m/s^2] (overwrites acc), q = p / rho^2
    [m^5/(kg s^2)], mgrad[k] = m_j G_ij (``pair_mass_gradients``), g_i = ghost_grad[i] = grad_i
    rho_ghost (``walls_bell2005.wall_density_gradient``)."""
    for i in prange(rho.shape[0]):
        qi = p[i] / (rho[i] * rho[i])
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            c = qi + p[j] / (rho[j] * rho[j])
            fx -= c * mgrad[k, 0]
            fy -= c * mgrad[k, 1]
            fz -= c * mgrad[k, 2]
        acc[i, 0] = fx - qi * ghost_grad[i, 0] + gravity[0]
        acc[i, 1] = fy - qi * ghost_grad[i, 1] + gravity[1]
        acc[i, 2] = fz - qi * ghost_grad[i, 2] + gravity[2]


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def implicit_system(m, rho, v, phase, minv, nbr_start, nbr, mgrad, ghost_grad, rho0, dt, inv_k, source, diag):
    """source[i] = rho_i + dt (sum_j m_j (v_i - v_j) . G_ij + g_i . v_i) - rho_0 [kg/m^3];
    diag[i] = d_i [kg/(m^3 Pa)] (module docstring).

    v: the velocity after every force but pressure; minv: per-particle contact mobility
    (symmetric 3x3 as xx, xy, xz, yy, yz, zz; ``pressure_implicit_euler.ImplicitPressure.solve``).
    """
    for i in prange(rho.shape[0]):
        gx, gy, gz = ghost_grad[i, 0], ghost_grad[i, 1], ghost_grad[i, 2]
        div, sx, sy, sz, s2 = pair_sums(i, v, m, phase, minv, nbr_start, nbr, mgrad,  # s2: m_j G . M_j G
                                        v[i, 0] * gx + v[i, 1] * gy + v[i, 2] * gz, gx, gy, gz)
        ss = sym3_quad(minv, i, sx, sy, sz) if phase[i] != OBJECT else 0.0
        source[i] = rho[i] + dt * div - rho0
        diag[i] = inv_k + (dt / rho[i]) ** 2 * (ss + m[i] * s2)


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def implicit_jacobi_sweep(rho, p, a_p, nbr_start, nbr, mgrad, ghost_grad, source, diag, dt, inv_k, omega, clamp,
                          p_new):
    """One relaxed Jacobi sweep; returns (sum of |r_i| over active particles, active count).

    a_p: the velocity change per dt that p causes, M_i a_i(p), 0 on object particles.
    r_i = source_i + dt^2 (sum_j m_j (a_i - a_j) . G_ij + g_i . a_i) - p_i / k;
    p_new_i = p_i + omega r_i / d_i, clamped at 0 when ``clamp`` (a particle clamped at 0 with
    r_i <= 0 is expanding and not active), as ``pressure_implicit_euler.pressure_jacobi_sweep``.
    """
    dt2 = dt * dt
    err = 0.0
    count = 0
    for i in prange(rho.shape[0]):
        ax, ay, az = a_p[i, 0], a_p[i, 1], a_p[i, 2]
        s = ax * ghost_grad[i, 0] + ay * ghost_grad[i, 1] + az * ghost_grad[i, 2]
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            s += (ax - a_p[j, 0]) * mgrad[k, 0] + (ay - a_p[j, 1]) * mgrad[k, 1] + (az - a_p[j, 2]) * mgrad[k, 2]
        r = source[i] + dt2 * s - p[i] * inv_k
        p_new[i], active = projected_update(p[i], r, diag[i], omega, clamp)
        if active == 1:
            err += abs(r)
            count += 1
    return err, count
