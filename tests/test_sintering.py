"""Sintering, eq. (8): warm snow sticks to a lifted plate, cold snow and q = 0 do not,
a hard jerk tears it off; the force law itself."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import snowsim
from snowsim.physics.sintering_takahashi import sintering_acceleration, sintering_activity
from snowsim.physics.sph_kernels_mueller2003 import poly6_coef

S = 0.01


SOLVERS = {
    "explicit": {},
    # backward-Euler pressure and contacts (the paper scenes' setting): 1.5 ms steps instead of 0.4 ms
    "implicit": {"pressure_solver": "implicit", "contact_solver": "implicit", "dt_max": 0.005},
}


def plate_scene(make_scene, T, q=5e7, q_plate=2.5e8, lift=0.1, ramp=0.05, solver="explicit"):
    """A 6 x 6 x 4 block on the floor; a plate pressed 4 mm into it, held, then lifted."""
    script = [{"start": 0.0, "velocity": [0, 0, -0.04]}, {"start": 0.15, "velocity": [0, 0, 0]},
              {"start": 0.2, "velocity": [0, 0, lift], "ramp": ramp}]
    return make_scene({
        "simulation": SOLVERS[solver],
        "domain": {"min": [0, 0, 0], "max": [0.1, 0.1, 0.2]},
        "snow": {"temperature": T, "sintering": q},
        "heat": {"enabled": False},
        "regions": [{"shape": "box", "min": [0.02, 0.02, 0.0], "max": [0.08, 0.08, 0.04]}],
        "bodies": [{"name": "plate", "shape": "box", "size": [0.08, 0.08, 0.01], "position": [0.05, 0.05, 0.049],
                    "motion": "scripted", "temperature": T, "sintering": q_plate, "script": script}],
    })


def attached_fraction(sc, t_lift):
    """Share of the contact layer (snow within 1.5 s of the plate before the lift) that is
    still within 1.5 s of the plate and has risen with it by at least half its lift."""
    sim = snowsim.Simulation(sc)
    sim.advance(0.2)
    st = sim.state
    plate = st.body == 0
    d, _ = cKDTree(st.x[plate]).query(st.x[~plate])
    ids = st.id[~plate][d < 1.5 * S]
    z0 = st.by_id("x")[ids, 2]
    plate_z0 = sim.state.bodies.X[0, 2]
    sim.advance(t_lift)
    st = sim.state
    rise = sim.state.bodies.X[0, 2] - plate_z0
    d, _ = cKDTree(st.x[st.body == 0]).query(st.by_id("x")[ids])
    moved = st.by_id("x")[ids, 2] - z0
    assert rise > 3 * S  # the plate did go up, well past the contact range
    return float(np.mean((d < 1.5 * S) & (moved > 0.5 * rise))), len(ids)


@pytest.mark.parametrize("T,q,lo,hi", [(-1.0, 5e7, 0.9, 1.0), (-20.0, 5e7, 0.0, 0.1), (-1.0, 0.0, 0.0, 0.0)],
                         ids=["warm-sticks", "cold-falls-off", "no-sintering"])
@pytest.mark.parametrize("solver", SOLVERS)
def test_plate_lift(make_scene, T, q, lo, hi, solver):
    """The plate bonds 10x as strongly as snow to snow.  The contact layer must tear from the
    snowpack's yield stress, and with the default viscous operator (corrected, hourglass controlled)
    5x is on the edge: with the explicit pressure (0.4 ms steps) it held (2.5x did not); with the
    implicit solvers (1.5 ms) the share held went 0.0 -> 0.81 with a change of the CG
    preconditioner alone, and was 1.0 with the CG tolerance at 1e-5 (default 1e-3), with eta lagged
    (eta_updates = 0), or at 0.5 and 1 ms steps (issue 17's notes)."""
    frac, n = attached_fraction(plate_scene(make_scene, T, q=q, q_plate=10 * q, solver=solver), 0.35)
    assert n >= 25  # a real contact layer formed under the plate
    assert lo <= frac <= hi


@pytest.mark.parametrize("solver", SOLVERS)
def test_hard_jerk_tears_warm_snow_off(make_scene, solver):
    """The same warm contact, lifted at once at 1 m/s (about 3000 m/s^2 in one 0.4 ms step, 670 m/s^2
    in one 1.5 ms step): most tears off."""
    frac, _ = attached_fraction(plate_scene(make_scene, -1.0, lift=1.0, ramp=0.0, solver=solver), 0.06)
    assert frac < 0.5


def _pair(r, T, t_cold=-20.0, t_warm=0.0, q=1e8, reach=1.5 * S):
    x = np.array([[0.0, 0.0, 0.0], [r, 0.0, 0.0]])
    m, rho = np.full(2, 4e-4), np.full(2, 400.0)
    theta = np.zeros(2)
    sintering_activity(np.full(2, T), t_cold, t_warm, theta)
    acc = np.zeros((2, 3))
    nbr_start, nbr = np.array([0, 2, 4]), np.array([0, 1, 0, 1], dtype=np.int32)
    h = 2 * S
    sintering_acceleration(x, m, rho, theta, np.full(2, q), np.array([-1, -1]), nbr_start, nbr, h * h,
                           poly6_coef(h), S, reach, acc)
    return acc


def test_sintering_force_law():
    """Attractive along the pair, antisymmetric, grows monotonically with temperature between the
    limits, zero at or below the cold limit, at or inside contact (r <= s) and beyond the break
    distance (1 + beta) s."""
    acc = _pair(1.2 * S, -5.0)
    assert acc[0, 0] > 0 and acc[1, 0] < 0  # i pulled towards j and j towards i
    np.testing.assert_allclose(acc[0], -acc[1])
    mags = [_pair(1.2 * S, T)[0, 0] for T in (-25.0, -20.0, -15.0, -10.0, -5.0, 0.0, 5.0)]
    assert mags[0] == 0.0 and mags[1] == 0.0
    assert all(b > a for a, b in zip(mags[1:5], mags[2:6], strict=True))
    assert mags[6] == mags[5]  # activity saturates at the warm limit
    assert _pair(1.5 * S, 0.0)[0, 0] == 0.0 and _pair(1.6 * S, 0.0)[0, 0] == 0.0
    assert _pair(1.0 * S, 0.0)[0, 0] == 0.0 and _pair(0.8 * S, 0.0)[0, 0] == 0.0
    assert _pair(1.4 * S, 0.0)[0, 0] > 0.0
    # the neck resists stretching: the pull grows from contact towards the middle of the range
    assert _pair(1.2 * S, 0.0)[0, 0] > _pair(1.05 * S, 0.0)[0, 0] > 0.0
