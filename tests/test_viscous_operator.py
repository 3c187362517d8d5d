"""The viscous force's operator: the paper's two-pass form, its kernel-gradient correction
(``snow.viscosity.gradient_correction``) and its hourglass control
(``snow.viscosity.hourglass_control``, ``physics.viscosity_hourglass_ganzenmuller2015``).

References, on a cubic lattice of spacing s at h = 2 s:

* a velocity that alternates from one layer to the next, u_x = a (-1)^k in layer k along z,
  has the grid Laplacian ``d2u/dz2 = -4 u / s^2``: a viscous fluid damps it at ``nu 4 / s^2``.
  The SPH gradient (eq. 6) of it is zero on the lattice (each neighbour above is matched by one
  below with the same velocity), so the two-pass operator gives it no force at all;
* a quadratic shear flow u_x = c z^2 has ``div(2 mu D) / rho = 2 c nu`` exactly (Poiseuille).
"""

import numpy as np
import pytest
from helpers import scene

import snowsim
from snowsim.physics import viscosity_herschel_bulkley as hb
from snowsim.stages.viscosity import ViscosityParams, viscous_operator

RHO, S, MU = 400.0, 0.01, 20.0
LO, HI = 0.07, 0.23  # the block: 16 layers each way


def _block(mu=MU, integration="implicit", jitter=0.0, **visc):
    """A free 16 x 16 x 16 block in the air (no floor contact), Newtonian."""
    return scene({
        "simulation": {"duration": 0.1, "gravity": [0.0, 0.0, 0.0]},
        "domain": {"min": [0.0, 0.0, 0.0], "max": [0.3, 0.3, 0.3], "walls": []},
        "snow": {"density": RHO, "spacing": S,
                 "viscosity": {"yield_stress": 0.0, "flow_index": 1.0, "consistency": mu,
                               "integration": integration, **visc}},
        "heat": {"enabled": False}, "sintering": {"enabled": False},
        "regions": [{"shape": "box", "min": [LO] * 3, "max": [HI] * 3, "jitter": jitter}],
    }, base={"name": "block"})


def _viscous_acceleration(velocity, jitter=0.0, **visc):
    """The viscous acceleration of the velocity field velocity(x) with eta = MU everywhere, straight from
    the scene's operator (``stages.viscosity.viscous_operator``), the velocity, the interior particles
    (more than 2 h from the surface: the two-pass operator reaches that far) and the positions."""
    sim = snowsim.Simulation(_block(jitter=jitter, integration="implicit", **visc))
    step = sim.evaluate(time_step=False)  # sorts the particles and builds the pairs
    st = sim.state
    x = st.x.astype(np.float64)
    n = len(x)
    st.v[:] = velocity(x)
    op = viscous_operator(ViscosityParams.from_config(sim.scene.config), n, st.v.dtype, sim.model.sph.h)
    op.bind(st.x, step.nbr_start, step.nbr, step.grad_v)
    a = np.zeros_like(st.v)
    op.acceleration(st.rho, np.full(n, MU, dtype=st.v.dtype), st.v, step.nbr_start, step.nbr, step.grad_v, a)
    interior = np.all((x > LO + 4.5 * S) & (x < HI - 4.5 * S), axis=1)
    return a.astype(np.float64), st.v.astype(np.float64), interior, x


def _zigzag(x):
    v = np.zeros_like(x)
    v[:, 0] = 0.01 * (-1.0) ** np.floor(x[:, 2] / S)
    return v


PLAIN = {"gradient_correction": False, "hourglass_control": 0.0}  # the paper's operator
CORRECTED = {"gradient_correction": True, "hourglass_control": 0.0}
CONTROLLED = {"gradient_correction": True, "hourglass_control": 1.0}  # the default with implicit viscosity


@pytest.mark.parametrize("visc", [PLAIN, CORRECTED], ids=["plain", "corrected"])
def test_the_two_pass_operator_is_blind_to_a_layer_zigzag(visc):
    scale = MU / RHO * 4 * 0.01 / S**2  # nu |d2u/dz2| of the zigzag on the grid [m/s^2]
    a, _, inner, _ = _viscous_acceleration(_zigzag, **visc)
    assert np.abs(a[inner]).max() < 1e-4 * scale  # measured 2e-7: no force at all


@pytest.mark.parametrize("beta, least", [(1.0, 0.5), (0.25, 0.12)])  # measured 0.647, 0.162
def test_hourglass_control_damps_the_zigzag(beta, least):
    scale = MU / RHO * 4 * 0.01 / S**2
    a, v, inner, _ = _viscous_acceleration(_zigzag, gradient_correction=True, hourglass_control=beta)
    ax, ux = a[inner, 0], v[inner, 0]
    assert np.all(ax * ux < 0.0)  # every particle is pulled back towards its neighbours' speed
    assert least * scale < np.abs(ax).mean() < 1.2 * scale  # and no faster than the continuum damps it
    assert np.abs(a[inner, 1:]).max() < 1e-3 * scale  # along x only (float32 rounding)


@pytest.mark.parametrize("visc, rel", [(PLAIN, 0.12), (CORRECTED, 0.01), (CONTROLLED, 0.01)],
                         ids=["plain", "corrected", "controlled"])
def test_a_quadratic_shear_flow_has_its_exact_viscous_force(visc, rel):
    # plain: 0.897 of it (the lattice's M = sum_j (x_j - x_i) (x) V_j grad W_ij is about 0.95 I);
    # corrected: 1.000; with the hourglass control as well: 0.997
    c = 5.0  # u_x = c (z - 0.15)^2 [m/s]: 1 cm/s at the interior's edge
    a, _, inner, _ = _viscous_acceleration(lambda x: np.stack(
        [c * (x[:, 2] - 0.15) ** 2, 0 * x[:, 0], 0 * x[:, 0]], axis=1), **visc)
    want = 2.0 * c * MU / RHO
    assert a[inner, 0].mean() == pytest.approx(want, rel=rel)
    assert a[inner, 0].std() < 0.02 * want  # the same everywhere inside


@pytest.mark.parametrize("visc", [PLAIN, CONTROLLED], ids=["plain", "controlled"])
def test_the_viscous_force_conserves_momentum_and_only_dissipates(visc):
    def random_field(x):  # the same draws for both runs (same initial particle order)
        return np.random.default_rng(3).normal(0.0, 0.05, size=x.shape)

    a, v, _, _ = _viscous_acceleration(random_field, jitter=0.2, **visc)
    m = snowsim.Simulation(_block(jitter=0.2)).state.m.astype(np.float64)[:, None]  # all equal
    f = m * a
    assert np.abs(f.sum(axis=0)).max() < 1e-5 * np.abs(f).sum()  # linear momentum: antisymmetric pairs
    assert (f * v).sum() < 0.0  # power: dissipation only


@pytest.mark.parametrize("visc", [PLAIN, CORRECTED, CONTROLLED], ids=["plain", "corrected", "controlled"])
def test_the_implicit_operator_is_symmetric_positive_definite(visc):
    # conjugate gradients need A = A^T > 0, also with a viscosity that varies (pairs' eta_i + eta_j)
    sim = snowsim.Simulation(_block(integration="implicit", jitter=0.2, **visc))
    step = sim.evaluate(time_step=False)
    st = sim.state
    n = len(st.m)
    st.eta[:] = np.linspace(5.0, 50.0, n)
    vp = ViscosityParams.from_config(sim.scene.config)
    dt = 1e-3
    solver = hb.ImplicitViscosity(n, st.v.dtype, 1e-3, 50, viscous_operator(vp, n, st.v.dtype, sim.model.sph.h))
    solver.op.bind(st.x, step.nbr_start, step.nbr, step.grad_v)
    rng = np.random.default_rng(7)
    u, w = (rng.normal(size=(n, 3)).astype(st.v.dtype) for _ in range(2))
    au, aw = np.zeros_like(u), np.zeros_like(u)
    args = (st.m, st.rho, st.eta, step.nbr_start, step.nbr, step.grad_v, 1.0 / dt)
    solver._apply(*args, u, au)
    solver._apply(*args, w, aw)
    lhs, rhs = float((au.astype(np.float64) * w).sum()), float((u.astype(np.float64) * aw).sum())
    assert lhs == pytest.approx(rhs, rel=1e-4)
    mass_term = float((st.m.astype(np.float64)[:, None] * u * u).sum()) / dt
    assert float((au.astype(np.float64) * u).sum()) > mass_term  # the viscous part adds a positive form


def test_the_operator_fields_are_checked():
    with pytest.raises(snowsim.scene.SceneError, match=r"hourglass_control.*explicit.*not yet available"):
        scene({"snow": {"viscosity": {"hourglass_control": 1.0, "integration": "explicit"}}})
    with pytest.raises(snowsim.scene.SceneError, match=r"snow\.viscosity\.hourglass_control.*-1 \(automatic\)"):
        scene({"snow": {"viscosity": {"hourglass_control": -0.5}}})
    with pytest.raises(snowsim.scene.SceneError, match=r"snow\.viscosity\.hourglass_control"):
        scene({"snow": {"viscosity": {"hourglass_control": -2.0}}})
    auto = {"hourglass_control": -1.0}  # the default: on with implicit viscosity, off with explicit
    assert scene({"snow": {"viscosity": auto}}).config["snow"]["viscosity"]["hourglass_control"] == 1.0
    explicit = scene({"snow": {"viscosity": {**auto, "integration": "explicit"}}})
    assert explicit.config["snow"]["viscosity"]["hourglass_control"] == 0.0
    with pytest.raises(snowsim.scene.SceneError, match=r"snow\.viscosity\.gradient_correction"):
        scene({"snow": {"viscosity": {"gradient_correction": 2}}})


def _channel(s, yield_stress, duration, **visc):
    """Plane channel flow between two held plates 2 H apart (H = 0.05 m), gravity g along x (no pressure
    gradient across it), a 0.3 m long patch of it; the slab is 12 spacings deep between free-slip
    box walls (a box wall cuts the kernel: tests/test_fixed_regions.py)."""
    nw, depth = 3, 12 * s
    return scene({
        "simulation": {"duration": duration, "fps": 20, "gravity": [9.81, 0.0, 0.0]},
        "domain": {"min": [-0.1, 0.0, -nw * s - 0.01], "max": [0.6, depth, 2 * CH_H + nw * s + 0.01],
                   "walls": ["y-", "y+"], "wall": {"friction": 0.0, "tangential_damping_ratio": 0.0}},
        "snow": {"density": RHO, "spacing": s,
                 "viscosity": {"yield_stress": yield_stress, "flow_index": 1.0, "consistency": MU, **visc}},
        "heat": {"enabled": False}, "sintering": {"enabled": False},
        "regions": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.3, depth, 2 * CH_H]},
                    {"shape": "box", "min": [-0.1, 0.0, -nw * s], "max": [0.5, depth, 0.0], "fixed": True},
                    {"shape": "box", "min": [-0.1, 0.0, 2 * CH_H], "max": [0.5, depth, 2 * CH_H + nw * s],
                     "fixed": True}],
    }, base={"name": "channel"})


CH_H = 0.05


def _channel_window(st, s):
    """Free particles 5 cm either side of the patch's middle, more than 2 spacings from the box walls:
    positions and velocities [m, m/s]."""
    x, v = st.x.astype(np.float64), st.v.astype(np.float64)
    free = st.held == 0
    depth = 12 * s
    sel = free & (np.abs(x[:, 0] - np.median(x[free, 0])) < 0.05) & (np.abs(x[:, 1] - depth / 2) < depth / 2 - 2 * s
                                                                     - 1e-4)
    return x[sel], v[sel]


def _bingham_channel(z, tau0):
    """u(z) of the Bingham channel: (rho g (H z - z^2/2) - tau_0 z) / mu below the plug, z measured
    from the nearer plate, plug (|z - H| < z_p = tau_0 / (rho g)) at rho g (H - z_p)^2 / (2 mu)."""
    zz = np.minimum(np.minimum(z, 2 * CH_H - z), CH_H - tau0 / (RHO * 9.81))
    return (RHO * 9.81 * (CH_H * zz - zz * zz / 2) - tau0 * zz) / MU


@pytest.mark.slow
def test_a_sheared_newtonian_channel_stays_laminar_at_the_poiseuille_speed_with_hourglass_control():
    # u(H) = rho g H^2 / (2 mu).  With the two-pass operator alone the layers slide in pairs (the
    # zigzag mode), the vertical velocity grows to 0.05 m/s and the centre runs at 2.2x u(H) by
    # 0.15 s, still accelerating (measured; with the correction alone 2.3x)
    s = 0.005
    sim = snowsim.Simulation(_channel(s, 0.0, 0.15, **CONTROLLED))
    centre = []
    for t in (0.1, 0.05):
        sim.advance(t)
        x, v = _channel_window(sim.state, s)
        centre.append(float(v[np.abs(x[:, 2] - CH_H) < s, 0].mean()))
        assert np.sqrt((v[:, 2] ** 2).mean()) < 0.01 * centre[-1]  # laminar (measured 0.1 %)
        lower, upper = x[:, 2] < CH_H, x[:, 2] > CH_H
        assert v[lower, 0].mean() == pytest.approx(v[upper, 0].mean(), rel=0.02)  # symmetric
    assert centre[1] == pytest.approx(centre[0], rel=0.01)  # steady (measured -0.2 % from 0.1 to 0.15 s)
    assert centre[1] == pytest.approx(RHO * 9.81 * CH_H**2 / (2 * MU), rel=0.03)  # measured +1.6 %


def _plug_run(s, duration):
    """The Bingham channel (plug half-width z_p = H/2) with the corrected, hourglass-controlled operator:
    (plug speed, its closed form, RMS of u - u(z) over the window / plug speed)."""
    tau0 = 0.5 * RHO * 9.81 * CH_H
    sim = snowsim.Simulation(_channel(s, tau0, duration, **CONTROLLED))
    sim.advance(duration)
    x, v = _channel_window(sim.state, s)
    z = x[:, 2]
    u_plug = RHO * 9.81 * (CH_H - tau0 / (RHO * 9.81)) ** 2 / (2 * MU)
    plug = float(v[np.abs(z - CH_H) < 0.5 * tau0 / (RHO * 9.81), 0].mean())  # the plug's middle half
    rms = float(np.sqrt(((v[:, 0] - _bingham_channel(z, tau0)) ** 2).mean())) / u_plug
    return plug, u_plug, rms


def test_bingham_plug_flow_in_a_channel_matches_the_closed_form():
    # plug half-width z_p = tau_0 / (rho g) = H/2, H = 7.5 spacings, after 0.3 s (within 2 % from 0.15 s:
    # +0.9 / +2.1 / +2.1 / +1.0 % at 0.15 / 0.2 / 0.25 / 0.3 s).  At H = 10 spacings (the slow test below)
    # 1.5 % and 2.9 %, at 2.2x the time
    plug, u_plug, rms = _plug_run(0.1 / 15, 0.3)
    assert plug == pytest.approx(u_plug, rel=0.05)  # measured +1.0 % (plain operator at H = 10: +95 %, rising)
    assert rms < 0.05  # the profile, RMS of its error / plug speed: measured 3.5 %


@pytest.mark.slow
def test_bingham_plug_flow_converges_under_refinement():
    # H = 5, 7.5 and 10 spacings: profile RMS 5.0 / 3.4 / 2.9 %, plug -1.5 / +1.3 / +1.5 % (measured)
    runs = [_plug_run(s, 0.3) for s in (0.01, 0.1 / 15, 0.005)]
    for plug, u_plug, _ in runs:
        assert plug == pytest.approx(u_plug, rel=0.05)
    rms = [r for _, _, r in runs]
    assert rms[0] > rms[1] > rms[2]
