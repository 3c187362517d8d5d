"""Rigid bodies and the Bell-2005 snow-body coupling, against closed forms and conservation laws."""

import numpy as np
import pytest

import snowsim
from snowsim.rigid_bodies import RigidBodies, mass_properties, quat_from_euler_xyz, quat_to_matrix

FAR_SNOW = [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.02, 0.02, 0.02]}]


def body(**kw):
    b = {"name": "b", "shape": "box", "size": [0.04, 0.04, 0.04], "position": [0.1, 0.1, 0.1]}
    b.update(kw)
    return b


def test_mass_properties_of_a_box_lattice():
    """Point lattice of a cube with n^3 particles of mass m: I = M (n^2 - 1) s^2 / 6 + M s^2 / 6 = M (n s)^2 / 6."""
    n, s, m = 6, 0.01, 0.2
    g = (np.arange(n) - (n - 1) / 2) * s
    r = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    M, inertia = mass_properties(r, m, s)
    assert M == pytest.approx(n**3 * m)
    np.testing.assert_allclose(inertia, np.eye(3) * M * (n * s) ** 2 / 6, rtol=1e-12, atol=1e-15)


def test_quaternion_matches_rotation_matrix():
    R = quat_to_matrix(quat_from_euler_xyz([0, 0, 90]))
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    R = quat_to_matrix(quat_from_euler_xyz([30, 40, 50]))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_free_fall(make_scene):
    """A body away from snow and walls: z(t) = z0 + v0 t - g t^2 / 2 (symplectic Euler: error <= g t dt)."""
    sc = make_scene({"domain": {"max": [0.2, 0.2, 0.6]}, "regions": FAR_SNOW,
                     "bodies": [body(position=[0.12, 0.12, 0.5], velocity=[0.0, 0.0, 0.3])]})
    sim = snowsim.Simulation(sc)
    z0 = sim.state.bodies.X[0, 2]
    sim.advance(0.2)
    t = sim.state.time
    exact = z0 + 0.3 * t - 0.5 * 9.81 * t * t
    assert sim.state.bodies.X[0, 2] == pytest.approx(exact, abs=9.81 * t * sim.stats.dt_max)
    assert sim.state.bodies.V[0, 2] == pytest.approx(0.3 - 9.81 * t, rel=1e-6)
    # the particles move with the body
    sel = sim.state.body == 0
    assert sim.state.x[sel, 2].mean() == pytest.approx(sim.state.bodies.X[0, 2], abs=1e-5)


def test_spinning_body_keeps_angular_momentum(make_scene):
    """No torque: L is constant; for a body spinning about a principal axis omega and the
    kinetic energy are constant too, and the particles turn by omega t."""
    sc = make_scene({"simulation": {"gravity": [0, 0, 0]}, "regions": FAR_SNOW, "bodies": [
        body(shape="box", size=[0.06, 0.03, 0.02], angular_velocity=[0.0, 0.0, 3.0])]})
    sim = snowsim.Simulation(sc)
    b = sim.state.bodies
    L0 = b.L.copy()
    sel = sim.state.body == 0
    p0 = sim.state.by_id("x")[sim.state.by_id("body") == 0]
    sim.advance(0.5)
    np.testing.assert_allclose(b.L, L0, rtol=1e-12)
    np.testing.assert_allclose(b.omegas()[0], [0, 0, 3.0], rtol=1e-6, atol=1e-9)
    angle = np.arctan2(*quat_to_matrix(b.q[0])[[1, 0], 0])
    assert angle == pytest.approx(1.5, abs=1e-3)
    p1 = sim.state.by_id("x")[sim.state.by_id("body") == 0]
    c = b.X[0]
    r0, r1 = np.linalg.norm((p0 - c)[:, :2], axis=1), np.linalg.norm((p1 - c)[:, :2], axis=1)
    np.testing.assert_allclose(r1, r0, atol=1e-5)  # rigid: distances to the axis kept
    assert sel.sum() == 6 * 3 * 2


def test_coupling_conserves_momentum(make_scene):
    """Gravity and walls off: total momentum of snow + body is constant while the body
    ploughs into the snow (pair forces antisymmetric; explicit viscosity)."""
    sc = make_scene({
        "simulation": {"gravity": [0, 0, 0], "precision": "float64"},
        "domain": {"walls": [], "max": [0.3, 0.2, 0.2]},
        "snow": {"viscosity": {"integration": "explicit", "max_viscosity": 50.0}},
        "heat": {"enabled": False},
        "regions": [{"shape": "box", "min": [0.1, 0.05, 0.05], "max": [0.2, 0.15, 0.15]}],
        "bodies": [body(position=[0.06, 0.1, 0.1], velocity=[1.5, 0.0, 0.1], density=500.0)],
    })
    sim = snowsim.Simulation(sc)
    st, b = sim.state, sim.state.bodies

    def momentum():
        snow = st.body < 0  # recomputed: particles are reordered every step
        return (st.m[snow, None] * st.v[snow]).sum(0) + b.M[0] * b.V[0]

    p0 = momentum()
    sim.advance(0.05)
    assert b.V[0, 0] < 1.4  # the body was slowed by the snow: the coupling acted
    np.testing.assert_allclose(momentum(), p0, atol=1e-9 * abs(p0).sum())


def test_box_dropped_on_snow_comes_to_rest(make_scene):
    """A box dropped on a snow layer lands on it: no tunnelling (its bottom stays above the
    snow's base), no blow-up, and it stops."""
    sc = make_scene({
        "domain": {"max": [0.16, 0.16, 0.3]},
        "heat": {"enabled": False},
        "regions": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.16, 0.16, 0.06]}],
        "bodies": [body(size=[0.06, 0.06, 0.03], position=[0.08, 0.08, 0.12], density=400.0)],
    })
    sim = snowsim.Simulation(sc)
    b = sim.state.bodies
    sim.advance(0.4)
    snow_top = np.percentile(sim.state.x[sim.state.body < 0, 2], 95)
    bottom = sim.state.x[sim.state.body == 0, 2].min()
    assert abs(b.V[0]).max() < 0.05
    assert bottom > 0.6 * snow_top  # resting on (or pressed a little into) the snow
    assert b.X[0, 2] < 0.12  # it did fall
    assert np.isfinite(sim.state.x).all() and sim.stats.wall_corrections == 0


def test_a_step_linearly_implicit_in_the_contact_damping_has_its_closed_form():
    """Two particles at X -+ r e_x, each with an isotropic contact damping c: the cross terms of
    D6 = sum J^T D J cancel, so one step of (M6 + dt D6) (dV, dw) = dt (F + M g, tau) is per component
    V' = V + dt (F + M g) / (M + 2 c dt) and, about y and z, w' = dt tau / (I + 2 c r^2 dt)
    (about x, along r, the damping has no lever: w'_x = dt tau_x / I_xx)."""
    M, inertia, c, r, dt = 2.0, np.diag([0.1, 0.2, 0.3]), 5.0, 0.1, 0.01
    g = np.array([0.0, 0.0, -9.81])
    V0 = np.array([0.3, -0.2, 0.1])
    b = RigidBodies(["b"], [[0.5, 0.5, 0.5]], [[1.0, 0.0, 0.0, 0.0]], [V0], [[0.0, 0.0, 0.0]], [M], [inertia], [[]],
                    [False])
    x = np.array([[0.5 - r, 0.5, 0.5], [0.5 + r, 0.5, 0.5], [0.0, 0.0, 0.0]])
    f = np.array([[1.0, 0.5, -2.0], [1.0, -0.3, 2.0], [7.0, 7.0, 7.0]])  # the third is snow: not summed
    damp = np.array([[c, 0.0, 0.0, c, 0.0, c]] * 3)
    b.accumulate(x, np.array([0, 0, -1]), f, damp)
    F = f[0] + f[1]
    tau = np.cross(x[0] - 0.5, f[0]) + np.cross(x[1] - 0.5, f[1])
    b.advance(dt, 0.0, g)
    np.testing.assert_allclose(b.V[0], V0 + dt * (F + M * g) / (M + 2 * c * dt), rtol=1e-13)
    w = dt * tau / (np.diag(inertia) + 2 * c * r**2 * dt * np.array([0.0, 1.0, 1.0]))
    np.testing.assert_allclose(b.L[0], inertia @ w, rtol=1e-13, atol=1e-16)  # L from the start-of-step R = I
    np.testing.assert_allclose(b.X[0], 0.5 + dt * b.V[0], rtol=1e-15)


def test_scripted_phases(make_scene):
    """A dynamic body follows its script from the first phase's start; a scripted one from t = 0."""
    sc = make_scene({"domain": {"max": [0.2, 0.2, 0.6]}, "regions": FAR_SNOW, "bodies": [
        body(name="a", position=[0.12, 0.12, 0.4], script=[{"start": 0.1, "velocity": [0.0, 0.0, 0.5]}]),
        body(position=[0.12, 0.12, 0.2], motion="scripted", script=[
            {"start": 0.0, "velocity": [0.1, 0.0, 0.0]}, {"start": 0.1, "angular_velocity": [0.0, 0.0, 1.0]}])]})
    sim = snowsim.Simulation(sc)
    b = sim.state.bodies
    sim.advance(0.05)
    assert b.V[0, 2] < -0.3  # falling freely first
    assert b.V[1, 0] == pytest.approx(0.1)
    sim.advance(0.1)
    assert b.V[0, 2] == pytest.approx(0.5) and b.V[1, 0] == 0.0
    np.testing.assert_allclose(b.omegas()[1], [0, 0, 1.0], atol=1e-9)


def test_a_release_phase_makes_a_scripted_body_fall_freely(make_scene):
    """Held still by its script, then released at t_r = 0.1 s: it falls freely from rest,
    V_z(t) = -g (t - t_r) (here at t = 0.2 s, far from the snow), until a later phase takes it
    again; the ramp of that phase starts from the velocity it fell with."""
    from snowsim.scene import SceneError

    sc = make_scene({"domain": {"max": [0.2, 0.2, 0.6]}, "regions": FAR_SNOW, "bodies": [
        body(position=[0.12, 0.12, 0.45], motion="scripted", script=[
            {"start": 0.0}, {"start": 0.1, "release": True},
            {"start": 0.25, "velocity": [0.0, 0.0, 0.0], "ramp": 0.1}])]})
    sim = snowsim.Simulation(sc)
    b = sim.state.bodies
    g = -sc.config["simulation"]["gravity"][2]
    sim.advance(0.09)
    assert np.abs(b.V[0]).max() == 0.0
    z_r = b.X[0, 2]  # where it is released
    sim.advance(0.11)
    assert b.V[0, 2] == pytest.approx(-g * 0.1, rel=0.02)
    assert z_r - b.X[0, 2] == pytest.approx(0.5 * g * 0.1**2, rel=0.05)
    sim.advance(0.05)
    v_in = b.V[0, 2]
    sim.advance(0.05)  # halfway along the ramp from v_in to 0
    assert b.V[0, 2] == pytest.approx(0.5 * v_in, rel=0.05)
    with pytest.raises(SceneError) as e:
        make_scene({"regions": FAR_SNOW, "bodies": [
            body(motion="scripted", script=[{"start": 0.0}, {"start": 0.1, "release": True, "ramp": 0.1}])]})
    assert e.value.field == "bodies[0].script[1].ramp" and "release" in e.value.message
