"""Bell-2005 contact springs (walls and snow-object pairs) integrated linearly implicitly.

The contact law is that of ``walls_bell2005`` and ``coupling_bell2005``:
normal force ``[k_r xi - k_d v_rel.n]_+`` and friction
``-min(mu_f f_n, k_t |v_t|) v_t/|v_t|``.  Explicit (symplectic Euler) it needs
``dt < 1.24 sqrt(m / k_r)`` per spring.  Here every snow particle i takes one
backward-Euler step of its own contacts, linearised about the start of the
step with the partners' velocities u_c held (a wall is at rest, an object
particle moves with its body)::

    m_i dv_i = dt [F_i + C_i dv_i + dt K_i (v_i - u + dv_i)]

with F_i every explicit force on i (contacts included, ``acc``), the contact
stiffness ``K_i = -sum_c k_r n_c n_c^T`` and damping
``C_i = -sum_c (k_d n_c n_c^T + c_t,c (I - n_c n_c^T))`` over the contacts that
push (f_n > 0).  Friction enters as the viscous coefficient
``c_t = min(k_t, mu_f f_n / |v_t|)``: k_t in the sticking (viscous) regime,
the secant of the Coulomb law when sliding -- the same force at the start of
the step, and implicitly it can slow a sliding particle to rest but never
reverse it.  So::

    (I + dt/m_i sum_c [(k_d + dt k_r) N_c + c_t,c T_c]) dv_i
        = dt acc_i - dt^2 k_r/m_i sum_c N_c (v_i - u_c)

a symmetric positive definite 3x3 system per particle (solved in closed form).
A single spring against a wall is then stable for any dt (the usual backward-
Euler damping of the contact oscillation).  The pair force the snow particle
actually receives, ``F_c + C_c dv_i + dt K_c (v_i - u_c + dv_i)``, is what
``implicit_contact_reaction`` puts, with the opposite sign, on the object
particle, so momentum is exchanged exactly as between the pair.
"""

import math

from numba import njit, prange

from . import OBJECT
from .coupling_bell2005 import pair_contact
from .sym3 import normal_tangential, store6, sym3_apply, sym3_inverse
from .walls_bell2005 import wall_face


@njit(inline="always", cache=True)
def _friction_coefficient(kt, vt, mu, fn):
    """c_t = min(k_t, mu f_n / |v_t|): viscous when sticking, the Coulomb secant when sliding [N s/m];
    0 without friction (mu f_n = 0), also at rest."""
    if mu * fn <= 0.0:
        return 0.0
    if vt > 0.0 and kt * vt > mu * fn:
        return mu * fn / vt
    return kt


@njit(inline="always", cache=True)
def _contact_terms(nx, ny, nz, vn, fn, vt, mu, kd, kt, k_r, dt, mi):
    """One pushing contact's terms: A (xx, xy, xz, yy, yz, zz) and b increments."""
    a = normal_tangential(dt * (kd + dt * k_r) / mi, dt * _friction_coefficient(kt, vt, mu, fn) / mi, nx, ny, nz)
    s = dt * dt * k_r / mi * vn
    return a[0], a[1], a[2], a[3], a[4], a[5], -s * nx, -s * ny, -s * nz


IDENTITY6 = (1.0, 0.0, 0.0, 1.0, 0.0, 1.0)

PREDICTIVE_MARGIN = 0.01
"""With ``predictive``, a wall within this share of the contact radius of touching is a contact too
(heat-drop: particles resting against a side wall sit within 1e-5 m of it, at 0.002 of the radius,
and switched contact every other step at Courant 4.5-5 without the margin; 0.01 and 0.05 both
stopped it, docs/physics.md#predictive-wall-contacts)."""


@njit(inline="always", cache=True)
def _add9(s, e):
    """Element-wise sum of two 9-tuples."""
    return (s[0] + e[0], s[1] + e[1], s[2] + e[2], s[3] + e[3], s[4] + e[4], s[5] + e[5], s[6] + e[6],
            s[7] + e[7], s[8] + e[8])


@njit(parallel=True, cache=True)
def implicit_contact_velocity(x, v, v_other, m, phase, friction, nbr_start, nbr, radius, k_r, zeta, zeta_t, lo, hi,
                              walled, wall_friction, acc_c, dt, v_out, amat, minv, kmat=None, kw=None, cmat=None,
                              cw=None, predictive=False):
    """v_out[i] = v_i + dv_i for snow particles (see the module docstring), v_out[i] = v_other_i for objects [m/s].

    v: velocities at the start of the step (the contacts are linearised about them); v_other: the
    velocities after every other force of the step (so dt acc_i = v_other_i - v_i + dt acc_c_i);
    acc_c: the explicit contact accelerations at the start of the step [m/s^2].
    amat: each particle's matrix A_i, (xx, xy, xz, yy, yz, zz), shape (n, 6) (identity without
    contacts and for object particles), for the implicit viscosity solve, which adds it to its mass term.
    minv: the inverse of each particle's matrix, shape (n, 6) (identity
    without contacts and for object particles): a later velocity change dv' of particle i (the
    pressure's) passes the contacts as A_i^-1 dv' (``pressure_implicit_euler``).
    kmat, kw (None: none): further springs to the objects, taken in the same step -- the bonds
    of ``sintering_takahashi.bond_linearisation``: A_i += dt^2 kmat_i / m_i, b_i -= dt^2 kw_i / m_i
    (their start-of-step force is in acc_c); cmat, cw (with kmat): their dashpots, A_i += dt cmat_i / m_i,
    b_i -= dt cw_i / m_i.
    predictive: a wall is a contact of the step also when the particle does not touch it yet
    (ov <= 0) but is within ``PREDICTIVE_MARGIN`` of its radius of touching (ov > -PREDICTIVE_MARGIN r),
    or reaches it within the step at its velocity after the explicit forces (ov_end = ov - dt
    v_other . n > 0).  Its spring and damping then act on the motion of the step from the start
    position (its end penetration at most the gap deeper than the law's), its Coulomb limit is the
    predicted force k_r ov_end (no friction if that is not positive).  Without it, a particle
    resting at the contact distance is in contact one step (stiff along n: the implicit pressure
    barely moves it) and out of it the next (the pressure pushes it 16x harder), a period-2
    chatter: heat-drop at Courant 4 took 9.3 CG iterations a step instead of 4.4
    (docs/physics.md#predictive-wall-contacts).
    """
    for i in prange(x.shape[0]):
        if phase[i] == OBJECT:
            v_out[i, 0] = v_other[i, 0]
            v_out[i, 1] = v_other[i, 1]
            v_out[i, 2] = v_other[i, 2]
            store6(minv, i, IDENTITY6)
            store6(amat, i, IDENTITY6)
            continue
        mi = m[i]
        # e = (A as xx, xy, xz, yy, yz, zz; b), summed over the contacts
        e = (1.0, 0.0, 0.0, 1.0, 0.0, 1.0, v_other[i, 0] - v[i, 0] + dt * acc_c[i, 0],
             v_other[i, 1] - v[i, 1] + dt * acc_c[i, 1], v_other[i, 2] - v[i, 2] + dt * acc_c[i, 2])
        vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
        # walls (at rest)
        kdw = 2.0 * zeta * math.sqrt(k_r * mi)
        ktw = 2.0 * zeta_t * math.sqrt(k_r * mi)
        for face in range(6):
            if walled[face] == 0:
                continue
            a = face // 2
            sign, d = wall_face(face, x[i, a], lo[a], hi[a])
            ov = radius[i] - d
            # predictive: a wall within PREDICTIVE_MARGIN of touching, or one that the particle reaches
            # within the step at its velocity after the explicit forces (v_other), is a contact too
            ov_end = ov - dt * v_other[i, a] * sign
            if ov <= 0.0 and not (predictive and (ov > -PREDICTIVE_MARGIN * radius[i] or ov_end > 0.0)):
                continue
            nx = sign if a == 0 else 0.0
            ny = sign if a == 1 else 0.0
            nz = sign if a == 2 else 0.0
            vn = vx * nx + vy * ny + vz * nz
            if ov > 0.0:
                fn = k_r * ov - kdw * vn
                if fn <= 0.0:
                    continue
            else:  # a predicted contact: its Coulomb limit from the force it would reach (0: no friction)
                fn = max(k_r * ov_end, 0.0)
            tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz
            vt = math.sqrt(tx * tx + ty * ty + tz * tz)
            e = _add9(e, _contact_terms(nx, ny, nz, vn, fn, vt, wall_friction, kdw, ktw, k_r, dt, mi))
        # object particles (moving with their body)
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            if phase[j] != OBJECT:
                continue
            ov, nx, ny, nz, wx, wy, wz, vn, kd, kt, fn = pair_contact(x, v, m, i, j, radius, k_r, zeta, zeta_t)
            if ov <= 0.0 or fn <= 0.0:
                continue
            tx, ty, tz = wx - vn * nx, wy - vn * ny, wz - vn * nz
            vt = math.sqrt(tx * tx + ty * ty + tz * tz)
            e = _add9(e, _contact_terms(nx, ny, nz, vn, fn, vt, max(friction[i], friction[j]), kd, kt, k_r, dt,
                                        mi))
        if kmat is not None:  # the bonds to objects (springs held at the objects' velocities)
            c = dt * dt / mi
            e = _add9(e, (c * kmat[i, 0], c * kmat[i, 1], c * kmat[i, 2], c * kmat[i, 3], c * kmat[i, 4],
                          c * kmat[i, 5], -c * kw[i, 0], -c * kw[i, 1], -c * kw[i, 2]))
            if cmat is not None:
                c = dt / mi
                e = _add9(e, (c * cmat[i, 0], c * cmat[i, 1], c * cmat[i, 2], c * cmat[i, 3], c * cmat[i, 4],
                              c * cmat[i, 5], -c * cw[i, 0], -c * cw[i, 1], -c * cw[i, 2]))
        # solve the symmetric 3x3 system A dv = b
        store6(amat, i, e)
        store6(minv, i, sym3_inverse(e[0], e[1], e[2], e[3], e[4], e[5]))
        dv = sym3_apply(minv, i, e[6], e[7], e[8])
        v_out[i, 0] = vx + dv[0]
        v_out[i, 1] = vy + dv[1]
        v_out[i, 2] = vz + dv[2]


@njit(parallel=True, cache=True)
def implicit_contact_reaction(x, v, v_new, m, phase, friction, nbr_start, nbr, radius, k_r, zeta, zeta_t, dt,
                              force_obj, damp):
    """force_obj[i] -= the implicit part of the pair forces on object particle i [N].

    v: velocities at the start of the step; v_new: the snow's velocities from
    ``implicit_contact_velocity`` (dv_j = v_new_j - v_j).  For each pushing
    pair the snow particle j received ``C_c dv_j + dt K_c (v_j - v_i + dv_j)``
    on top of the explicit pair force already in force_obj (coupling_forces);
    the object particle i gets the opposite.

    damp[i] (object particles; xx, xy, xz, yy, yz, zz) [N s/m] is
    ``sum_c (k_d + dt k_r) N_c + c_t,c T_c``: how much more the pair forces
    resist when the object particle's own velocity changes by dv in the step
    (``-damp dv``), for the body's implicit update (``RigidBodies.advance``).
    Snow rows of damp are not touched.
    """
    for i in prange(x.shape[0]):
        if phase[i] != OBJECT:
            continue
        fx = 0.0
        fy = 0.0
        fz = 0.0
        d = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # damping, summed over the pushing pairs
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            if phase[j] == OBJECT:
                continue
            # the pair seen from the snow particle j: n from the object particle to it, w = v_j - v_i
            ov, nx, ny, nz, wx, wy, wz, vn, kd, kt, fn = pair_contact(x, v, m, j, i, radius, k_r, zeta, zeta_t)
            if ov <= 0.0 or fn <= 0.0:
                continue
            tx, ty, tz = wx - vn * nx, wy - vn * ny, wz - vn * nz
            vt = math.sqrt(tx * tx + ty * ty + tz * tz)
            ct = _friction_coefficient(kt, vt, max(friction[i], friction[j]), fn)
            ux, uy, uz = v_new[j, 0] - v[j, 0], v_new[j, 1] - v[j, 1], v_new[j, 2] - v[j, 2]
            un = ux * nx + uy * ny + uz * nz
            # the snow particle's extra force: -(kd + dt k_r) N du - dt k_r N w - ct T du
            sn = -(kd + dt * k_r) * un - dt * k_r * vn
            ex = sn * nx - ct * (ux - un * nx)
            ey = sn * ny - ct * (uy - un * ny)
            ez = sn * nz - ct * (uz - un * nz)
            fx -= ex
            fy -= ey
            fz -= ez
            e = normal_tangential(kd + dt * k_r, ct, nx, ny, nz)
            d = (d[0] + e[0], d[1] + e[1], d[2] + e[2], d[3] + e[3], d[4] + e[4], d[5] + e[5])
        store6(damp, i, d)
        force_obj[i, 0] += fx
        force_obj[i, 1] += fy
        force_obj[i, 2] += fz
