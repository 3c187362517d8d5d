"""No-slip boundary of held particles for the viscous stress: extrapolated velocity, Adami et al. 2012.

Held particles (``stages.hold``) are at rest.  Read at their true velocity 0,
the velocity field has a kink at the wall: the SPH gradient of a particle on
either side averages the fluid's slope with the wall's zero slope, so the
stress across the wall is about half the true one.  With a kernel of two
spacings a wall then held a Newtonian channel flow at a fraction of its
closed-form shear stress: the flow ran at 3.6x the Poiseuille speed.

Adami, Hu & Adams (2012, J. Comput. Phys. 231, eq. 22-23) give each wall
particle w, for the viscous terms only, the velocity that continues the flow
through the wall, ``v_w = 2 v_wall - sum_f v_f W_wf / sum_f W_wf`` (f: free
material neighbours of w; v_wall = 0 here)::

    v_w = sum_f P_wf v_f,        P_wf = -W_wf / S_w,   S_w = sum_f W_wf

(poly6 weights, W = (h^2 - r^2)^3 up to its constant).  The viscous energy
is then that of the extended field v = P u (u: the free velocities), and its
gradient -- the viscous force on the free particles -- is ``P^T`` of the force
on every particle: a held particle's share goes back to the free particles its
velocity was made from::

    F_f += sum_w P_wf F_w,      F = m a_visc

so the operator ``P^T K P`` stays symmetric positive definite and the implicit
solve stays a conjugate-gradient solve.  Pair weights are computed once per step
(``noslip_weights``); ``extend`` and ``gather`` run over the short lists of
held particles with free neighbours and free particles with held neighbours.
"""

import numpy as np
from numba import njit, prange

from . import OBJECT


@njit(parallel=True, cache=True)
def _shepard_sums(x, phase, held, nbr_start, nbr, h2, s):
    """s[i] = sum_j W_ij over the free material neighbours j of a held particle i (0 elsewhere)."""
    for i in prange(x.shape[0]):
        acc = 0.0
        if held[i] != 0:
            xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
            for k in range(nbr_start[i], nbr_start[i + 1]):
                j = nbr[k]
                if held[j] != 0 or phase[j] == OBJECT:
                    continue
                dx, dy, dz = xi - x[j, 0], yi - x[j, 1], zi - x[j, 2]
                d = h2 - (dx * dx + dy * dy + dz * dz)
                if d > 0.0:
                    acc += d * d * d
        s[i] = acc


@njit(parallel=True, cache=True)
def _pair_weights(x, phase, held, nbr_start, nbr, h2, s, pw, touch):
    """pw[k] = P_ij (row i held, j free) or P_ji (row i free, j held) = -W_ij / S_held, else 0;
    touch[i] = 1 for a held particle with free neighbours or a free one with held neighbours."""
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        free_i = held[i] == 0 and phase[i] != OBJECT
        t = 0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr[k]
            free_j = held[j] == 0 and phase[j] != OBJECT
            w = 0.0
            if held[i] != 0 and free_j and s[i] > 0.0:
                sh = s[i]
            elif free_i and held[j] != 0 and s[j] > 0.0:
                sh = s[j]
            else:
                sh = 0.0
            if sh > 0.0:
                dx, dy, dz = xi - x[j, 0], yi - x[j, 1], zi - x[j, 2]
                d = h2 - (dx * dx + dy * dy + dz * dz)
                if d > 0.0:
                    w = -d * d * d / sh
                    t = 1
            pw[k] = w
        touch[i] = t


def noslip_weights(x, phase, held, nbr_start, nbr, h, s, pw, touch):
    """Fill the Shepard sums s (n,), the pair weights pw (pairs,) and touch (n,) int8 for this
    step's positions; returns (held rows, free rows) that take part, as int64 index arrays."""
    h2 = h * h
    _shepard_sums(x, phase, held, nbr_start, nbr, h2, s)
    _pair_weights(x, phase, held, nbr_start, nbr, h2, s, pw, touch)
    rows = np.flatnonzero(touch)
    is_held = held[rows] != 0
    return rows[is_held], rows[~is_held]


@njit(parallel=True, cache=True)
def extend(v, nbr_start, nbr, pw, held_rows):
    """v_w = sum_f P_wf v_f for the held rows w in held_rows (in place; reads free rows only)."""
    for t in prange(held_rows.shape[0]):
        i = held_rows[t]
        ax, ay, az = 0.0, 0.0, 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            w = pw[k]
            j = nbr[k]
            ax += w * v[j, 0]
            ay += w * v[j, 1]
            az += w * v[j, 2]
        v[i, 0], v[i, 1], v[i, 2] = ax, ay, az


@njit(parallel=True, cache=True)
def gather(m, a, nbr_start, nbr, pw, free_rows):
    """a_f += (1 / m_f) sum_w P_wf m_w a_w for the free rows f in free_rows (in place; reads held rows
    only): the held particles' viscous force handed back through the extension's adjoint."""
    for t in prange(free_rows.shape[0]):
        i = free_rows[t]
        ax, ay, az = 0.0, 0.0, 0.0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            w = pw[k]
            j = nbr[k]
            mj = w * m[j]
            ax += mj * a[j, 0]
            ay += mj * a[j, 1]
            az += mj * a[j, 2]
        inv = 1.0 / m[i]
        a[i, 0] += ax * inv
        a[i, 1] += ay * inv
        a[i, 2] += az * inv


class NoSlipWall:
    """This step's extension operator P: pair weights and the rows that take part (``noslip_weights``).

    ``extend(v)``: held rows of v (n, 3) set to P v; ``gather(m, a)``: a (n, 3) of the free rows
    += P^T (m a) / m.
    """

    def __init__(self, n, dtype):
        self.s = np.zeros(n, dtype=np.float64)
        self.touch = np.zeros(n, dtype=np.int8)
        self.pw = np.zeros(1, dtype=dtype)
        self.held_rows = np.zeros(0, dtype=np.int64)
        self.free_rows = np.zeros(0, dtype=np.int64)

    def update(self, x, phase, held, nbr_start, nbr, h):
        npairs = int(nbr_start[-1])
        if self.pw.shape[0] < npairs:
            self.pw = np.zeros(int(npairs * 1.25) + 16, dtype=self.pw.dtype)
        self.held_rows, self.free_rows = noslip_weights(x, phase, held, nbr_start, nbr, h, self.s, self.pw,
                                                        self.touch)
        self.nbr_start, self.nbr = nbr_start, nbr

    def extend(self, v):
        extend(v, self.nbr_start, self.nbr, self.pw, self.held_rows)

    def gather(self, m, a):
        gather(m, a, self.nbr_start, self.nbr, self.pw, self.free_rows)
