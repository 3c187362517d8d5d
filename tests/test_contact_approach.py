"""The approach limit (``simulation.approach_factor``, the t_min of ``coupling_bell2005.coupling_forces``).

The contacts and the implicit solves after them see the start-of-step contact set and the
body's start-of-step velocity; a step that carries a body deep into the snow loses part of the
impact.  The limit bounds every step by (max(gap, 0) + f d) / closing speed over the
snow-object pairs.  Tested: the kernel against that closed form, and the hot box's impact
(heat-drop) converging as f falls, at 3 ms steps, to a run of 0.75 ms steps.
"""

import math

import numpy as np
import pytest

import snowsim
from snowsim.physics import OBJECT, SNOW
from snowsim.physics.coupling_bell2005 import coupling_forces


def approach_time(x, v, phase, start, nbr, radius, f, t):
    """t = the approach times of ``coupling_forces`` (its contact forces computed alongside, unread)."""
    n = x.shape[0]
    coupling_forces(x, v, np.full(n, 4e-4), phase, np.zeros(n), start, nbr, radius, 400.0, 0.5, 1.0, np.zeros((n, 3)),
                    np.zeros((n, 3)), f, t)


def test_approach_time_is_the_closed_form():
    """Snow 0 at the origin sees object 1 closing along x (gap 2 mm), object 2 receding and snow 3
    closing fast (a snow-snow pair: ignored).  t_0 = (gap + f d) / closing speed."""
    d, f = 0.01, 0.02
    x = np.array([[0.0, 0.0, 0.0], [d + 0.002, 0.0, 0.0], [0.0, -d, 0.0], [0.0, 0.0, -0.011]])
    v = np.array([[0.1, 0.0, 0.0], [-0.7, 0.3, 0.0], [0.0, -1.0, 9.0], [0.0, 0.0, 9.0]])
    phase = np.array([SNOW, OBJECT, OBJECT, SNOW], dtype=np.int8)
    # neighbours: 0 -> 1, 2, 3; 1 -> 0; 2 -> 0, 3; 3 -> 0, 2 (3 sees only the receding object)
    start = np.array([0, 3, 4, 6, 8], dtype=np.int64)
    nbr = np.array([1, 2, 3, 0, 0, 3, 0, 2], dtype=np.int64)
    t = np.zeros(4)
    approach_time(x, v, phase, start, nbr, np.full(4, d / 2), f, t)
    assert t[0] == pytest.approx((0.002 + f * d) / 0.8, rel=1e-12)  # closing speed 0.1 + 0.7 along x
    assert t[1] == math.inf and t[2] == math.inf  # object particles carry no limit of their own
    assert t[3] == math.inf  # its object neighbour recedes; the closing snow 0 does not count
    # in contact (overlap 1 mm): only f d is left to close
    x[1, 0] = d - 0.001
    approach_time(x, v, phase, start, nbr, np.full(4, d / 2), f, t)
    assert t[0] == pytest.approx(f * d / 0.8, rel=1e-12)


def _box_height(courant, factor, start=0.2, until=0.3):
    """heat-drop's box centre height [m], the mean of 11 samples from ``start`` to ``until`` (on the
    snow from about 0.1 s; it rocks by some 30 um from one sample to the next, so one sample is
    noisier than what the limit changes)."""
    sim = snowsim.Simulation(snowsim.load_scene("heat-drop", {"simulation": {
        "implicit_courant": courant, "approach_factor": factor}}))
    sim.advance(start)
    z = [sim.state.bodies.X[0, 2]]
    for _ in range(10):
        sim.advance((until - start) / 10)
        z.append(sim.state.bodies.X[0, 2])
    return float(np.mean(z)), sim


def test_impact_converges_with_the_approach_factor_at_3_ms():
    """The box (0.8 m/s at impact) comes to rest where 0.75 ms steps (f = 0.005) put it: at 3 ms
    within f d (the depth the limit lets a step skip) for f = 0.02, closer for f = 0.01; without
    the limit 3 ms steps sink it more than 4 f d deeper (measured 2026-12-22 over 0.2-0.3 s:
    0.16, 0.09 and 1.21 mm deeper; at 0.3 s alone 0.20, 0.14 mm)."""
    z_ref, ref = _box_height(0.75, 0.005)
    d = 2.0 * ref.model.contacts.radius
    z_02, sim = _box_height(3.0, 0.02)
    z_01, _ = _box_height(3.0, 0.01)
    z_off, _ = _box_height(3.0, 0.0)
    assert sim.stats.limiter_counts.get("approach", 0) > 0  # the limit bound some steps of the impact
    assert abs(z_02 - z_ref) <= 0.02 * d
    assert abs(z_01 - z_ref) < abs(z_02 - z_ref)
    assert z_ref - z_off > 4 * 0.02 * d
