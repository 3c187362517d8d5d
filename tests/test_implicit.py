"""Implicit integration: Bell-2005 contacts (contact_implicit_bell2005), the backward-Euler
pressure (pressure_implicit_euler), the bodies' implicit contact damping and eta updates.

The contact tests run the kernels directly on a few particles; the pressure tests check the
solve against its own equation computed independently in NumPy, and the column test checks
hydrostatics (dp/dz = -rho_0 g) at a step 5x the explicit CFL limit.
"""

import math

import numpy as np
import pytest
from helpers import settled_column

import snowsim
from snowsim.physics import OBJECT, SNOW
from snowsim.physics.contact_implicit_bell2005 import implicit_contact_reaction, implicit_contact_velocity
from snowsim.physics.coupling_bell2005 import coupling_forces
from snowsim.physics.neighbours_grid import NeighbourGrid
from snowsim.physics.pressure_conservative import pair_mass_gradients
from snowsim.physics.pressure_implicit_euler import ImplicitPressure
from snowsim.physics.pressure_mueller2003 import density_summation
from snowsim.physics.sph_kernels_mueller2003 import pair_gradients, poly6_coef, spiky_grad_coef
from snowsim.physics.walls_bell2005 import (
    wall_contact_acceleration,
    wall_density,
    wall_density_gradient,
    wall_edge_coef,
    wall_plane_coef,
)
from snowsim.rigid_bodies import RigidBodies

M = 4e-4  # kg, a snow particle of 1 cm at 400 kg/m^3
K_R = 400.0  # N/m, the default wall spring (4e4 Pa x 1 cm)
R = 0.005  # m, contact radius
G = 9.81
FLOOR = dict(lo=np.full(3, -1.0), hi=np.full(3, 1.0), walled=np.array([0, 0, 0, 0, 1, 0], np.int8))
NO_NBR = (np.zeros(2, np.int64), np.zeros(0, np.int64))


def floor_steps(x, v, dt, steps, implicit, mu=0.0, zeta=0.5, zeta_t=1.0, predictive=False):
    """Integrate one snow particle on the floor z = -1 under gravity; returns (x, v) histories."""
    m, phase, fr = np.array([M]), np.array([SNOW], np.int8), np.zeros(1)
    g = np.array([[0.0, 0.0, -G]])
    xs, vs = [], []
    for _ in range(steps):
        acc_c = np.zeros((1, 3))
        wall_contact_acceleration(x, v, m, FLOOR["lo"], FLOOR["hi"], FLOOR["walled"], np.full(1, R), K_R, zeta, mu,
                                  zeta_t, acc_c)
        if implicit:
            out, amat, minv = np.zeros((1, 3)), np.zeros((1, 6)), np.zeros((1, 6))
            implicit_contact_velocity(x, v, v + dt * g, m, phase, fr, *NO_NBR, np.full(1, R), K_R, zeta, zeta_t,
                                      FLOOR["lo"],
                                      FLOOR["hi"], FLOOR["walled"], mu, acc_c, dt, out, amat, minv,
                                      predictive=predictive)
            v = out
        else:
            v = v + dt * (g + acc_c)
        x = x + dt * v
        xs.append(x[0].copy())
        vs.append(v[0].copy())
    return np.array(xs), np.array(vs)


@pytest.mark.parametrize("predictive", [False, True])
@pytest.mark.parametrize("factor", [5.0, 25.0])
def test_contact_rests_at_the_static_overlap_far_beyond_the_explicit_limit(factor, predictive):
    """Resting on the floor: k_r xi = m g, so z = r - m g / k_r, reached for dt = 5 and 25 sqrt(m / k_r)
    (explicit symplectic Euler is unstable above 1.24 sqrt(m / k_r) at damping ratio 0.5), with the
    predictive wall contacts as without them."""
    dt = factor * math.sqrt(M / K_R)
    x0, v0 = np.array([[0.0, 0.0, -1.0 + 0.006]]), np.array([[0.0, 0.0, -1.0]])
    xs, vs = floor_steps(x0, v0, dt, int(1.0 / dt) + 10, implicit=True, predictive=predictive)
    assert xs[-1, 2] == pytest.approx(-1.0 + R - M * G / K_R, abs=1e-9)
    assert abs(vs[-1, 2]) < 1e-9
    # the same step explicitly blows up: the test would see it
    xe, _ = floor_steps(x0, v0, dt, 60, implicit=False)
    assert not (np.isfinite(xe[-1]).all() and abs(xe[-1, 2] + 1.0) < 0.1)


def test_contact_friction_stops_a_slide_without_reversing_it():
    """Coulomb friction, sliding at v0 on the floor: decelerates at mu g, stops after v0^2 / (2 mu g).
    Implicitly (secant coefficient) it may stop early but never reverses, at dt = 2 ms."""
    mu, v0, dt = 0.3, 0.3, 2e-3
    x0 = np.array([[0.0, 0.0, -1.0 + R - M * G / K_R]])
    xs, vs = floor_steps(x0, np.array([[v0, 0.0, 0.0]]), dt, 200, implicit=True, mu=mu)
    assert np.all(vs[:, 0] >= -1e-12) and np.all(np.diff(vs[:, 0]) <= 1e-12)
    assert abs(vs[-1, 0]) < 1e-6
    # while sliding, the deceleration is Coulomb's mu g (within the first steps' transient)
    sliding = vs[:, 0] > 0.2 * v0
    decel = -np.diff(vs[:, 0])[sliding[1:]] / dt
    assert np.median(decel) == pytest.approx(mu * G, rel=0.05)
    assert xs[-1, 0] == pytest.approx(v0**2 / (2 * mu * G), rel=0.1)


def floor_contact(gap, vz, vx=0.0, dt=1e-3, predictive=True, mu=0.6):
    """One implicit contact step of a particle `gap` above touching the floor z = -1 (negative: an
    overlap) moving at (vx, 0, vz), gravity its only other force; returns its matrix A (xx, .., zz)."""
    x, v = np.array([[0.0, 0.0, -1.0 + R + gap]]), np.array([[vx, 0.0, vz]])
    m, phase, fr = np.array([M]), np.array([SNOW], np.int8), np.zeros(1)
    out, amat, minv = np.zeros((1, 3)), np.zeros((1, 6)), np.zeros((1, 6))
    acc_c = np.zeros((1, 3))
    wall_contact_acceleration(x, v, m, FLOOR["lo"], FLOOR["hi"], FLOOR["walled"], np.full(1, R), K_R, 0.5, mu, 1.0,
                              acc_c)
    implicit_contact_velocity(x, v, v + dt * np.array([[0.0, 0.0, -G]]), m, phase, fr, *NO_NBR, np.full(1, R), K_R,
                              0.5, 1.0, FLOOR["lo"], FLOOR["hi"], FLOOR["walled"], mu, acc_c, dt, out, amat, minv,
                              predictive=predictive)
    return amat[0]


def test_predictive_wall_contacts_take_the_margin_and_the_walls_reached_in_the_step():
    """``predictive``: a wall within PREDICTIVE_MARGIN (1 %) of the radius of touching, or one the particle
    reaches within the step at its velocity after the explicit forces, is a contact of the step (its
    normal entry A_zz = 1 + dt (k_d + dt k_r) / m); the margin's contact that the particle does not reach
    carries no friction (A_xx = 1), the reached one its Coulomb secant of the predicted force."""
    from snowsim.physics.contact_implicit_bell2005 import PREDICTIVE_MARGIN

    dt = 1e-3
    a_zz = 1.0 + dt * (2 * 0.5 * math.sqrt(K_R * M) + dt * K_R) / M
    in_margin, beyond = 0.5 * PREDICTIVE_MARGIN * R, 2.0 * PREDICTIVE_MARGIN * R  # gaps [m]
    assert dt * dt * G < beyond  # at rest, gravity alone does not close the larger gap in one step
    # at rest: in the margin a contact, beyond it none; without predictive neither
    assert floor_contact(in_margin, 0.0)[5] == pytest.approx(a_zz, rel=1e-9)
    assert floor_contact(in_margin, 0.0, vx=0.1)[0] == pytest.approx(1.0, abs=1e-12)
    assert tuple(floor_contact(beyond, 0.0)) == (1.0, 0.0, 0.0, 1.0, 0.0, 1.0)
    assert tuple(floor_contact(in_margin, 0.0, predictive=False)) == (1.0, 0.0, 0.0, 1.0, 0.0, 1.0)
    # approaching at 0.2 m/s it reaches the wall within the step (0.2 mm > the 0.1 mm gap)
    vz = -0.2
    assert floor_contact(beyond, vz)[5] == pytest.approx(a_zz, rel=1e-9)
    assert tuple(floor_contact(beyond, vz, predictive=False)) == (1.0, 0.0, 0.0, 1.0, 0.0, 1.0)
    # sliding at 0.1 m/s: friction's secant mu f_n / |v_t| with f_n = k_r (overlap at the end of the step)
    vx = 0.1
    ov_end = -beyond - dt * (vz - dt * G)
    assert floor_contact(beyond, vz, vx=vx)[0] == pytest.approx(1.0 + dt * 0.6 * K_R * ov_end / vx / M, rel=1e-6)


def _successive_change_correlation(fps, predictive, at=1.0, steps=21):
    """heat-drop (5 ms steps) advanced frame by frame at `fps` to `at` [s], then `steps` steps: the median
    correlation of the snow's successive velocity changes (-1: a period-2 mode) and CG iterations a step."""
    sim = snowsim.Simulation(snowsim.load_scene("heat-drop", {"simulation": {"fps": fps},
                                                              "domain": {"wall": {"predictive": predictive}}}))
    frame = 0
    while sim.state.time < at - 1e-9:
        frame += 1
        sim.advance(min(frame / fps, at) - sim.state.time)
    snow = sim.state.body < 0
    vs, cg0 = [], sim.stats.cg_iterations
    for _ in range(steps):
        if sim.state.time >= (frame + 1) / fps - 1e-9:
            frame += 1
        sim.step((frame + 1) / fps)
        vs.append(sim.state.v[snow].astype(np.float64).ravel())
    d = np.diff(np.array(vs), axis=0)
    corr = [d[k] @ d[k + 1] / (np.linalg.norm(d[k]) * np.linalg.norm(d[k + 1])) for k in range(len(d) - 1)]
    return float(np.median(corr)), (sim.stats.cg_iterations - cg0) / steps


def test_resting_snow_against_the_walls_has_no_period_two_mode():
    """heat-drop at its 5 ms steps with the box at rest (1.0 s on): with the predictive wall contacts the
    snow's velocity changes from one step to the next do not alternate (``zigzag_check.py``, 30 steps:
    +0.62 at 24 fps, +0.84 at 48, with 3.2 / 2.5 CG iterations a step).  Without them particles at a
    wall's contact distance switch contact every other step (-0.99 at 24 fps, -0.96 at 48, 5.9 / 5.7 CG
    iterations a step; docs/performance.md#corner-zigzag): the control run, so the test fails if the
    contacts stop working."""
    on = [_successive_change_correlation(fps, True) for fps in (24.0, 48.0)]
    off = [_successive_change_correlation(fps, False) for fps in (24.0, 48.0)]
    assert all(c > 0.0 for c, _ in on), on
    assert all(cg < 4.0 for _, cg in on), on
    assert min(c for c, _ in off) < -0.5, off


def pair_setup(seed=0):
    """16 object particles (one body) under 9 jittered snow particles that overlap them."""
    rng = np.random.default_rng(seed)
    s = 0.01
    xo = np.array([[i * s, j * s, 0.0] for i in range(4) for j in range(4)])
    xs = np.array([[i * s + 0.003, j * s + 0.002, 0.008] for i in range(3) for j in range(3)])
    xs += rng.normal(0, 5e-4, xs.shape)
    x = np.vstack([xo, xs])
    n = len(x)
    phase = np.array([OBJECT] * 16 + [SNOW] * 9, np.int8)
    v = rng.normal(0, 0.3, (n, 3))
    v[:16] = [0.1, 0.0, -0.2]
    m = np.full(n, M)
    m[:16] = 3e-4
    nbr_start = np.arange(n + 1, dtype=np.int64) * n  # every pair
    nbr = np.tile(np.arange(n), n).astype(np.int64)
    return x, v, m, phase, np.full(n, 0.5), nbr_start, nbr


@pytest.mark.parametrize("dt", [4e-4, 4e-3])
def test_contact_exchanges_momentum_exactly(dt):
    """Newton's third law: the snow's momentum change equals minus the impulse the object particles get."""
    x, v, m, phase, fr, nbr_start, nbr = pair_setup()
    n = len(x)
    acc_c, f_obj = np.zeros((n, 3)), np.zeros((n, 3))
    radius = np.full(n, R)  # every particle's contact radius
    coupling_forces(x, v, m, phase, fr, nbr_start, nbr, radius, K_R, 0.5, 1.0, acc_c, f_obj)
    out, amat, minv, damp = np.zeros((n, 3)), np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
    walls = np.zeros(6, np.int8)
    implicit_contact_velocity(x, v, v, m, phase, fr, nbr_start, nbr, radius, K_R, 0.5, 1.0, FLOOR["lo"], FLOOR["hi"],
                              walls, 0.3, acc_c, dt, out, amat, minv)
    implicit_contact_reaction(x, v, out, m, phase, fr, nbr_start, nbr, radius, K_R, 0.5, 1.0, dt, f_obj, damp)
    snow = phase == SNOW
    dp_snow = (m[snow, None] * (out[snow] - v[snow])).sum(axis=0)
    impulse_obj = dt * f_obj[~snow].sum(axis=0)
    assert np.abs(dp_snow).max() > 1e-5  # the contacts did act
    np.testing.assert_allclose(dp_snow, -impulse_obj, atol=1e-12 * np.abs(dp_snow).max() + 1e-15)
    # A and its inverse are consistent, and A is symmetric positive definite
    for i in np.flatnonzero(snow):
        a = amat[i]
        A = np.array([[a[0], a[1], a[2]], [a[1], a[3], a[4]], [a[2], a[4], a[5]]])
        b = minv[i]
        B = np.array([[b[0], b[1], b[2]], [b[1], b[3], b[4]], [b[2], b[4], b[5]]])
        np.testing.assert_allclose(A @ B, np.eye(3), atol=1e-10)
        assert np.linalg.eigvalsh(A).min() >= 1.0 - 1e-12


def test_body_damping_is_the_rigid_jacobian_product():
    """RigidBodies.damping6: D6 = sum_i J_i^T D_i J_i, J_i = [I, -[r_i]x] (v_i = V + omega x r_i)."""
    rng = np.random.default_rng(3)
    n = 7
    x = rng.normal(size=(n, 3))
    a = rng.normal(size=(n, 3, 3))
    D = a @ a.transpose(0, 2, 1)
    damp = np.stack([D[:, 0, 0], D[:, 0, 1], D[:, 0, 2], D[:, 1, 1], D[:, 1, 2], D[:, 2, 2]], axis=1)
    bodies = RigidBodies(["b"], [np.zeros(3)], [np.array([1.0, 0, 0, 0])], [np.zeros(3)], [np.zeros(3)], [1.0],
                         [np.eye(3)], [[]], [False])
    bodies.accumulate(x, np.zeros(n, np.int32), np.zeros((n, 3)), damp)
    ref = np.zeros((6, 6))
    for i in range(n):
        r = x[i]
        J = np.hstack([np.eye(3), -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])])
        ref += J.T @ D[i] @ J
    np.testing.assert_allclose(bodies.damping6(0), ref, rtol=1e-12, atol=1e-12)
    # and the rigid velocity of each particle is J (V, omega)
    V, w = rng.normal(size=3), rng.normal(size=3)
    r = x[0]
    J = np.hstack([np.eye(3), -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])])
    np.testing.assert_allclose(J @ np.r_[V, w], V + np.cross(w, r), rtol=1e-12)


def compressed_packing(seed=1, jitter=0.08, squeeze=0.97):
    """A 10^3 lattice, squeezed to 97 % spacing (denser than rho_0) and jittered; pair gradients."""
    s, h, rho0 = 0.01, 0.02, 400.0
    rng = np.random.default_rng(seed)
    g = np.arange(10) * s * squeeze
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) + 0.05
    x += rng.normal(0, jitter * s, x.shape)
    n = len(x)
    m = np.full(n, rho0 * s**3)
    grid = NeighbourGrid(np.zeros(3), np.full(3, 0.2), h, n, np.float64)
    perm = grid.sort(x).copy()
    x = x[perm]
    nbr_start, nbr = grid.build(x)
    nbr = nbr[: nbr_start[-1]].copy()
    rho = np.zeros(n)
    density_summation(x, m, nbr_start, nbr, h * h, poly6_coef(h), rho)
    gw = np.zeros((len(nbr), 3))
    phase = np.zeros(n, np.int8)  # all snow
    pair_gradients(x, m, rho, phase, nbr_start, nbr, h, spiky_grad_coef(h), False, gw, gw)
    v = rng.normal(0, 0.05, (n, 3))
    return dict(x=x, m=m, rho=rho, v=v, phase=phase, nbr_start=nbr_start, nbr=nbr, gw=gw, rho0=rho0)


def end_of_step_residual(c, p, v_new, dt, k):
    """r_i = rho_i (1 + dt sum_j (v_i - v_j) . gw_ij) - rho_0 - p_i / k, computed in NumPy."""
    owner = np.repeat(np.arange(len(c["rho"])), np.diff(c["nbr_start"]))
    dv = v_new[owner] - v_new[c["nbr"]]
    div = np.bincount(owner, weights=(dv * c["gw"]).sum(axis=1), minlength=len(c["rho"]))
    return c["rho"] * (1.0 + dt * div) - c["rho0"] - p / k


@pytest.mark.parametrize("dt", [2e-3, 5e-3])
def test_implicit_pressure_satisfies_its_equation(dt):
    """With the end-of-step velocity v* + dt a(p), the continuity density equals rho_0 + p / k
    (p > 0), or p = 0 where the particle expands: the residual is at the solver's tolerance."""
    c = compressed_packing()
    k, tol = 400.0, 1e-6
    n = len(c["rho"])
    solver = ImplicitPressure(n, np.float64, tol, 1, 5000)
    p = np.zeros(n)
    v = c["v"].copy()
    solver.solve(c["rho"], c["m"], v, c["phase"], c["nbr_start"], c["nbr"], c["gw"], c["rho0"], k, 2.0, True, dt, p)
    assert solver.last_converged and p.max() > 100.0  # the squeezed packing is under pressure
    r = end_of_step_residual(c, p, v, dt, k)
    active = p > 0
    assert np.abs(r[active]).mean() < 2 * tol * c["rho0"]
    assert np.all(r[~active] <= 2 * tol * c["rho0"] * 50)  # clamped: expanding (r <= 0), up to the tolerance


def conservative_packing(dt_wall=0.003):
    """compressed_packing on a floor: a z- wall 0.3 spacings below the lowest layer, its ghost
    density in rho and its gradient g_i (``walls_bell2005.wall_density_gradient``)."""
    c = compressed_packing()
    s, h, rho0 = 0.01, 0.02, 400.0
    lo, hi = np.array([0.0, 0.0, 0.05 - dt_wall]), np.full(3, 0.3)
    walled = np.array([0, 0, 0, 0, 1, 0], np.int8)
    plane = wall_plane_coef(rho0, s, h, c["m"][0])
    edge = wall_edge_coef(rho0, s, h, c["m"][0], plane)
    wall_density(c["x"], lo, hi, walled, h, s, plane, edge, rho0, c["rho"])
    c["ghost_grad"] = np.zeros_like(c["x"])
    wall_density_gradient(c["x"], lo, hi, walled, h, s, plane, edge, rho0, c["ghost_grad"])
    c["h"] = h
    return c


def conservative_residual(c, p, v_new, dt, k):
    """r_i = rho_i + dt (sum_j m_j (v_i - v_j) . G_ij + g_i . v_i) - rho_0 - p_i / k in NumPy, with
    G_ij = grad_i W_poly6 = -6 coef (h^2 - r^2)^2 (x_i - x_j) (pressure_conservative)."""
    owner = np.repeat(np.arange(len(c["rho"])), np.diff(c["nbr_start"]))
    d = c["x"][owner] - c["x"][c["nbr"]]
    q = np.maximum(c["h"] ** 2 - (d * d).sum(1), 0.0)
    G = -6.0 * poly6_coef(c["h"]) * (q * q)[:, None] * d
    dv = v_new[owner] - v_new[c["nbr"]]
    div = np.bincount(owner, weights=c["m"][c["nbr"]] * (dv * G).sum(1), minlength=len(c["rho"]))
    return c["rho"] + dt * (div + (c["ghost_grad"] * v_new).sum(1)) - c["rho0"] - p / k


@pytest.mark.parametrize("dt", [2e-3, 5e-3])
def test_conservative_implicit_pressure_satisfies_its_equation(dt):
    """The energy-conserving force's backward-Euler solve (the default): with v* + dt a(p), the exact
    derivative of the summation density (walls' ghost density included) gives rho_0 + p / k, or
    p = 0 where the particle expands.  The pair forces cancel, so the net pressure force on the
    packing is the floor's push alone: sum_i m_i a_i = -sum_i m_i (p_i / rho_i^2) g_i, upwards."""
    c = conservative_packing()
    k, tol, n = 400.0, 1e-6, len(c["rho"])
    assert np.abs(c["ghost_grad"][:, 2]).max() > 0 and np.abs(c["ghost_grad"][:, :2]).max() == 0
    solver = ImplicitPressure(n, np.float64, tol, 1, 5000)
    p, v = np.zeros(n), c["v"].copy()
    mgrad = np.zeros((len(c["nbr"]), 3))
    pair_mass_gradients(c["x"], c["m"], c["nbr_start"], c["nbr"], c["h"] ** 2, poly6_coef(c["h"]), mgrad)
    solver.solve_conservative(c["m"], c["rho"], v, c["phase"], c["nbr_start"], c["nbr"], mgrad, c["ghost_grad"],
                              c["rho0"], k, True, dt, p)
    assert solver.last_converged and p.max() > 100.0
    r = conservative_residual(c, p, v, dt, k)
    active = p > 0
    assert np.abs(r[active]).mean() < 2 * tol * c["rho0"]
    assert np.all(r[~active] <= 2 * tol * c["rho0"] * 50)
    push = -(c["m"] * p / c["rho"] ** 2) @ c["ghost_grad"]
    assert push[2] > 0.01 * (c["m"] * 9.81).sum()  # the floor holds up more than 1 % of the weight
    np.testing.assert_allclose(c["m"] @ solver.a_p, push, rtol=1e-9, atol=1e-12 * push[2])


def _jacobi_eigenvalue(c, mgrad, solver, dt, k, sweeps=200):
    """lambda_max(D^-1 A) of the conservative system on packing c by power iteration: with omega = 1 and
    no clamp, a sweep from p gives p_new - p = D^-1 r(p), so D^-1 A x = D^-1 (r(0) - r(x))."""
    from snowsim.physics.pressure_conservative import implicit_jacobi_sweep, pressure_gravity_acceleration
    from snowsim.physics.pressure_implicit_euler import effective_acceleration

    n = len(c["rho"])

    def residual_step(y):
        pressure_gravity_acceleration(c["rho"], y, c["nbr_start"], c["nbr"], mgrad, c["ghost_grad"], np.zeros(3),
                                      solver.a_p)
        effective_acceleration(solver.a_p, solver.minv, c["phase"], solver.a_eff)
        implicit_jacobi_sweep(c["rho"], y, solver.a_eff, c["nbr_start"], c["nbr"], mgrad, c["ghost_grad"],
                              solver.source, solver.diag, dt, 1.0 / k, 1.0, False, solver.p_new)
        return solver.p_new - y

    r0 = residual_step(np.zeros(n))
    x = np.random.default_rng(0).standard_normal(n)
    lam = 0.0
    for _ in range(sweeps):
        y = r0 - residual_step(x)
        lam = float(x @ y / (x @ x))
        x = y / np.linalg.norm(y)
    return lam


@pytest.mark.parametrize("dt", [1e-3, 5e-3, 5e-2])
def test_the_jacobi_relaxation_keeps_omega_lambda_below_two_at_every_step(dt):
    """Relaxed Jacobi converges only while omega lambda_max(D^-1 A) < 2.  lambda_max grows from 1
    (small steps) to about 4 (the flow part's, here 4.03 at 2e-2 s), where the fixed omega = 0.5
    had omega lambda = 2.02; ``ImplicitPressure.relaxation`` keeps it at most its STABILITY (1.6),
    here at 1.4."""
    from snowsim.physics.pressure_conservative import implicit_system

    c = conservative_packing()
    k, n = 400.0, len(c["rho"])
    mgrad = np.zeros((len(c["nbr"]), 3))
    pair_mass_gradients(c["x"], c["m"], c["nbr_start"], c["nbr"], c["h"] ** 2, poly6_coef(c["h"]), mgrad)
    solver = ImplicitPressure(n, np.float64, 1e-6, 1, 5000)
    implicit_system(c["m"], c["rho"], c["v"], c["phase"], solver.minv, c["nbr_start"], c["nbr"], mgrad,
                    c["ghost_grad"], c["rho0"], dt, 1.0 / k, solver.source, solver.diag)
    lam = _jacobi_eigenvalue(c, mgrad, solver, dt, k)
    omega = ImplicitPressure.relaxation(solver.diag, 1.0 / k)
    assert lam < ImplicitPressure.FLOW_EIGENVALUE  # the estimate the relaxation is built on
    assert omega * lam <= ImplicitPressure.STABILITY
    assert 0.3 < omega <= ImplicitPressure.OMEGA


def test_snow_at_rest_stays_at_rest_with_steps_past_the_old_acoustic_limit(make_scene):
    """A block of snow at rest on the floor, implicit pressure at acoustic Courant 5 (5 ms steps): its
    exact solution is rest (v = 0).  The sweeps converge in a few iterations and it stays at rest
    (measured 2.5 sweeps a step, 99th percentile speed 0.19 mm/s at 0.4 s).  With the fixed omega = 0.5
    the sweeps diverged: 78 of 80 steps unconverged at 100 sweeps, the snow stirred to 42 mm/s."""
    sim = snowsim.Simulation(make_scene({
        "simulation": {"pressure_solver": "implicit", "contact_solver": "implicit", "implicit_courant": 5.0,
                       "dt_max": 0.01, "duration": 0.4},
        "domain": {"min": [0.0, 0.0, 0.0], "max": [0.12, 0.12, 0.15]}, "heat": {"enabled": False},
        "regions": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.12, 0.12, 0.08]}]}))
    sim.advance(0.4)
    s, st = sim.stats, sim.state
    assert s.dt_max == pytest.approx(5.0 * sim.model.sph.h / sim.model.pressure.sound_speed, rel=1e-6)
    assert s.pressure_unconverged == 0 and s.pressure_iterations < 5 * s.steps
    assert np.percentile(np.linalg.norm(st.v, axis=1), 99) < 1e-3


def test_implicit_pressure_tends_to_the_explicit_equation_of_state_as_dt_goes_to_zero():
    """dt -> 0: p -> k (rho - rho_0)_+, the explicit scheme's pressure.  The difference has a
    first-order part (dt rho div v*) and a second-order one (dt^2 k times the pressure Laplacian,
    O(1) at the explicit CFL limit): it must fall at least tenfold per tenfold smaller dt."""
    c = compressed_packing()
    k, n = 400.0, len(c["rho"])
    explicit = np.maximum(k * (c["rho"] - c["rho0"]), 0.0)
    errs = []
    for dt in (1e-5, 1e-6):
        solver = ImplicitPressure(n, np.float64, 1e-9, 1, 5000)
        p = np.zeros(n)
        solver.solve(c["rho"], c["m"], c["v"].copy(), c["phase"], c["nbr_start"], c["nbr"], c["gw"], c["rho0"], k,
                     2.0, True, dt, p)
        errs.append(np.abs(p - explicit).max() / explicit.max())
    assert errs[1] < 1e-3
    assert errs[0] / errs[1] > 8.0  # at least first order in dt


@pytest.fixture(scope="module")
def implicit_column():
    return settled_column(simulation={"pressure_solver": "implicit", "contact_solver": "implicit",
                                             "dt_max": 0.01})


@pytest.mark.slow  # settles a column for 1.5 s
def test_implicit_column_is_hydrostatic_at_four_times_the_explicit_step(implicit_column):
    """The settling column of test_settling with the implicit pressure and contacts: the step is the
    acoustic limit 1.5 h / c = 1.5 ms (the explicit CFL limit is 0.4 h / c = 0.4 ms), and the column still
    stands hydrostatically: slope * M = -rho_0 g within 10 %, slope within 20 % (as the explicit test)."""
    sim = implicit_column
    md, st, s = sim.model, sim.state, sim.stats
    assert md.pressure.courant == 1.5  # the default
    limit = 1.5 * md.sph.h / md.pressure.sound_speed
    # the steps are the acoustic limit, equalised to land on the end time (so a little shorter)
    assert limit * 0.99 < s.dt_max <= limit * (1.0 + 1e-6)
    assert s.limiter_counts.get("acoustic", 0) > 0.9 * s.steps
    assert s.pressure_unconverged == 0
    assert sim.mean_slope * sim.mean_moment == pytest.approx(-md.sph.rho0 * G, rel=0.10)
    assert sim.mean_slope == pytest.approx(-md.sph.rho0 * G, rel=0.20)
    speed = np.linalg.norm(st.v, axis=1)
    assert np.percentile(speed, 99) < 0.02 and s.wall_corrections == 0
    # the floor carries the column on its springs at their static overlap: no particle sinks into it
    assert st.x[:, 2].min() > R - 0.2 * R


def test_implicit_scene_fields_are_validated(make_scene):
    with pytest.raises(snowsim.SceneError) as e:
        make_scene({"simulation": {"pressure_solver": "iisph"}})
    assert "simulation.pressure_solver" in str(e.value) and "implicit" in str(e.value)
    with pytest.raises(snowsim.SceneError) as e:
        make_scene({"simulation": {"implicit_courant": 0.0}})
    assert "simulation.implicit_courant" in str(e.value)


def test_carried_eta_travels_with_its_particle_and_is_the_yield_law_of_its_velocity():
    """With eta updates in the implicit viscosity solve, the eta it leaves is the next step's lagged eta
    (instead of one more velocity-gradient pass).  It must move with its particle through the cell
    reorder, and it must be the yield law of the velocity it goes with: the stress eta gamma it gives
    within 2 % of tau_0 of the one from eta recomputed from that velocity (the solve's tolerance plus
    one step's motion of the particles), here during the box's impact (heat-drop at 0.09 s, the box
    slowed from 0.8 to 0.5 m/s)."""
    from snowsim.physics.viscosity_herschel_bulkley import velocity_gradient

    sim = snowsim.Simulation("heat-drop")
    sim.advance(0.09)
    st, visc = sim.state, sim.model.viscosity
    assert st.eta_of_v and st.specs["eta"].follows_sort
    # any permutation (a random one here) moves eta with the rest of the particle's state
    perm = np.random.default_rng(0).permutation(st.n)
    eta0, v0 = st.eta.copy(), st.v.copy()
    st.permute(perm)
    np.testing.assert_array_equal(st.eta, eta0[perm])
    np.testing.assert_array_equal(st.v, v0[perm])
    carried = st.by_id("eta")  # by particle: the sort below moves them back into cell order
    st.eta_of_v = False  # recompute eta from the velocity, as without eta updates
    step = sim.evaluate()  # sorts back into cell order, then the start-of-step forces
    gradv = np.zeros((st.n, 9), dtype=st.v.dtype)
    velocity_gradient(st.v, step.nbr_start, step.nbr, step.grad_v, gradv)
    g = np.empty_like(gradv)
    g[st.id] = gradv
    g = g.astype(np.float64)
    d = np.stack([2 * g[:, 0], 2 * g[:, 4], 2 * g[:, 8], g[:, 1] + g[:, 3], g[:, 2] + g[:, 6], g[:, 5] + g[:, 7]], 1)
    tr = d[:, :3].sum(1)  # the deviatoric shear rate (viscosity_herschel_bulkley.shear_rate)
    gamma = np.sqrt(0.5 * ((d[:, :3] ** 2).sum(1) + 2 * (d[:, 3:] ** 2).sum(1) - tr * tr / 3))
    snow = st.by_id("phase") == snowsim.physics.SNOW
    assert gamma[snow].max() > 0.05  # the snow is flowing (the yield-stress transition is near 1 / m = 0.01 / s)
    stress_error = np.abs(carried - st.by_id("eta"))[snow] * gamma[snow]
    assert stress_error.max() < 0.02 * visc.yield_stress
