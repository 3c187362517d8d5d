"""Internal forces (pressure + Herschel-Bulkley viscosity) conserve linear momentum.

Every pair force is antisymmetric (m_i a_ij = -m_j a_ji), so with no walls and
no gravity sum_i m_i v_i is constant; the only error is floating-point rounding.
"""

import numpy as np
import pytest

import snowsim


def momentum(st):
    return (st.m[:, None].astype(np.float64) * st.v).sum(0)


@pytest.mark.parametrize("integration", ["explicit", "implicit"])
@pytest.mark.parametrize("precision,rtol", [("float64", 1e-10), ("float32", 2e-5)])
def test_momentum_conserved_without_walls_or_gravity(make_scene, integration, precision, rtol):
    sc = make_scene({
        "simulation": {"gravity": [0.0, 0.0, 0.0], "precision": precision, "dt_max": 2e-4},
        "domain": {"walls": []},
        "snow": {"viscosity": {"integration": integration, "yield_stress": 50.0, "consistency": 2.0,
                               "max_viscosity": 200.0}},
        "regions": [{"shape": "box", "min": [0.05, 0.05, 0.05], "max": [0.13, 0.13, 0.13], "jitter": 0.2}],
    })
    sim = snowsim.Simulation(sc)
    rng = np.random.default_rng(1)
    sim.state.v[:] = rng.normal(0, 0.3, size=sim.state.v.shape) + np.array([0.5, -0.2, 0.1])
    v0 = sim.state.by_id("v").copy()
    p0 = momentum(sim.state)
    scale = (sim.state.m[:, None] * np.abs(sim.state.v)).sum()
    for _ in range(40):
        sim.step()
    p1 = momentum(sim.state)
    # the forces did act: the random part of the velocities changed (viscosity damps it)
    dv = np.abs(sim.state.by_id("v") - v0).mean()
    assert 0.01 < dv < 1.0
    np.testing.assert_allclose(p1, p0, atol=rtol * scale)


def test_viscous_forces_only_dissipate(make_scene):
    """sum_i V_i f_i . v_i = -1/2 sum_i V_i eta_i D_i:D_i <= 0 (no energy created)."""
    from snowsim.physics import viscosity_herschel_bulkley as vh

    sc = make_scene({"simulation": {"precision": "float64"}, "snow": {"viscosity": {"integration": "explicit"}},
                     "regions": [{"shape": "box", "min": [0.05, 0.05, 0.0], "max": [0.13, 0.13, 0.08], "jitter": 0.1}]})
    sim = snowsim.Simulation(sc)
    st = sim.state
    rng = np.random.default_rng(3)
    for _ in range(3):
        st.v[:] = rng.normal(0, 1, size=st.v.shape)
        step = sim.evaluate()
        ns, nb, gw = step.nbr_start, step.nbr, step.grad_v
        gradv, tau, a_visc = np.zeros((st.n, 9)), np.zeros((st.n, 6)), np.zeros((st.n, 3))
        vh.velocity_gradient(st.v, ns, nb, gw, gradv)
        eta = rng.uniform(0.1, 10.0, size=st.n)
        vh.viscous_stress(gradv, eta, tau)
        vh.stress_divergence_acceleration(st.rho, tau, ns, nb, gw, a_visc)
        power = (st.m[:, None] * a_visc * st.v).sum()
        g = gradv.reshape(-1, 3, 3)
        d = g + g.transpose(0, 2, 1)
        expected = -0.5 * (st.m / st.rho * eta * (d * d).sum((1, 2))).sum()
        assert power < 0
        assert power == pytest.approx(expected, rel=1e-9)
