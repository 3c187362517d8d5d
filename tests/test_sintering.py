"""Sintering, eq. (8): warm snow sticks to a lifted plate, cold snow and q = 0 do not,
a hard jerk tears it off; the force law itself."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import snowsim
from snowsim.physics import OBJECT, SNOW
from snowsim.physics.contact_implicit_bell2005 import implicit_contact_velocity
from snowsim.physics.sintering_takahashi import bond_linearisation, sintering_acceleration, sintering_activity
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


# --- bonds to bodies, linearly implicit (sintering_takahashi, "Bonds to bodies") --------------------

H = 2 * S
REACH = 1.5 * S
Q_BOND = 1.2e9  # N/m^4, the stomp sole's coefficient


def _bond_pair(x, q=Q_BOND, T=0.0):
    """Object particle 0 (body 0) and snow particle 1 at positions x (2, 3): the arrays of the kernels."""
    m, rho = np.full(2, 4e-4), np.full(2, 400.0)
    theta = np.zeros(2)
    sintering_activity(np.full(2, T), -20.0, 0.0, theta)
    nbr_start, nbr = np.array([0, 1, 2]), np.array([1, 0], dtype=np.int32)
    return dict(x=x, m=m, rho=rho, theta=theta, q=np.full(2, q), body=np.array([0, -1]), nbr_start=nbr_start,
                nbr=nbr)


def _bond_force(p):
    """The sintering force on the snow particle [N] (m acc of ``sintering_acceleration``)."""
    acc = np.zeros((2, 3))
    sintering_acceleration(p["x"], p["m"], p["rho"], p["theta"], p["q"], p["body"], p["nbr_start"], p["nbr"], H * H,
                           poly6_coef(H), S, REACH, acc)
    return p["m"][1] * acc[1]


def _bond_matrix(p):
    """(K of the snow particle as 3x3, kmat of both rows) from ``bond_linearisation``."""
    kmat, kw, cmat, cw = np.zeros((2, 6)), np.zeros((2, 3)), np.zeros((2, 6)), np.zeros((2, 3))
    bond_linearisation(p["x"], np.zeros((2, 3)), p["m"], p["rho"], p["theta"], p["q"], p["body"], p["nbr_start"],
                       p["nbr"], H * H, poly6_coef(H), S, REACH, 0.5, kmat, kw, cmat, cw)
    k = kmat[1]
    return np.array([[k[0], k[1], k[2]], [k[1], k[3], k[4]], [k[2], k[4], k[5]]]), kmat


@pytest.mark.parametrize("r", [1.05 * S, 1.15 * S, 1.24 * S, 1.3 * S, 1.45 * S])
def test_bond_stiffness_is_the_force_derivative(r):
    """K_ij of ``bond_linearisation`` is -dF_i/dx_i of the sintering force, by central differences
    (eps = 1e-4 s): along the pair where the pull grows with the stretch (the rising half of b),
    0 there where it falls (the positive part only: the system stays positive definite), and
    |F| / r across the pair (a pull's geometric stiffness) everywhere in the band."""
    n = np.array([0.6, 0.0, 0.8])
    t = np.array([0.0, 1.0, 0.0])
    x0 = np.zeros((2, 3))
    x0[1] = r * n
    K, kmat = _bond_matrix(_bond_pair(x0))
    assert np.all(kmat[0] == 0.0)  # the object row is not a row of the contact step
    eps = 1e-4 * S

    def dF(d):
        xp, xm = x0.copy(), x0.copy()
        xp[1] += eps * d
        xm[1] -= eps * d
        return (_bond_force(_bond_pair(xp)) - _bond_force(_bond_pair(xm))) / (2 * eps)

    k_radial = -dF(n) @ n
    k_cross = -dF(t) @ t
    f = np.linalg.norm(_bond_force(_bond_pair(x0)))
    assert f > 0
    np.testing.assert_allclose(K @ t, k_cross * t, rtol=1e-4, atol=1e-9 * f / S)
    np.testing.assert_allclose(k_cross, f / r, rtol=1e-4)
    if k_radial > 0:
        np.testing.assert_allclose(K @ n, k_radial * n, rtol=1e-4)
    else:
        np.testing.assert_allclose(K @ n, 0.0, atol=1e-9 * f / S)
    assert (k_radial > 0) == (r < 1.25 * S)  # the pull grows up to the middle of the band


LOAD = 9.81  # m/s^2, the pull on the hanging particle: its weight


def _hanging_run(dt, steps, implicit, zeta=0.0, v0=(0.0, 0.0, 0.0), r0=1.05 * S):
    """A snow particle hanging r0 below an object particle held at the origin, pulled down at
    ``LOAD``, starting at velocity v0: the bond integrated with the implicit contacts' step (its
    dashpot at damping ratio zeta), or explicitly.  Returns the positions (steps, 3) [m]."""
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -r0]])
    v = np.zeros((2, 3))
    v[1] = v0
    g = np.array([0.0, 0.0, -LOAD])
    phase = np.array([OBJECT, SNOW], np.int8)
    walled = np.zeros(6, np.int8)
    xs = []
    for _ in range(steps):
        p = _bond_pair(x)
        acc, acc_c = np.zeros((2, 3)), np.zeros((2, 3))
        sintering_acceleration(x, p["m"], p["rho"], p["theta"], p["q"], p["body"], p["nbr_start"], p["nbr"], H * H,
                               poly6_coef(H), S, REACH, acc, acc_c)
        assert np.all(acc == 0.0)  # the only pair has an object particle in it: all in the buffer
        v_other = v.copy()
        v_other[1] += dt * g
        if implicit:
            kmat, kw, cmat, cw = np.zeros((2, 6)), np.zeros((2, 3)), np.zeros((2, 6)), np.zeros((2, 3))
            bond_linearisation(x, v, p["m"], p["rho"], p["theta"], p["q"], p["body"], p["nbr_start"], p["nbr"],
                               H * H, poly6_coef(H), S, REACH, zeta, kmat, kw, cmat, cw)
            out, amat, minv = np.zeros((2, 3)), np.zeros((2, 6)), np.zeros((2, 6))
            implicit_contact_velocity(x, v, v_other, p["m"], phase, np.zeros(2), p["nbr_start"], p["nbr"],
                                      np.full(2, S / 2), 400.0, 0.5, 1.0, -np.ones(3), np.ones(3), walled, 0.0, acc_c,
                                      dt, out, amat, minv, kmat, kw, cmat, cw)
            v[1] = out[1]
        else:
            v[1] = v_other[1] + dt * acc_c[1]
        x[1] += dt * v[1]
        xs.append(x[1].copy())
    return np.array(xs)


def _bond_coefficient(q=Q_BOND):
    """C of the pull |F| = C b (h^2 - r^2)^3 of ``_bond_pair`` at theta = 1 (T = 0 °C) [N/m^7]."""
    m, rho = 4e-4, 400.0
    return poly6_coef(H) * 2 * q * 2 * 1.0 * (m / rho) ** 2 / 4


def _rest_distance():
    """r* of the hanging particle, F(r*) = m LOAD on the rising half of the band (bisection) [m]."""
    c, m = _bond_coefficient(), 4e-4
    F = lambda r: c * (r - S) * (H * H - r * r) ** 3  # noqa: E731
    lo, hi = S, 1.25 * S
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if F(mid) < m * LOAD else (lo, mid)
    return 0.5 * (lo + hi)


def test_hanging_bond_is_stable_at_large_steps():
    """At rest the bond carries the particle's load, F(r*) = m a with F = C (r - s)(h^2 - r^2)^3
    (the rising half of the band; solved here by bisection).  Explicitly the bond is a spring of
    stiffness k = dF/dr at r*, stable for dt < 2 sqrt(m / k); at 1.5x that step the explicit
    particle tears off (r beyond the break distance), the implicit one settles at r* (backward
    Euler damps the spring) within 1e-4 s."""
    m, c, r_star = 4e-4, _bond_coefficient(), _rest_distance()
    k = c * (H * H - r_star**2) ** 2 * ((H * H - r_star**2) - 6 * r_star * (r_star - S))
    dt = 1.5 * 2 * np.sqrt(m / k)
    explicit = np.linalg.norm(_hanging_run(dt, 200, implicit=False), axis=1) / S
    assert explicit.max() > REACH / S  # torn off
    implicit = np.linalg.norm(_hanging_run(dt, 200, implicit=True), axis=1) / S
    assert implicit.max() < REACH / S
    np.testing.assert_allclose(implicit[-20:], r_star / S, atol=1e-4)


@pytest.mark.parametrize("zeta", [0.0, 0.02, 0.05])
def test_bond_dashpot_damps_a_sway_across_the_bond_as_a_damped_oscillator(zeta):
    """Across the bond the hanging particle is a pendulum on its pull: the geometric stiffness
    k_t = F(r*) / r* = m LOAD / r*.  Pushed sideways at v0 it follows the damped oscillator
    m x'' = -k_t x - c x',  x(t) = v0 / w_d exp(-c t / 2m) sin(w_d t),  w_d^2 = k_t / m - (c / 2m)^2,
    with the dashpot c = 2 zeta sqrt(k_s m) of the neck's secant stiffness k_s = |F| / b = C (h^2 -
    r*^2)^3 (module docstring of sintering_takahashi).  zeta = 0 is the paper's undamped bond: a
    sway that only the integrator's damping takes out (backward Euler's, at the rate w^2 dt / 2:
    over one and a half periods at dt = T / 4000, 0.7 % of the amplitude).  The run follows the
    closed form within 2 % of v0 / w."""
    m, c_f, r_star = 4e-4, _bond_coefficient(), _rest_distance()
    k_t = m * LOAD / r_star
    c = 2 * zeta * np.sqrt(c_f * (H * H - r_star**2) ** 3 * m)
    gamma = c / (2 * m)
    w = np.sqrt(k_t / m)
    w_d = np.sqrt(w * w - gamma * gamma)
    dt = 2 * np.pi / w / 4000
    v0 = 1e-4 * S * w  # an amplitude of 1e-4 s: the pendulum's small-angle regime
    xs = _hanging_run(dt, 6000, implicit=True, zeta=zeta, v0=(v0, 0.0, 0.0), r0=r_star)
    t = dt * np.arange(1, 6001)
    ref = v0 / w_d * np.exp(-gamma * t) * np.sin(w_d * t)
    np.testing.assert_allclose(xs[:, 0], ref, atol=0.02 * v0 / w)
    if zeta > 0:  # the damping is the dashpot's: far from the undamped swing
        undamped = v0 / w * np.sin(w * t)
        assert np.abs(xs[:, 0] - undamped).max() > 0.2 * v0 / w


def test_bond_dashpot_never_holds_more_than_the_bonds_pull():
    """The dashpot's force across the bond is capped at the bond's pull, c_eff = min(c, k_t s / |v_t|)
    (k_t s = |F| s / r <= |F|), as the contacts' friction is capped at mu f_n: slow sway is damped
    at c, but snow torn sideways off the sole at metres per second feels no more than the neck's
    strength.  Checked on cw = c_eff (v_t), the dashpot's start-of-step force."""
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.1 * S]])
    p = _bond_pair(x)
    f = np.linalg.norm(_bond_force(p))
    k_t = f / (1.1 * S)
    zeta = 0.5
    c = 2 * zeta * np.sqrt(_bond_coefficient() * (H * H - (1.1 * S) ** 2) ** 3 * 4e-4)
    for vt in (1e-4, 1e-2, 1.0, 3.0):
        v = np.zeros((2, 3))
        v[1] = (vt, 0.0, 0.5 * vt)  # across the bond and along it (the dashpot acts across only)
        kmat, kw, cmat, cw = np.zeros((2, 6)), np.zeros((2, 3)), np.zeros((2, 6)), np.zeros((2, 3))
        bond_linearisation(x, v, p["m"], p["rho"], p["theta"], p["q"], p["body"], p["nbr_start"], p["nbr"], H * H,
                           poly6_coef(H), S, REACH, zeta, kmat, kw, cmat, cw)
        expected = min(c * vt, k_t * S)
        np.testing.assert_allclose(cw[1], [expected, 0.0, 0.0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(cmat[1], [expected / vt, 0, 0, expected / vt, 0, 0], rtol=1e-9, atol=1e-12)
        assert np.all(cw[0] == 0.0) and np.all(cmat[0] == 0.0)  # the object row is not a row of the step
    assert c * 3.0 > 5 * k_t * S  # the cap binds at the knock's speeds


def _box_sway(ratio):
    """heat-drop (its Courant 3.5) to 1.0 s with the bonds' damping ratio: the box's rms horizontal
    speed over 0.6-1.0 s [m/s] and its centre's horizontal excursion there [m]."""
    sim = snowsim.Simulation(snowsim.load_scene("heat-drop", {"sintering": {"damping_ratio": ratio}}))
    st = sim.state
    sim.advance(0.6)
    speeds, xs = [], []
    while st.time < 1.0 - 1e-9:
        sim.step(1.0)
        speeds.append(np.linalg.norm(st.bodies.V[0, :2]))
        xs.append(st.bodies.X[0, :2].copy())
    xs = np.array(xs)
    return float(np.sqrt(np.mean(np.square(speeds)))), float(np.linalg.norm(xs.max(0) - xs.min(0)))


def test_a_box_resting_on_its_bonds_comes_to_rest():
    """heat-drop's box lands tilted and then rests on the pull of its bonds to the warm snow (no
    snow-box pair in contact).  Across the bonds it is a pendulum on that pull (about 50 N/m on
    0.077 kg, a 0.2 s period) that only the bonds' dashpot damps: the body is a free-slip
    boundary for the snow's viscosity.  Undamped (damping_ratio 0, the paper's bonds) it sways
    by a millimetre at about a centimetre per second for seconds; damped it rests (below 1 mm/s and
    0.2 mm; measured 0.08 mm/s and 0.02 mm, against 9.8 mm/s and 1.2 mm; at Courant 3 0.06 mm/s
    and 0.02 mm against 16 mm/s and 2.4 mm)."""
    speed, span = _box_sway(0.5)
    assert speed < 1e-3 and span < 2e-4
    speed0, span0 = _box_sway(0.0)
    assert speed0 > 5e-3 and span0 > 5e-4
