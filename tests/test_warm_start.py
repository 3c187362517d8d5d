"""The implicit viscosity's warm start reaches the same solution as a cold start (same tolerance)."""

import numpy as np

import snowsim


def test_warm_start_matches_cold_solution(make_scene):
    sc = make_scene({"snow": {"viscosity": {"warm_start": True, "tolerance": 1e-4}},
                     "regions": [{"shape": "box", "min": [0.05, 0.05, 0.0], "max": [0.15, 0.15, 0.1], "jitter": 0.1}]})
    sim = snowsim.Simulation(sc)
    for _ in range(40):
        sim.step()
    st = sim.state
    step = sim.evaluate()
    nbr_start, nbr, grad_v, dt = step.nbr_start, step.nbr, step.grad_v, step.dt
    v_star = st.v + dt * st.acc
    solver = sim.stage("implicit_viscosity").solver
    a_prev = st.a_visc.copy()
    assert np.abs(a_prev).max() > 0  # the previous steps left a viscous change to start from
    u_cold = np.empty_like(st.v)
    it_cold = solver.solve(st.m, st.rho, st.eta, nbr_start, nbr, grad_v, dt, v_star, u_cold, st.phase)
    u_warm = np.empty_like(st.v)
    it_warm = solver.solve(st.m, st.rho, st.eta, nbr_start, nbr, grad_v, dt, v_star, u_warm, st.phase, a_prev)
    assert solver.last_converged and it_warm < it_cold
    # both meet ||r|| <= tol ||r(v*)||: the solutions agree to a small multiple of tol times the viscous change
    change = np.abs(u_cold - v_star).max()
    assert np.abs(u_warm - u_cold).max() <= 0.05 * change
    # momentum of the snow equals that of v* in both (restore_momentum)
    m = st.m[:, None].astype(np.float64)
    assert np.allclose((m * u_warm).sum(0), (m * v_star).sum(0), atol=1e-7)
    # the warm start's record of this step's change is (u - v*)/dt
    np.testing.assert_allclose(a_prev, (u_warm - v_star) / dt, rtol=1e-4, atol=1e-6 * np.abs(a_prev).max())


def _resting_block(make_scene, steps=40):
    sc = make_scene({"snow": {"viscosity": {"warm_start": True}},
                     "regions": [{"shape": "box", "min": [0.05, 0.05, 0.0], "max": [0.15, 0.15, 0.1], "jitter": 0.1}]})
    sim = snowsim.Simulation(sc)
    for _ in range(steps):
        sim.step()
    return sim


def _solve(sim, reference, dt_scale=1.0):
    """One solve from the state's step (fresh copies of the carried a_visc and eta); returns
    (u, operator applications, a_prev after, the solver)."""
    st = sim.state
    step = sim.evaluate()
    dt = step.dt * dt_scale
    v_star = st.v + dt * st.acc
    solver = sim.stage("implicit_viscosity").solver
    applied = [0]
    op = solver.op
    acceleration = op.acceleration

    def counted(*a, **k):
        applied[0] += 1
        return acceleration(*a, **k)

    op.acceleration = counted
    try:
        a_prev, eta, u = st.a_visc.copy(), st.eta.copy(), np.empty_like(st.v)
        solver.solve(st.m, st.rho, eta, step.nbr_start, step.nbr, step.grad_v, dt, v_star, u, st.phase, a_prev,
                     reference=reference)
    finally:
        del op.acceleration
    return u, applied[0], a_prev, solver


def test_a_steady_step_measures_its_tolerance_against_a_recent_residual_at_v_star(make_scene):
    """ImplicitViscosity.solve with a reference [rz, age, dt]: in a steady flow (the warm start's
    residual far below the reference's) the residual at v* is not measured, one operator application
    fewer, and the solution meets the same tolerance; a reference of another dt, too old, or one the
    warm start does not beat by far is measured afresh, and the step is then the one without a reference."""
    from snowsim.physics.viscosity_herschel_bulkley import REFERENCE_STEPS, REFERENCE_WARM

    sim = _resting_block(make_scene)
    # the 40 steps of the settling block took some recent references, and summary.json counts them
    taken = sim.stats.viscosity_reference_steps
    assert 0 < taken < 40 and sim.summary(1.0)["viscosity_solver"]["reference_steps"] == taken
    dt = sim.evaluate().dt
    # without a reference it measures the residual at v* and records it
    ref = [0.0, 0, 0.0]
    u0, n0, a0, solver = _solve(sim, ref)
    assert ref[0] > 0.0 and ref[1] == 0 and ref[2] == dt
    rz_vstar = ref[0]
    # a fresh reference of this step's own residual at v*: one application fewer, the same target
    ref1 = [rz_vstar, 0, dt]
    u1, n1, a1, _ = _solve(sim, ref1)
    assert ref1 == [rz_vstar, 1, dt] and n1 == n0 - 1
    np.testing.assert_array_equal(u1, u0)  # the same start, the same target: the same iterates
    # a reference 3 % off in its residual (a steady flow's drift): still the tolerance's solution
    ref2 = [1.03 * rz_vstar, 3, dt]
    u2, n2, _, _ = _solve(sim, ref2)
    change = np.abs(u0 - (sim.state.v + dt * sim.state.acc)).max()
    assert ref2[1] == 4 and n2 <= n0 - 1 and np.abs(u2 - u0).max() <= 0.05 * change
    # not steady: too old, another dt, or a warm start that is no longer far below the reference
    for stale in ([rz_vstar, REFERENCE_STEPS, dt], [rz_vstar, 0, 1.1 * dt],
                  [0.5 * _warm_rz(sim) / REFERENCE_WARM, 0, dt]):
        u3, n3, a3, _ = _solve(sim, stale)
        assert stale == [rz_vstar, 0, dt]  # measured afresh
        np.testing.assert_array_equal(u3, u0)
        np.testing.assert_array_equal(a3, a0)
        assert n3 == n0  # the two starts measured, in either order


def _warm_rz(sim):
    """r.z of the warm start v* + dt a_visc at the state's step."""
    from snowsim.physics import viscosity_herschel_bulkley as hb

    st = sim.state
    step = sim.evaluate()
    dt = step.dt
    v_star = st.v + dt * st.acc
    solver = sim.stage("implicit_viscosity").solver
    given = np.zeros(st.n, dtype=np.int8)
    hb.dirichlet_rows(st.phase, st.phase, False, given)
    solver.op.preconditioner(st.m, st.rho, st.eta, step.nbr_start, step.nbr, step.grad_v, dt, False, solver._no_ac,
                             solver.pinv)
    u = np.empty_like(st.v)
    rz, _ = solver._start(st.m, st.rho, st.eta, step.nbr_start, step.nbr, step.grad_v, 1.0 / dt, given, v_star, u,
                          st.a_visc, dt)
    return rz
