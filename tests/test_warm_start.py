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
