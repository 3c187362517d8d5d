"""Fixed regions (``regions[].fixed``, ``stages.hold``): held snow, a no-slip rough boundary.

Reference flow: a Newtonian film of thickness H on a plane inclined at theta,
no-slip at the floor (z = 0), free surface at z = H, steady (Nusselt film;
Bird, Stewart & Lightfoot, Transport Phenomena, §2.2)::

    mu du/dz = rho g sin(theta) (H - z),   u(z) = (rho g sin(theta) / mu) (H z - z^2 / 2),
    u(H) = rho g sin(theta) H^2 / (2 mu)

The viscous acceleration of that profile is -g sin(theta) everywhere (it
balances gravity along the slope).  Tolerances are those of the discretisation
at h = 2 spacings, measured: on the lattice the plain SPH two-pass operator
reads the interior at 90 % (the kernel's second moment), the layer as a whole
at 84 % (the floor layer at 62 %); without the no-slip extension of the held
particles' velocity (``physics.wall_noslip_adami2012``) a channel between two
held walls read 51 % of the balance.

The slab is 12 spacings deep between free-slip box walls and only particles
more than h from those walls are measured: a box wall cuts the kernel, and in
a 4-spacing slab the interior read 77 % of the balance and the film ran at 1.8x
its speed.
"""

import math

import numpy as np
import pytest
from helpers import scene

import snowsim

RHO, G, H, S = 400.0, 9.81, 0.05, 0.005
MU = 20.0  # Pa s: the film reaches its steady state in ~ 4 H^2 rho / (pi^2 mu) = 0.02 s per e-fold
THETA = math.radians(30.0)
L, D, NW = 0.4, 12 * S, 3  # length, slab depth, held floor layers


def _film(duration=0.3, consistency=MU, integration="implicit", yield_stress=0.0, **visc):
    gs = G * math.sin(THETA)
    return scene({
        "simulation": {"duration": duration, "fps": 20, "gravity": [gs, 0.0, -G * math.cos(THETA)]},
        "domain": {"min": [-0.1, 0.0, -NW * S - 0.01], "max": [L + 0.2, D, 0.12], "walls": ["y-", "y+"],
                   "wall": {"friction": 0.0, "tangential_damping_ratio": 0.0}},
        "snow": {"density": RHO, "spacing": S,
                 "viscosity": {"yield_stress": yield_stress, "flow_index": 1.0, "consistency": consistency,
                               "integration": integration, **visc}},
        "heat": {"enabled": False}, "sintering": {"enabled": False},
        "regions": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [L, D, H]},
                    {"shape": "box", "min": [-0.1, 0.0, -NW * S], "max": [L + 0.2, D, 0.0], "fixed": True}],
    }, base={"name": "film"})


def _nusselt(z):
    return RHO * G * math.sin(THETA) / MU * (H * z - z * z / 2)


def _window(st):
    """Free particles of the film's middle: 5 cm either side of x = L/2, more than h from the box walls."""
    x = st.x
    return (st.held == 0) & (np.abs(x[:, 0] - L / 2) < 0.05) & (np.abs(x[:, 1] - D / 2) < D / 2 - 2 * S - 1e-4)


def test_held_particles_do_not_move_and_the_film_runs_over_them():
    sim = snowsim.Simulation(_film(duration=0.01))
    x0 = sim.state.by_id("x").copy()
    held = sim.state.by_id("held") == 1
    assert held.sum() == int(round((L + 0.3) / S)) * 12 * NW
    sim.advance(0.01)  # 50 steps
    x1, v1 = sim.state.by_id("x"), sim.state.by_id("v")
    assert np.array_equal(x1[held], x0[held])  # not a rounding's worth: they are never moved
    assert np.all(v1[held] == 0.0)
    assert v1[~held, 0].mean() > 0.005  # the film slides down the slope (+x): measured 0.033 m/s


def test_the_nusselt_profile_is_in_balance_with_gravity_at_the_held_floor():
    # explicit viscosity, the same positions with and without: the difference is the viscous acceleration
    accs = []
    for mu in (MU, 0.0):
        sim = snowsim.Simulation(_film(consistency=mu, integration="explicit"))
        st = sim.state
        z = st.x[:, 2].astype(np.float64)
        st.v[:, 0] = np.where(st.held == 0, _nusselt(np.clip(z, 0.0, H)), 0.0)
        sim.evaluate(time_step=False)
        accs.append(st.acc[:, 0].astype(np.float64).copy())  # in cell order (evaluate sorts; v follows)
        sel, z_sel = _window(st), st.x[:, 2].astype(np.float64)
    a_visc = (accs[0] - accs[1])[sel]
    want = -G * math.sin(THETA)
    interior = (z_sel[sel] > 2 * S) & (z_sel[sel] < H - 2 * S)
    assert a_visc[interior].mean() == pytest.approx(want, rel=0.12)  # measured 0.89 of it
    assert a_visc.mean() == pytest.approx(want, rel=0.20)  # measured 0.84 (floor layer 0.62)


@pytest.mark.slow
def test_a_newtonian_film_on_a_held_floor_runs_at_the_nusselt_speed():
    """The top two layers' mean speed against the Nusselt profile rho g sin(theta) (h z - z^2 / 2) / mu
    at their mean height z, for the window's thickness h now: the film is finite and spreads, so
    the middle thins (h / H = 0.995 / 0.98 / 0.96 at 0.15 / 0.25 / 0.35 s, from the window's particle
    count).  Measured -1.5 / -1.0 / -2.9 % at those times (against the first thickness H: -2.5 /
    -4.8 / -9.8 %).  The paper's operator read -1.4 % against H at 0.25 and 0.3 s, by luck: its zigzag
    mode ran the floor layer at 1.95x (docs/physics.md#viscous-operator)."""
    sim = snowsim.Simulation(_film(duration=0.3))
    st = sim.state
    n0 = int(_window(st).sum())
    for t in (0.25, 0.3):  # about 12 e-folds of the start-up
        sim.advance(t - st.time)
        sel = _window(st)
        h = H * sel.sum() / n0
        top = sel & (st.x[:, 2] > H - 2 * S)
        z = float(st.x[top, 2].mean())
        u_s = RHO * G * math.sin(THETA) / MU * (h * z - z * z / 2)
        assert float(st.v[top, 0].mean()) == pytest.approx(u_s, rel=0.05), t


def test_fixed_regions_are_checked():
    base = {"regions": [{"shape": "box", "min": [0.05, 0.05, 0.02], "max": [0.15, 0.15, 0.1]},
                        {"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.2, 0.2, 0.02], "fixed": True}]}
    scene(base)  # valid
    bad = {"regions": [base["regions"][0], {**base["regions"][1], "velocity": [0.0, 0.0, -1.0]}]}
    with pytest.raises(snowsim.scene.SceneError, match=r"regions\[1\]\.velocity.*held at rest"):
        scene(bad)
    with pytest.raises(snowsim.scene.SceneError, match=r"regions\[1\]\.fixed.*implicit.*not yet"):
        scene({**base, "simulation": {"pressure_solver": "implicit"}})
    with pytest.raises(snowsim.scene.SceneError, match=r"regions\[0\]\.fixed.*nothing would move"):
        scene({"regions": [{**base["regions"][1]}]})


# A Bingham layer on the slope: tau(z) = rho g sin(theta) (H - z) is exact in the steady state whatever
# the law (force balance), so the layer yields below z_y = H - h_c with the critical thickness
# h_c = tau_0 / (rho g sin(theta)), the plug above it runs at u_p = rho g sin(theta) (H - h_c)^2 / (2 mu),
# and a layer thinner than h_c (tau_0 > rho g sin(theta) H) stands.  The scene's regularised law
# (Papanastasiou m = 100 s, eta <= 1e4 Pa s) still creeps there, at the speed its own 1-D closed form
# gives: u(H) = int_0^H gamma(tau(z)) dz with eta(gamma) gamma = tau solved for gamma.
GS = RHO * G * math.sin(THETA)


def _regularised_creep(tau0, m=100.0, eta_max=1e4, z_top=H - S):
    """u(z_top) of the regularised law's steady film (quadrature of its shear rate) [m/s]."""
    z = np.linspace(0.0, z_top, 2001)
    tau = GS * (H - z)
    lo, hi = np.full_like(z, 1e-12), np.full_like(z, 1e3)
    for _ in range(200):  # bisection in log gamma: eta(gamma) gamma is increasing
        g = np.sqrt(lo * hi)
        eta = np.minimum(MU + tau0 * (1.0 - np.exp(-m * g)) / g, eta_max)
        over = eta * g > tau
        hi, lo = np.where(over, g, hi), np.where(over, lo, g)
    g = np.sqrt(lo * hi)
    return float(np.sum(0.5 * (g[1:] + g[:-1]) * np.diff(z)))


def _bingham_film_surface_speed(fraction, duration):
    """Surface speed (the top two layers of the window) of the film with tau_0 = fraction * rho g sin H,
    the corrected and hourglass-controlled viscous operator (docs/physics.md#viscous-operator)."""
    sim = snowsim.Simulation(_film(duration=duration, yield_stress=fraction * GS * H, gradient_correction=True,
                                   hourglass_control=1.0))
    sim.advance(duration)
    st = sim.state
    sel = _window(st)
    z = st.x[:, 2]
    return float(st.v[sel & (z > z[sel].max() - 2 * S), 0].mean())


def test_a_bingham_layer_on_a_slope_flows_as_a_plug_over_its_critical_thickness():
    # tau_0 = rho g sin(theta) H / 2: the plug is the top half (h_c = H/2)
    # at 0.15 s (7 e-folds of the Newtonian start-up): within 1.6 % of the closed form from then on
    # (+1.6 / +1.1 / -0.9 / +0.3 % at 0.15 / 0.2 / 0.25 / 0.3 s, -0.8 % at 0.4 s)
    u_s = _bingham_film_surface_speed(0.5, 0.15)
    h_c = 0.5 * H
    assert u_s == pytest.approx(GS * (H - h_c) ** 2 / (2 * MU), rel=0.05)  # measured +1.6 %
    # the critical thickness that speed says (the closed form solved for h_c)
    assert H - math.sqrt(2 * MU * u_s / GS) == pytest.approx(h_c, rel=0.10)  # measured -0.8 %


@pytest.mark.slow
def test_a_bingham_layer_stands_below_its_critical_thickness_and_flows_above():
    # 10 % either side of the critical thickness (h_c = H / 0.9 and H / 1.1 for the layer's H)
    above = _bingham_film_surface_speed(0.9, 0.3)  # h_c = 0.9 H: the bottom 10 % (one spacing) yields
    below = _bingham_film_surface_speed(1.1, 0.3)  # h_c = 1.1 H: nothing yields
    # below: no faster than the regularised law creeps (measured 0.39 mm/s against 0.37 mm/s)
    assert below < 1.2 * _regularised_creep(1.1 * GS * H)
    # above: it flows, and the critical thickness its speed says is within 10 % (measured 0.91 mm/s against
    # 1.23 mm/s of the unregularised plug and 1.67 mm/s of the regularised law: the sheared layer is one
    # spacing, half the kernel, so the speed is not resolved, but h_c = H - sqrt(2 mu u / (rho g sin)) is)
    assert above > 1.5 * below
    assert H - math.sqrt(2 * MU * above / GS) == pytest.approx(0.9 * H, rel=0.10)  # measured +1.5 %
