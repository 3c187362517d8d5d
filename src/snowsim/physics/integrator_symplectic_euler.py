"""Symplectic (semi-implicit) Euler: v += dt a, then x += dt v (new v).

Plus the reductions the adaptive time step needs.
"""

import math

from numba import njit

from . import OBJECT


@njit(cache=True)
def max_speed_and_acceleration(v, acc):
    """(max |v| [m/s], max |a| [m/s^2]); NaN if any component is not finite."""
    n = v.shape[0]
    v2 = 0.0
    a2 = 0.0
    bad = 0
    for i in range(n):
        s = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
        t = acc[i, 0] * acc[i, 0] + acc[i, 1] * acc[i, 1] + acc[i, 2] * acc[i, 2]
        if not (math.isfinite(s) and math.isfinite(t)):
            bad += 1
        v2 = max(v2, s)
        a2 = max(a2, t)
    if bad > 0:
        return math.nan, math.nan
    return math.sqrt(v2), math.sqrt(a2)


@njit(cache=True)
def kick(v, acc, dt, out):
    """out = v + dt acc (out may be v)."""
    for i in range(v.shape[0]):
        for c in range(3):
            out[i, c] = v[i, c] + dt * acc[i, c]


@njit(cache=True)
def drift(x, v, dt):
    """x += dt v."""
    for i in range(x.shape[0]):
        for c in range(3):
            x[i, c] += dt * v[i, c]


@njit(cache=True)
def add_into(acc, other):
    """acc += other for (n, 3) arrays."""
    for i in range(acc.shape[0]):
        for c in range(3):
            acc[i, c] += other[i, c]


@njit(cache=True)
def min_ratio(rho, eta):
    """min_i rho_i / eta_i over particles with eta > 0 (inf if none) [s/m^2]."""
    best = math.inf
    for i in range(rho.shape[0]):
        if eta[i] > 0.0:
            best = min(best, rho[i] / eta[i])
    return best


@njit(cache=True)
def zero_rows(a, mask):
    """a[i] = 0 where mask[i] != 0 (a of shape (n,) or (n, c))."""
    for i in range(a.shape[0]):
        if mask[i] != 0:
            a[i] = 0.0


@njit(cache=True)
def dirichlet_rows(phase, held, use_held, out):
    """out[i] = 1 where particle i's velocity is given, not solved for: object particles (they move
    with their body) and, with ``use_held``, held particles (held[i] != 0, ``stages.hold``); else 0."""
    for i in range(phase.shape[0]):
        given = phase[i] == OBJECT or (use_held and held[i] != 0)
        out[i] = 1 if given else 0


@njit(cache=True)
def zero_on_objects(a, phase):
    """a[i] = 0 where phase[i] == OBJECT (object particles)."""
    for i in range(a.shape[0]):
        if phase[i] == OBJECT:
            a[i] = 0.0


@njit(cache=True)
def object_particle_forces(m, acc, gravity, phase, force_obj, out):
    """out[i] = m_i (acc_i - g) + force_obj_i for object particles, 0 for snow [N]."""
    for i in range(m.shape[0]):
        if phase[i] != OBJECT:
            for c in range(3):
                out[i, c] = 0.0
        else:
            for c in range(3):
                out[i, c] = m[i] * (acc[i, c] - gravity[c]) + force_obj[i, c]
