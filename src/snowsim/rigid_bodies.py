"""Rigid bodies sampled with particles: mass properties, state, integration.

A body's particles keep fixed offsets ``r_local`` (body frame, from the centre
of mass).  World position ``x_j = X + R(q) r_local_j``, velocity
``v_j = V + omega x (x_j - X)``.  State per body: X centre of mass [m], q unit
quaternion (w, x, y, z), V [m/s], L angular momentum [kg m^2/s] (world);
``omega = I_world^-1 L`` with ``I_world = R I_body R^T``.  Storing L (not omega)
makes a torque-free body keep its angular momentum exactly.

Dynamic bodies (symplectic Euler with the snow's dt)::

    V += dt (F / M + g);  L += dt tau;  X += dt V;  q += dt/2 (0, omega) q, normalised

F, tau: sums of the forces (snow pressure, viscosity, Bell-2005 contact, walls)
on the body's particles and their torques about X.  Scripted bodies (and a
dynamic body once its first script phase has started) move with the velocity
and angular velocity of the phase in force; during a phase with ``release``
the body is dynamic again, from the velocities it had.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


def quat_from_euler_xyz(deg) -> np.ndarray:
    """Quaternion of rotating about x, then y, then z (fixed axes) by the angles [deg]."""
    ax, ay, az = (math.radians(a) / 2 for a in deg)
    qx = np.array([math.cos(ax), math.sin(ax), 0, 0])
    qy = np.array([math.cos(ay), 0, math.sin(ay), 0])
    qz = np.array([math.cos(az), 0, 0, math.sin(az)])
    return quat_mul(qz, quat_mul(qy, qx))


def quat_mul(a, b) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def quat_to_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def mass_properties(r_local: np.ndarray, particle_mass: float, spacing: float):
    """(M, I_body) of point masses at r_local (offsets from their centre of mass), each
    also carrying the inertia m s^2 / 6 of its own cube of side s."""
    n = len(r_local)
    r2 = (r_local**2).sum(1)
    inertia = particle_mass * (np.eye(3) * r2.sum() - r_local.T @ r_local)
    inertia += np.eye(3) * n * particle_mass * spacing**2 / 6.0
    return n * particle_mass, inertia


@njit(parallel=True, cache=True)
def rigid_particle_kinematics(body, r_local, X, R, V, W, x, v):
    """x_j = X_b + R_b r_j, v_j = V_b + W_b x (R_b r_j) for every object particle j."""
    for i in prange(body.shape[0]):
        b = body[i]
        if b < 0:
            continue
        rx = R[b, 0, 0] * r_local[i, 0] + R[b, 0, 1] * r_local[i, 1] + R[b, 0, 2] * r_local[i, 2]
        ry = R[b, 1, 0] * r_local[i, 0] + R[b, 1, 1] * r_local[i, 1] + R[b, 1, 2] * r_local[i, 2]
        rz = R[b, 2, 0] * r_local[i, 0] + R[b, 2, 1] * r_local[i, 1] + R[b, 2, 2] * r_local[i, 2]
        x[i, 0] = X[b, 0] + rx
        x[i, 1] = X[b, 1] + ry
        x[i, 2] = X[b, 2] + rz
        v[i, 0] = V[b, 0] + W[b, 1] * rz - W[b, 2] * ry
        v[i, 1] = V[b, 1] + W[b, 2] * rx - W[b, 0] * rz
        v[i, 2] = V[b, 2] + W[b, 0] * ry - W[b, 1] * rx


@njit(cache=True)
def body_wrench(x, body, f, X, damp, use_damp, force, torque, d6):
    """Per body b: force[b] = sum_i f_i [N], torque[b] = sum_i r_i x f_i [N m] (r_i = x_i - X_b), and
    with ``use_damp`` its 6x6 contact damping d6[b] = sum_i J_i^T D_i J_i [N s/m ...] over its particles i.

    D_i: damp[i] (xx, xy, xz, yy, yz, zz); J_i = [I, -[r_i]x] maps the body's (V, omega) to the
    particle velocity V + omega x r_i, so J^T D J = [[D, -D [r]x], [[r]x D, -[r]x D [r]x]].
    One serial pass over the particles in float64, skipping the snow (20 us a step on heat-drop);
    d6 is summed for every body, ``advance`` uses it for the dynamic ones.
    """
    force[:] = 0.0
    torque[:] = 0.0
    d6[:] = 0.0
    D = np.empty((3, 3))
    S = np.empty((3, 3))  # [r]x
    DS = np.empty((3, 3))
    for i in range(body.shape[0]):
        b = body[i]
        if b < 0:
            continue
        rx = np.float64(x[i, 0]) - X[b, 0]
        ry = np.float64(x[i, 1]) - X[b, 1]
        rz = np.float64(x[i, 2]) - X[b, 2]
        fx, fy, fz = np.float64(f[i, 0]), np.float64(f[i, 1]), np.float64(f[i, 2])
        force[b, 0] += fx
        force[b, 1] += fy
        force[b, 2] += fz
        torque[b, 0] += ry * fz - rz * fy
        torque[b, 1] += rz * fx - rx * fz
        torque[b, 2] += rx * fy - ry * fx
        if not use_damp:
            continue
        D[0, 0], D[0, 1], D[0, 2] = damp[i, 0], damp[i, 1], damp[i, 2]
        D[1, 0], D[1, 1], D[1, 2] = damp[i, 1], damp[i, 3], damp[i, 4]
        D[2, 0], D[2, 1], D[2, 2] = damp[i, 2], damp[i, 4], damp[i, 5]
        S[0, 0], S[0, 1], S[0, 2] = 0.0, -rz, ry
        S[1, 0], S[1, 1], S[1, 2] = rz, 0.0, -rx
        S[2, 0], S[2, 1], S[2, 2] = -ry, rx, 0.0
        for a in range(3):
            for c in range(3):
                DS[a, c] = D[a, 0] * S[0, c] + D[a, 1] * S[1, c] + D[a, 2] * S[2, c]
        for a in range(3):
            for c in range(3):
                d6[b, a, c] += D[a, c]
                d6[b, a, 3 + c] -= DS[a, c]
                d6[b, 3 + c, a] -= DS[a, c]  # [r]x D = -(D [r]x)^T
                d6[b, 3 + a, 3 + c] -= S[a, 0] * DS[0, c] + S[a, 1] * DS[1, c] + S[a, 2] * DS[2, c]


@njit(cache=True)
def _rotation(q, R):
    """R = the rotation matrix of the unit quaternion q (w, x, y, z), as ``quat_to_matrix``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)


@njit(cache=True)
def _world_inertia(R, I_body, out):
    """out = R I_body R^T: a body's inertia tensor in the world frame [kg m^2] (or its inverse, given
    I_body^-1)."""
    for a in range(3):
        for c in range(3):
            acc = 0.0
            for k in range(3):
                acc += (R[a, 0] * I_body[0, k] + R[a, 1] * I_body[1, k] + R[a, 2] * I_body[2, k]) * R[c, k]
            out[a, c] = acc


@njit(cache=True)
def _mat3_vec(Mt, x, out):
    """out = Mt x for a 3x3 Mt and 3-vector x (out must not be x)."""
    for a in range(3):
        out[a] = Mt[a, 0] * x[0] + Mt[a, 1] * x[1] + Mt[a, 2] * x[2]


@njit(cache=True)
def _solve_in_place(A, b):
    """b = A^-1 b for a small dense A, Gaussian elimination with partial pivoting (A is overwritten)."""
    n = b.shape[0]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if p != c:
            for k in range(n):
                A[c, k], A[p, k] = A[p, k], A[c, k]
            b[c], b[p] = b[p], b[c]
        for r in range(c + 1, n):
            f = A[r, c] / A[c, c]
            for k in range(c, n):
                A[r, k] -= f * A[c, k]
            b[r] -= f * b[c]
    for c in range(n - 1, -1, -1):
        acc = b[c]
        for k in range(c + 1, n):
            acc -= A[c, k] * b[k]
        b[c] = acc / A[c, c]


@njit(cache=True)
def integrate_bodies(dt, g, scripted, V_script, W_script, force, torque, d6, use_d6, M, I_body, I_body_inv,
                     X, q, V, L):
    """Advance every body over one step dt [s] in place (symplectic Euler, module docstring).

    scripted (int8, per body): 1 takes the velocities V_script [m/s] and W_script [rad/s] (the script
    phase in force, ``RigidBodies._scripted_velocity``), 0 integrates force [N] and torque [N m] (about X)
    with gravity g [m/s^2]; with ``use_d6`` a dynamic body is linearly implicit in its implicit contacts,
    ``(M6 + dt D6) (dV, dw) = dt (F + M g, tau)`` with M6 = diag(M, I_world) and D6 = d6[b]
    (``body_wrench``).  Then X += dt V and q += dt/2 (0, omega) q, normalised.
    X, q, V, L (angular momentum, world) [SI]: (nb, 3), (nb, 4), (nb, 3), (nb, 3).  One serial loop in float64
    (a few bodies; 200 us a step in NumPy on heat-drop).
    """
    R = np.empty((3, 3))
    Iw = np.empty((3, 3))
    A = np.empty((6, 6))
    rhs = np.empty(6)
    w = np.empty(3)
    w_now = np.empty(3)
    for b in range(X.shape[0]):
        _rotation(q[b], R)
        if scripted[b] != 0:
            V[b, 0], V[b, 1], V[b, 2] = V_script[b, 0], V_script[b, 1], V_script[b, 2]
            w[0], w[1], w[2] = W_script[b, 0], W_script[b, 1], W_script[b, 2]
            _world_inertia(R, I_body[b], Iw)
            _mat3_vec(Iw, w, L[b])
        elif use_d6:
            _world_inertia(R, I_body_inv[b], Iw)
            _mat3_vec(Iw, L[b], w_now)
            _world_inertia(R, I_body[b], Iw)
            for a in range(6):
                for c in range(6):
                    A[a, c] = dt * d6[b, a, c]
            for a in range(3):
                A[a, a] += M[b]
                for c in range(3):
                    A[3 + a, 3 + c] += Iw[a, c]
                rhs[a] = dt * (force[b, a] + M[b] * g[a])
                rhs[3 + a] = dt * torque[b, a]
            _solve_in_place(A, rhs)
            for a in range(3):
                V[b, a] += rhs[a]
                w[a] = w_now[a] + rhs[3 + a]
            _mat3_vec(Iw, w, L[b])
        else:
            for a in range(3):
                V[b, a] += dt * (force[b, a] / M[b] + g[a])
                L[b, a] += dt * torque[b, a]
            _world_inertia(R, I_body_inv[b], Iw)
            _mat3_vec(Iw, L[b], w)
        for a in range(3):
            X[b, a] += dt * V[b, a]
        # q += dt/2 (0, w) q, then normalised
        qw, qx, qy, qz = q[b, 0], q[b, 1], q[b, 2], q[b, 3]
        h = 0.5 * dt
        nw = qw + h * (-w[0] * qx - w[1] * qy - w[2] * qz)
        nx = qx + h * (w[0] * qw + w[1] * qz - w[2] * qy)
        ny = qy + h * (-w[0] * qz + w[1] * qw + w[2] * qx)
        nz = qz + h * (w[0] * qy - w[1] * qx + w[2] * qw)
        norm = np.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        q[b, 0], q[b, 1], q[b, 2], q[b, 3] = nw / norm, nx / norm, ny / norm, nz / norm


@njit(cache=True)
def body_frames(q, I_body_inv, L, R, W):
    """Per body its rotation R[b] (3, 3) and angular velocity W[b] = R I_body^-1 R^T L [rad/s]."""
    Iw = np.empty((3, 3))
    for b in range(q.shape[0]):
        _rotation(q[b], R[b])
        _world_inertia(R[b], I_body_inv[b], Iw)
        _mat3_vec(Iw, L[b], W[b])


class RigidBodies:
    """State and parameters of all bodies (arrays over bodies, float64).

    X, V, L: (nb, 3); q: (nb, 4); M: (nb,) [kg]; I_body: (nb, 3, 3) [kg m^2];
    scripts: per body a list of (start [s], velocity (3,), angular velocity (3,), ramp [s], release);
    starts_scripted: per body, True when scripted from t = 0.
    """

    def __init__(self, names, X, q, V, omega, M, I_body, scripts, starts_scripted):
        self.names = list(names)
        self.n = len(self.names)
        self.X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
        self.q = np.asarray(q, dtype=np.float64).reshape(-1, 4)
        self.V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
        self.M = np.asarray(M, dtype=np.float64)
        self.I_body = np.asarray(I_body, dtype=np.float64).reshape(-1, 3, 3)
        self.I_body_inv = np.linalg.inv(self.I_body) if self.n else self.I_body
        self.scripts = scripts
        self.starts_scripted = starts_scripted
        self.L = np.zeros((self.n, 3))
        self._entered = [None] * self.n
        self._entry = [None] * self.n
        self.force = np.zeros((self.n, 3))
        self.torque = np.zeros((self.n, 3))
        self._d6 = np.zeros((self.n, 6, 6))  # contact damping per body (accumulate, implicit contacts)
        self._has_d6 = False
        self._no_damp = np.zeros((1, 6))
        self._scripted = np.zeros(self.n, dtype=np.int8)  # per body, this step: 1 scripted, 0 dynamic
        self._V_script = np.zeros((self.n, 3))  # the script's velocities this step [m/s], [rad/s]
        self._W_script = np.zeros((self.n, 3))
        self._R = np.zeros((self.n, 3, 3))  # rotations and angular velocities for set_particles
        self._W = np.zeros((self.n, 3))
        R = self.rotations()
        for b in range(self.n):
            self.L[b] = R[b] @ self.I_body[b] @ R[b].T @ np.asarray(omega[b], dtype=np.float64)

    def rotations(self) -> np.ndarray:
        """The bodies' rotation matrices, (nb, 3, 3) (``body_frames``, the kernel the step uses)."""
        body_frames(self.q, self.I_body_inv, self.L, self._R, self._W)
        return self._R.copy()

    def omegas(self, R=None) -> np.ndarray:
        R = self.rotations() if R is None else R
        return np.array([R[b] @ self.I_body_inv[b] @ R[b].T @ self.L[b] for b in range(self.n)]).reshape(-1, 3)

    def phase(self, b: int, t: float):
        """Index of the script phase in force for body b at time t, or None (dynamic: before the
        first phase of a dynamic body, or in a release phase)."""
        active = None
        for k, ph in enumerate(self.scripts[b]):
            if ph[0] <= t + 1e-12:
                active = k
        if active is not None and self.scripts[b][active][4]:
            return None
        return active

    def _scripted_velocity(self, b: int, k: int, t: float):
        """(V, omega) of phase k at time t, blended over its ramp from the velocities the body
        had when the phase began."""
        start, v, w, ramp, _ = self.scripts[b][k]
        if self._entered[b] != k:
            self._entered[b] = k
            self._entry[b] = (self.V[b].copy(), self.omegas()[b].copy())
        if ramp <= 0.0 or t - start >= ramp:  # no ramp, or past it: the phase's own velocities
            return v, w
        a = max(0.0, (t - start) / ramp)
        v0, w0 = self._entry[b]
        return (1 - a) * v0 + a * np.asarray(v), (1 - a) * w0 + a * np.asarray(w)

    def accumulate(self, x, body, f, damp=None):
        """Net force and torque about X of the particle forces f [N], (n, 3), per body.

        damp: optional per-particle 3x3 damping (xx, xy, xz, yy, yz, zz) [N s/m], shape (n, 6), of
        the implicitly integrated contacts (``contact_implicit_bell2005.implicit_contact_reaction``):
        each body's 6x6 damping is summed from it (``damping6``) for ``advance``.
        """
        self._has_d6 = damp is not None
        if self.n == 0:
            return
        body_wrench(x, body, f, self.X, damp if damp is not None else self._no_damp, damp is not None,
                    self.force, self.torque, self._d6)

    def damping6(self, b: int) -> np.ndarray | None:
        """Body b's 6x6 contact damping ``D6 = sum_i J_i^T D_i J_i`` over its particles (J_i maps the
        body's (V, omega) to the particle's velocity V + omega x r_i = V - [r_i]x omega), from the
        last ``accumulate``; None without implicit contacts."""
        return self._d6[b] if self._has_d6 else None

    def advance(self, dt: float, t: float, gravity):
        """Integrate every body over [t, t + dt]: the script phase in force at t + dt (blended over its
        ramp) in Python, the integration itself in ``integrate_bodies``."""
        if self.n == 0:
            return
        for b in range(self.n):
            k = self.phase(b, t + dt)
            if k is None:
                self._entered[b] = None  # a later phase's ramp starts from the velocities it is entered with
                self._scripted[b] = 0
            else:
                self._scripted[b] = 1
                self._V_script[b], self._W_script[b] = self._scripted_velocity(b, k, t + dt)
        g = np.asarray(gravity, dtype=np.float64)
        integrate_bodies(dt, g, self._scripted, self._V_script, self._W_script, self.force, self.torque, self._d6,
                         self._has_d6, self.M, self.I_body, self.I_body_inv, self.X, self.q, self.V, self.L)

    def set_particles(self, body, r_local, x, v):
        """Place the object particles where the bodies are (positions and velocities)."""
        if self.n == 0:
            return
        body_frames(self.q, self.I_body_inv, self.L, self._R, self._W)
        rigid_particle_kinematics(body, r_local, self.X, self._R, self.V, self._W, x, v)
