"""The paper's §3.1 scene: a hot box dropped on cold snow, the air as hot as the box."""

import numpy as np
import pytest

import snowsim


@pytest.fixture(scope="module")
def run():
    sim = snowsim.Simulation(snowsim.load_scene("heat-drop"))
    st = sim.state
    t0_snow = st.T[st.body < 0].copy()
    sim.advance(0.4)
    return sim, t0_snow


def test_particle_counts_match_the_paper(run):
    sim, _ = run
    st = sim.state
    assert (st.body < 0).sum() == 2048 and (st.body == 0).sum() == 256


def test_box_lands_on_the_snow(run):
    sim, _ = run
    st, b = sim.state, sim.state.bodies
    snow_top = np.percentile(st.x[st.body < 0, 2], 99)
    assert b.X[0, 2] < 0.14  # it fell
    assert st.x[st.body == 0, 2].min() > snow_top - 2 * sim.model.sph.spacing  # no tunnelling
    assert np.isfinite(st.T).all()


def test_heat_flows_from_box_into_snow(run):
    sim, t0 = run
    st = sim.state
    snow, box = st.body < 0, st.body == 0
    assert st.T[box].mean() < 40.0 - 1.0  # the box cools
    # snow within one spacing of a box particle (the contact layer) warms
    from scipy.spatial import cKDTree

    d, _ = cKDTree(st.x[box]).query(st.x[snow])
    contact = d < 1.5 * sim.model.sph.spacing
    assert contact.sum() > 20
    assert st.T[snow][contact].mean() > -10.0 + 2.0
    # deep snow, far from box and air, is still at its initial temperature
    deep = st.x[snow, 2] < 0.03
    deep &= np.all((st.x[snow, :2] > 0.03) & (st.x[snow, :2] < 0.13), axis=1)
    assert deep.sum() > 50
    assert np.abs(st.T[snow][deep] + 10.0).max() < 0.5


def test_surface_snow_warms_towards_the_air(run):
    sim, _ = run
    st = sim.state
    snow = st.body < 0
    exposed = st.exposure[snow] > 0.3
    assert exposed.sum() > 50
    assert st.T[snow][exposed].mean() > -10.0 + 3.0
    assert st.T[snow].max() < 40.0  # no overshoot past the air / box temperature
