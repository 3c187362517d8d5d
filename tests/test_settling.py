"""A resting column settles to hydrostatic equilibrium.

Reference: dp/dz = -rho_0 g (hydrostatics), so p = rho_0 g (depth) and, from
p = k (rho - rho_0), the density rises by rho_0 g depth / k with depth.

The SPH gradient of a linear field p = a z is a M, with M the first moment
M_i = sum_j V_j (z_j - z_i) (grad W_ij)_z of the particle packing (1 in the
continuum; 0.947 on the h = 2 s cubic lattice, test_gradient_moment_on_lattice;
about 0.92 in the settled, slightly disordered packing).  So the discrete
column stands at slope -rho_0 g / M: the tests check that within 10 % with M
measured on the packing, and the slope itself against -rho_0 g within 20 %.

The column is Newtonian (eta = 30 Pa s): its sloshing decays at about
nu (pi / 2H)^2 = 3 /s, and the slow particle-scale rearrangement of the
packing (eta / (rho_0 g s) = 0.8 s) has mostly run out by 1 s.  With an
accurate viscous solve a stiffer column (eta = 100 Pa s) is still 13 % steep
at 1.5 s (measured), so the settling time is what the viscosity buys here.
Slopes are averaged over 25 samples in 1.0-1.5 s.

The settled packing is chaotic: perturbations at the rounding level move the
result.  Measured over 8 runs of this column (float32 and float64, with and
without fast-math kernels, 0.01-0.1 % of a spacing of initial jitter): slope
7.6-16.6 % steeper than rho_0 g, slope * M off by -0.6..+7.5 %.  Run on to
3-4 s, float32 and float64 both level out at about +12 % / +3.5 %, with the
99th-percentile speed still 5 mm/s (the column never comes fully to rest).
The tolerances below (20 % and 10 %) cover that spread; a pressure force off
by the factor 2 of the printed Müller form fails them by far.  The column is
settled with Müller's symmetric force and with the default, energy-conserving
one (``pressure_conservative``: poly6 gradient, the walls' ghost density pushing).
"""

import numpy as np
import pytest
from helpers import G, interior, settled_column

_SETTLED = {}


def settled(pressure_force):
    """The column settled with this snow.pressure_force (once per test session)."""
    if pressure_force not in _SETTLED:
        _SETTLED[pressure_force] = settled_column(pressure_force=pressure_force)
    return _SETTLED[pressure_force]


@pytest.fixture(params=["symmetric", "conservative"])
def column(request):
    return settled(request.param)


@pytest.mark.slow  # settles a column for 1.5 s
def test_column_comes_to_rest(column):
    st = column.state
    speed = np.linalg.norm(st.v, axis=1)
    # at rest: kinetic speeds far below the free-fall speed sqrt(2 g H) ~ 2.2 m/s
    assert np.percentile(speed, 99) < 0.02
    assert np.isfinite(st.x).all()
    assert column.stats.wall_corrections == 0


@pytest.mark.slow  # settles a column for 1.5 s
def test_density_near_rest_density(column):
    st, sph = column.state, column.model.sph
    top = np.percentile(st.x[:, 2], 99.5)
    sel = interior(st, sph.h, top)
    assert sel.sum() > 50
    # max compression rho0 g H / k = 400 * 9.81 * 0.25 / 400 = 2.5 kg/m^3 (0.6 %): the mean
    # within 1 %, every interior particle within 3 % (local disorder of the settled packing)
    assert st.rho[sel].mean() == pytest.approx(sph.rho0, rel=0.01)
    np.testing.assert_allclose(st.rho[sel], sph.rho0, rtol=0.03)


@pytest.mark.slow  # settles a column for 1.5 s
def test_pressure_is_hydrostatic(column):
    """Slope of p against height in the interior = -rho_0 g within 20 % (see module doc)."""
    assert column.mean_slope == pytest.approx(-column.model.sph.rho0 * G, rel=0.20)


@pytest.mark.slow  # settles a column for 1.5 s
def test_pressure_balances_gravity_on_the_packing():
    """The discrete balance: slope * M = -rho_0 g within 10 %, M measured on the settled packing
    (M is the moment of the spiky gradient: Müller's force)."""
    column = settled("symmetric")
    assert 0.85 < column.mean_moment < 1.0  # a packing of SPH particles, not a broken one
    assert column.mean_slope * column.mean_moment == pytest.approx(-column.model.sph.rho0 * G, rel=0.10)


def test_gradient_moment_on_lattice():
    """The discrete first moment quoted above: sum_j V_j (z_j - z_i) (grad W_ij)_z on the
    h = 2 s cubic lattice is 0.947 (1 in the continuum, test_kernels), -> 1 as h/s grows."""
    from snowsim.physics import sph_kernels_mueller2003 as k
    from snowsim.physics.sph_kernels_mueller2003 import lattice_mass

    def moment(ratio, s=0.01):
        h = ratio * s
        r = np.arange(-4, 5) * s
        g = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
        d = np.linalg.norm(g, axis=1)
        sc = np.array([k.spiky_grad_scale(x, h, k.spiky_grad_coef(h)) for x in d])
        return float((lattice_mass(1.0, s, h) * g[:, 2] * sc * -g[:, 2]).sum())

    assert moment(2.0) == pytest.approx(0.947, abs=0.001)
    assert abs(moment(4.0) - 1) < abs(moment(2.0) - 1)


@pytest.mark.slow  # settles a column for 1.5 s
def test_mueller_printed_form_doubles_the_pressure(make_scene):
    """Müller's (p_i + p_j)/2 form estimates grad p / 2 in the bulk (docs/physics.md), so the
    column stands at twice the hydrostatic pressure: slope -2 rho_0 g / M, within 8 % (measured
    3.3-4.7 % over three runs: float32, float64, 0.01 % jitter; this form also carries
    p_i sum_j V_j grad W_ij, which vanishes only on a perfect lattice)."""
    sim = settled_column(make_scene, "mueller2003")
    assert sim.mean_slope * sim.mean_moment == pytest.approx(-2 * sim.model.sph.rho0 * G, rel=0.08)
