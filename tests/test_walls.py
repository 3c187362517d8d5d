"""Walls: ghost density of the lattice continued beyond them, and Bell-2005 contact."""

import numpy as np

import snowsim


def test_lattice_against_walls_has_rest_density(make_scene):
    """A lattice block filling a walled corner: faces and edges get exactly rho_0 from the
    ghost lattice, a three-wall corner within 0.5 % (its triple overlap is not modelled)."""
    sim = snowsim.Simulation(make_scene({
        "domain": {"min": [0, 0, 0], "max": [0.12, 0.12, 0.5]},
        "regions": [{"shape": "box", "min": [0, 0, 0], "max": [0.12, 0.12, 0.1]}]}))
    sim.evaluate()
    st, s, rho0 = sim.state, 0.01, sim.model.sph.rho0
    below_top = st.x[:, 2] < 0.1 - 2.5 * s  # away from the free surface
    near = (st.x < s) | (st.x > np.array([0.12, 0.12, 0.5]) - s)  # within s of a wall, per axis
    corner = near.sum(1) == 3
    assert corner.sum() == 4
    np.testing.assert_allclose(st.rho[below_top & ~corner], rho0, rtol=1e-5)
    np.testing.assert_allclose(st.rho[corner], rho0, rtol=0.005)


def test_wall_contact_stops_a_particle_and_never_pulls(make_scene):
    """A lone particle thrown at the floor bounces (damped) and never ends below it."""
    sim = snowsim.Simulation(make_scene({
        "simulation": {"gravity": [0, 0, 0]}, "heat": {"enabled": False},
        "regions": [{"shape": "box", "min": [0.1, 0.1, 0.02], "max": [0.11, 0.11, 0.03]}]}))
    sim.state.v[:] = [0.0, 0.0, -0.5]
    zmin = 1.0
    for _ in range(400):
        sim.step()
        zmin = min(zmin, float(sim.state.x[0, 2]))
    assert zmin > 0.0 and sim.stats.wall_corrections == 0
    vz = float(sim.state.v[0, 2])
    assert 0.0 < vz < 0.5  # rebounded, with energy lost to damping
