"""The viscous force's operator: the paper's two-pass form and the central pair form
(``snow.viscosity.pair_fraction``, ``physics.viscosity_pair_monaghan2005``).

Reference: on a cubic lattice of spacing s, a velocity that alternates from one
layer to the next, u_x = a (-1)^k in layer k along z, has the grid Laplacian
``d2u/dz2 = -4 u / s^2``: a viscous fluid damps it at ``nu 4 / s^2``.  The SPH
gradient (eq. 6) of it is zero on the lattice (each neighbour above is matched by
one below with the same velocity), so the paper's two-pass operator gives it no
force at all.  The pair form damps it, conserves linear and angular momentum and
only dissipates (its docstring gives the equations).
"""

import numpy as np
import pytest
from helpers import scene

import snowsim
from snowsim.physics import viscosity_herschel_bulkley as hb
from snowsim.physics import viscosity_pair_monaghan2005 as vpair
from snowsim.stages.viscosity import ViscosityParams, viscous_operator

RHO, S, MU = 400.0, 0.01, 20.0


def _block(mu=MU, pair_fraction=0.0, integration="explicit", jitter=0.0):
    """A free 16 x 16 x 16 block in the air (no floor contact), Newtonian."""
    return scene({
        "simulation": {"duration": 0.1, "gravity": [0.0, 0.0, 0.0]},
        "domain": {"min": [0.0, 0.0, 0.0], "max": [0.3, 0.3, 0.3], "walls": []},
        "snow": {"density": RHO, "spacing": S,
                 "viscosity": {"yield_stress": 0.0, "flow_index": 1.0, "consistency": mu,
                               "integration": integration, "pair_fraction": pair_fraction}},
        "heat": {"enabled": False}, "sintering": {"enabled": False},
        "regions": [{"shape": "box", "min": [0.07, 0.07, 0.07], "max": [0.23, 0.23, 0.23], "jitter": jitter}],
    }, base={"name": "block"})


def _viscous_acceleration(velocity, pair_fraction, jitter=0.0):
    """The viscous acceleration of the velocity field velocity(x) (the same positions with mu and
    with mu = 0: the difference), and the interior particles (more than 2 h from the surface: the
    two-pass operator reaches that far)."""
    accs = []
    for mu in (MU, 0.0):
        sim = snowsim.Simulation(_block(mu, pair_fraction, jitter=jitter))
        st = sim.state
        st.v[:] = velocity(st.x.astype(np.float64))
        sim.evaluate(time_step=False)  # sorts the particles: read everything after it
        accs.append(st.acc.astype(np.float64).copy())
    x = st.x.astype(np.float64)
    interior = np.all((x > 0.07 + 4.5 * S) & (x < 0.23 - 4.5 * S), axis=1)
    return accs[0] - accs[1], st.v.astype(np.float64), interior, x


def _zigzag(x):
    v = np.zeros_like(x)
    v[:, 0] = 0.01 * (-1.0) ** np.floor(x[:, 2] / S)
    return v


def test_the_two_pass_operator_is_blind_to_a_layer_zigzag_and_the_pair_form_damps_it():
    scale = MU / RHO * 4 * 0.01 / S**2  # nu |d2u/dz2| of the zigzag on the grid [m/s^2]
    a, v, inner, _ = _viscous_acceleration(_zigzag, 0.0)
    assert np.abs(a[inner]).max() < 1e-4 * scale  # measured 2e-7: no force at all
    for f, least in ((0.25, 0.12), (1.0, 0.5)):  # measured 0.162 and 0.648 of the grid Laplacian
        a, v, inner, _ = _viscous_acceleration(_zigzag, f)
        ax, ux = a[inner, 0], v[inner, 0]
        assert np.all(ax * ux < 0.0)  # every particle is pulled back towards its neighbours' speed
        assert np.abs(ax).mean() > least * scale
        assert np.abs(ax).mean() < 1.2 * scale  # and no faster than the continuum damps it
        assert np.abs(a[inner, 1:]).max() < 1e-3 * scale  # along x only (float32 rounding)


def test_the_pair_form_conserves_momentum_and_only_dissipates():
    def random_field(x):  # the same draws for both runs (same initial particle order)
        return np.random.default_rng(3).normal(0.0, 0.05, size=x.shape)

    a, v, _, x = _viscous_acceleration(random_field, 1.0, jitter=0.2)
    m = snowsim.Simulation(_block(pair_fraction=1.0, jitter=0.2)).state.m.astype(np.float64)[:, None]  # all equal
    f = m * a
    scale = np.abs(f).sum()
    assert np.abs(f.sum(axis=0)).max() < 1e-5 * scale  # linear momentum (pair forces are antisymmetric)
    torque = np.cross(x - x.mean(axis=0), f).sum(axis=0)
    assert np.abs(torque).max() < 1e-5 * scale * S  # angular momentum (they act along x_ij)
    assert (f * v).sum() < 0.0  # power: dissipation only


@pytest.mark.parametrize("pair_fraction", [0.0, 0.3, 1.0])
def test_the_implicit_operator_is_symmetric_and_its_block_preconditioner_exact_for_the_pair_form(pair_fraction):
    # conjugate gradients need A = A^T; the block preconditioner is A's exact 3x3 diagonal block
    # for the pair form (the two-pass block is an approximation, not checked here)
    sim = snowsim.Simulation(_block(pair_fraction=pair_fraction, integration="implicit", jitter=0.2))
    step = sim.evaluate(time_step=False)
    st = sim.state
    n = len(st.m)
    st.eta[:] = np.linspace(5.0, 50.0, n)  # a viscosity that varies: the pair mean must stay symmetric
    vp = ViscosityParams.from_config(sim.scene.config)
    dt = 1e-3
    solver = hb.ImplicitViscosity(n, st.v.dtype, 1e-3, 50, viscous_operator(vp, n, st.v.dtype, sim.model.sph.h))
    solver.op.bind(st.x)
    rng = np.random.default_rng(7)
    u, w = (rng.normal(size=(n, 3)).astype(st.v.dtype) for _ in range(2))
    au, aw = np.zeros_like(u), np.zeros_like(u)
    args = (st.m, st.rho, st.eta, step.nbr_start, step.nbr, step.grad_v, 1.0 / dt)
    solver._apply(*args, u, au)
    solver._apply(*args, w, aw)
    lhs, rhs = float((au.astype(np.float64) * w).sum()), float((u.astype(np.float64) * aw).sum())
    assert lhs == pytest.approx(rhs, rel=1e-4)
    assert float((au.astype(np.float64) * u).sum()) > 0.0  # positive definite on this u
    if pair_fraction == 1.0:
        solver.op.preconditioner(st.m, st.rho, st.eta, step.nbr_start, step.nbr, step.grad_v, dt, False,
                                 np.zeros((1, 6), dtype=st.v.dtype), solver.pinv)
        i = n // 2
        block = np.zeros((3, 3))
        for c in range(3):
            e = np.zeros((n, 3), dtype=st.v.dtype)
            e[i, c] = 1.0
            solver._apply(*args, e, au)
            block[:, c] = au[i]
        p = solver.pinv[i].astype(np.float64)  # (xx, xy, xz, yy, yz, zz) of B^-1
        pinv = np.array([[p[0], p[1], p[2]], [p[1], p[3], p[4]], [p[2], p[4], p[5]]])
        assert np.allclose(pinv @ block, np.eye(3), atol=1e-4)


def test_pair_fraction_is_a_bounded_scene_field():
    with pytest.raises(snowsim.scene.SceneError, match=r"snow\.viscosity\.pair_fraction.*1"):
        scene({"snow": {"viscosity": {"pair_fraction": 1.5}}})
    assert vpair.XI_HALF == 5.0  # d + 2 in three dimensions (Monaghan 2005)


@pytest.mark.slow
def test_a_sheared_channel_stays_laminar_with_a_share_of_the_pair_form():
    # Plane Poiseuille flow between two held plates 2H apart, gravity g along x (no pressure
    # gradient across): u(z) = rho g (2 H z - z^2) / (2 mu), u(H) = rho g H^2 / (2 mu).  With the
    # two-pass operator alone the layers slide in pairs (the zigzag mode), the vertical velocity grows
    # to 0.05 m/s and the centre runs at 2.2x u(H) by 0.15 s, still accelerating (measured).
    s, h_half, length, nw = 0.005, 0.05, 0.3, 3
    depth = 12 * s
    c = scene({
        "simulation": {"duration": 0.15, "fps": 20, "gravity": [9.81, 0.0, 0.0]},
        "domain": {"min": [-0.1, 0.0, -nw * s - 0.01], "max": [length + 0.3, depth, 2 * h_half + nw * s + 0.01],
                   "walls": ["y-", "y+"], "wall": {"friction": 0.0, "tangential_damping_ratio": 0.0}},
        "snow": {"density": RHO, "spacing": s,
                 "viscosity": {"yield_stress": 0.0, "flow_index": 1.0, "consistency": MU, "pair_fraction": 0.1}},
        "heat": {"enabled": False}, "sintering": {"enabled": False},
        "regions": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [length, depth, 2 * h_half]},
                    {"shape": "box", "min": [-0.1, 0.0, -nw * s], "max": [length + 0.2, depth, 0.0], "fixed": True},
                    {"shape": "box", "min": [-0.1, 0.0, 2 * h_half], "max": [length + 0.2, depth, 2 * h_half + nw * s],
                     "fixed": True}],
    }, base={"name": "channel"})
    sim = snowsim.Simulation(c)
    st = sim.state
    u_closed = RHO * 9.81 * h_half**2 / (2 * MU)
    centre = []
    for t in (0.1, 0.05):
        sim.advance(t)
        x, v = st.x.astype(np.float64), st.v.astype(np.float64)
        free = st.held == 0
        cx = np.median(x[free, 0])
        sel = free & (np.abs(x[:, 0] - cx) < 0.05) & (np.abs(x[:, 1] - depth / 2) < depth / 2 - 2 * s - 1e-4)
        mid = sel & (np.abs(x[:, 2] - h_half) < s)
        centre.append(float(v[mid, 0].mean()))
        assert np.sqrt((v[sel, 2] ** 2).mean()) < 0.01 * centre[-1]  # laminar (measured 0.2 %)
        lower, upper = sel & (x[:, 2] < h_half), sel & (x[:, 2] > h_half)
        assert v[lower, 0].mean() == pytest.approx(v[upper, 0].mean(), rel=0.02)  # symmetric about the centre
    assert centre[1] == pytest.approx(centre[0], rel=0.03)  # steady (measured +1.1 % from 0.1 to 0.15 s)
    # the lattice reads the pair form's shear at 0.65 and the two-pass at 0.90 of the continuum (h = 2
    # spacings), and the walls slip: 1.25 u(H) measured, the accuracy left open (docs/physics.md)
    assert 1.0 < centre[1] / u_closed < 1.35
