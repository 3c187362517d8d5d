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
