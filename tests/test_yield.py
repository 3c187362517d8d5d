"""Yield stress: a block below yield keeps its shape; without yield stress it slumps.

Reference: a block of height H on a floor shears under its own weight with a
stress of order rho g H (= 400 * 9.81 * 0.1 ~ 390 Pa here).  With tau_0 well
above that it must not flow (Herschel-Bulkley: gamma = 0 for |tau| < tau_0);
with tau_0 = 0 it is a viscous fluid and spreads.
"""

import numpy as np
import pytest

import snowsim


def run_block(make_scene, tau0, model="papanastasiou", mu=5.0, n=0.6, t=0.5):
    sc = make_scene({
        "domain": {"min": [0, 0, 0], "max": [0.3, 0.3, 0.2]},
        "sintering": {"enabled": False},  # test the yield stress alone
        "snow": {"viscosity": {"model": model, "yield_stress": tau0, "consistency": mu, "flow_index": n}},
        "regions": [{"shape": "box", "min": [0.1, 0.1, 0.0], "max": [0.2, 0.2, 0.1]}],
    })
    sim = snowsim.Simulation(sc)
    x0 = sim.state.x.copy()
    sim.advance(t)
    return sim, x0


def height(x):
    return np.percentile(x[:, 2], 99)


def width(x):
    return np.percentile(x[:, 0], 99) - np.percentile(x[:, 0], 1)


@pytest.fixture(scope="module")
def blocks():
    from helpers import scene
    return {tau0: run_block(scene, tau0) for tau0 in (0.0, 2000.0)}


def test_block_below_yield_stays(blocks):
    sim, x0 = blocks[2000.0]
    x = sim.state.x
    assert height(x) == pytest.approx(height(x0), rel=0.03)
    assert width(x) == pytest.approx(width(x0), rel=0.03)
    # per-particle displacement: tiny next to the spacing
    disp = np.linalg.norm(sim.state.by_id("x") - x0, axis=1)
    assert np.percentile(disp, 95) < 0.2 * sim.model.sph.spacing


def test_no_yield_stress_slumps(blocks):
    sim0, x0 = blocks[0.0]
    simy, _ = blocks[2000.0]
    h0, hy = height(sim0.state.x), height(simy.state.x)
    assert h0 < 0.6 * height(x0)  # the fluid block spreads
    assert h0 / hy < 0.6  # measured final-height ratio: much less slump with tau_0
    assert width(sim0.state.x) > 1.4 * width(x0)


def test_paper_yield_model_flows_below_yield(make_scene):
    """The literal eq. (4) sets tau = 0 below yield, so a block with a large tau_0 has no
    viscous resistance at all and slumps like an inviscid fluid (SPEC's open point):
    its centre of mass drops, while the regularised default keeps it (test above)."""
    sim, x0 = run_block(make_scene, 2000.0, model="paper", t=0.3)
    assert sim.state.x[:, 2].mean() < 0.8 * x0[:, 2].mean()


def test_shear_rate_is_the_deviatoric_von_mises_rate():
    """gamma = sqrt(D':D' / 2), D = G + G^T, D' = D - tr(D) I / 3 (viscosity_herschel_bulkley.shear_rate).
    Closed forms: simple shear v_x = s y gives gamma = s; a uniform dilatation G = e I (the weakly
    compressible snow's acoustic breathing) gives 0, and added to a shear leaves it unchanged;
    uniaxial extension G = diag(e, -e/2, -e/2) gives sqrt(3) e."""
    from snowsim.physics.viscosity_herschel_bulkley import shear_rate

    def rate(g):
        return shear_rate(np.asarray(g, dtype=np.float64).reshape(9))

    s, e = 0.7, 0.3
    shear = np.zeros((3, 3))
    shear[0, 1] = s  # G_ab = d v_a / d x_b: v_x = s y
    assert rate(shear) == pytest.approx(s, rel=1e-12)
    assert rate(e * np.eye(3)) == pytest.approx(0.0, abs=1e-12)
    assert rate(shear + e * np.eye(3)) == pytest.approx(s, rel=1e-12)
    assert rate(np.diag([e, -e / 2, -e / 2])) == pytest.approx(np.sqrt(3) * e, rel=1e-12)


def test_kernel_average_keeps_a_constant_gradient_and_cancels_noise():
    """hb.kernel_average_gradient is a Shepard average: a constant velocity gradient G0 comes back
    exactly; G0 plus independent noise per particle comes back with the noise reduced, so its shear
    rate is close to that of G0, where the particles' own rates are inflated by the noise."""
    from snowsim.physics.neighbours_grid import NeighbourGrid
    from snowsim.physics.viscosity_herschel_bulkley import kernel_average_gradient, shear_rate

    rng = np.random.default_rng(3)
    s, h = 0.01, 0.02
    g = np.arange(10) * s
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + rng.normal(0, 0.05 * s, (1000, 3)) + 0.05
    grid = NeighbourGrid(np.zeros(3), np.full(3, 0.2), h, len(x), np.float64)
    x = x[grid.sort(x)]
    nbr_start, nbr = grid.build(x)
    phase = np.zeros(len(x), np.int8)
    g0 = np.zeros(9)
    g0[1] = 0.5  # simple shear, gamma = 0.5 / s
    out = np.zeros((len(x), 9))
    kernel_average_gradient(x, phase, nbr_start, nbr, h * h, np.tile(g0, (len(x), 1)), out)
    np.testing.assert_allclose(out, np.tile(g0, (len(x), 1)), rtol=1e-12, atol=1e-14)
    noisy = g0 + rng.normal(0, 0.5, (len(x), 9))  # noise as large as the mean flow
    kernel_average_gradient(x, phase, nbr_start, nbr, h * h, noisy, out)
    raw = np.array([shear_rate(r) for r in noisy])
    avg = np.array([shear_rate(r) for r in out])
    assert np.median(raw) > 2.0 * 0.5  # the particles' own rates: inflated by the noise
    assert abs(np.median(avg) - 0.5) < 0.5 * abs(np.median(raw) - 0.5)


def _cube_slump(make_scene, spacing):
    """A cube H = 0.2 m, tau_0 / (rho_0 g H) = 0.4, on a frictionless floor after 0.8 s: (slump / H,
    90th-percentile speed [m/s])."""
    sc = make_scene({
        "simulation": {"duration": 0.8},
        "domain": {"min": [-0.3, -0.3, 0.0], "max": [0.3, 0.3, 0.3], "walls": ["z-"],
                   "wall": {"friction": 0.0, "tangential_damping_ratio": 0.0}},
        "snow": {"spacing": spacing, "viscosity": {"yield_stress": 314.0, "flow_index": 1.0, "consistency": 1.0,
                                                    "max_viscosity": 1e5, "shear_rate": "kernel_average"}},
        "sintering": {"enabled": False},
        "regions": [{"shape": "box", "min": [-0.1, -0.1, 0.0], "max": [0.1, 0.1, 0.2]}],
    })
    sim = snowsim.Simulation(sc)
    h0 = height(sim.state.x)
    sim.advance(0.8)
    return (h0 - height(sim.state.x)) / 0.2, float(np.percentile(np.linalg.norm(sim.state.v, axis=1), 90))


# the one-dimensional force balance (Pashias & Boger 1996), s/H = 1 - 2 tau' (1 - ln 2 tau') at tau' = 0.4
# with Tresca's 2 tau_0 and with von Mises' sqrt(3) tau_0 (this model's)
SLUMP_TRESCA, SLUMP_VON_MISES = 0.021, 0.053


def test_bingham_cube_on_a_frictionless_floor_stops_within_the_force_balance(make_scene):
    """The cube's base yields (rho g H > sqrt(3) tau_0) and it must stop: at 1,000 particles, after
    0.8 s, at rest and slumped no further than the force balance allows (10 % margin).  Measured with
    the default operator 0.008 H; it rises with the resolution (0.012 / 0.019 / 0.032 H at 4,096 /
    8,000 / 15,625 particles: a creep after 0.1 s, the regularisation's plateau viscosity tau_0 m,
    growing with the resolution for a reason not yet found, docs/physics.md#yield-check),
    so the lower side of the range is asserted at 15,625 only (slow test below).  With the paper's
    operator 0.035 H at 1,000 and 0.09-0.16 H from 4,096 on (past the bound), and with each particle's
    own gradient 0.30 H at 4,096."""
    slump, p90 = _cube_slump(make_scene, 0.02)
    assert 0.0 < slump < 1.1 * SLUMP_VON_MISES, slump
    assert p90 < 0.01  # at rest (1 cm/s)


@pytest.mark.slow
def test_bingham_cube_at_15625_particles_slumps_as_the_force_balance_says(make_scene):
    """At 15,625 particles the slump lies within the force balance's range, 10 % either side
    (measured 0.032 H)."""
    slump, p90 = _cube_slump(make_scene, 0.008)
    assert 0.9 * SLUMP_TRESCA < slump < 1.1 * SLUMP_VON_MISES, slump
    assert p90 < 0.01


def test_a_block_that_should_stand_does_not_give_way_in_a_burst():
    """The built-in ``snow-block`` (0.16 m of snow, tau_0 / (rho_0 g H) = 0.48, above the 0.25 of a
    vertical cut's critical height 4 tau_0 / (rho g), Culmann) stands: over 0.5 s no particle moves
    faster than 5 cm/s (measured peak 2.2 cm/s at 0.46 s; with the particle shear rate the lattice
    gives way in a burst at 0.38 s, up to 25 cm/s: docs/physics.md#yield-check)."""
    sim = snowsim.Simulation(snowsim.load_scene("snow-block"))
    peak = 0.0
    for _ in range(25):
        sim.advance(0.02)
        peak = max(peak, float(np.linalg.norm(sim.state.v, axis=1).max()))
    assert peak < 0.05, peak
