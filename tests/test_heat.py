"""Heat conduction (9) and convection (10) against closed forms."""

import math

import numpy as np
import pytest
from scipy.special import erf

import snowsim
from snowsim.physics import sph_kernels_mueller2003 as kern
from snowsim.physics.heat_conduction_convection import air_temperature, heat_rate
from snowsim.physics.neighbours_grid import NeighbourGrid
from snowsim.physics.pressure_mueller2003 import density_summation
from snowsim.physics.sph_kernels_mueller2003 import flat_surface_density, lattice_mass

K = 1e-4  # conduction coefficient [m^2/s]
T1, T2 = -10.0, 30.0


def lattice(nx, ny, nz, s):
    g = [(np.arange(n) - (n - 1) / 2) * s for n in (nx, ny, nz)]
    return np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, 3)


def conduct(x, T, s, t_end, k=K, conv_rate=0.0, t_air=0.0):
    """Integrate dT/dt of eq. (9)-(10) with explicit Euler on fixed particles; l = h = 2 s."""
    l = 2 * s
    n = len(x)
    grid = NeighbourGrid(x.min(0) - l, x.max(0) + l, l, n, np.float64)
    perm = grid.sort(x)
    x, T = np.ascontiguousarray(x[perm]), T[perm].copy()
    ns, nb = grid.build(x)
    m = np.full(n, lattice_mass(400.0, s, l))
    rho = np.zeros(n)
    density_summation(x, m, ns, nb, l * l, kern.poly6_coef(l), rho)
    kc = np.full(n, k)
    expo, dT = np.zeros(n), np.zeros(n)
    dt = min(0.05 * l * l / k, 0.01 / conv_rate if conv_rate > 0 else math.inf)
    steps = int(math.ceil(t_end / dt))
    dt = t_end / steps
    f_lone = 1 - m[0] * kern.poly6_coef(l) * l**6 / 400.0
    f_flat = 1 - flat_surface_density(s, l, m[0]) / 400.0
    for _ in range(steps):
        heat_rate(x, m, rho, T, kc, ns, nb, l, kern.visc_lap_coef(l), 400.0, f_flat, f_lone, conv_rate, t_air,
                  expo, dT)
        T += dt * dT
    return x, T, m / rho, expo


def erf_error(s, width=0.08, length=0.3, t=6.25):
    """Max error on the centre line against T = (T1+T2)/2 + (T2-T1)/2 erf(x / (2 sqrt(k t)))."""
    n = [int(round(length / s)), int(round(width / s)), int(round(width / s))]
    x = lattice(*n, s)
    T0 = np.where(x[:, 0] < 0, T1, T2)
    x, T, _, _ = conduct(x, T0, s, t)
    axis = np.all(np.abs(x[:, 1:]) < 0.6 * s + 1e-12, axis=1)
    exact = 0.5 * (T1 + T2) + 0.5 * (T2 - T1) * erf(x[axis, 0] / (2 * math.sqrt(K * t)))
    return np.abs(T[axis] - exact).max() / (T2 - T1)


def test_conduction_matches_erf_and_converges():
    """Two half-blocks at T1, T2: the centre line follows the erf solution (sqrt(k t) = 2.5 cm);
    the max error, relative to T2 - T1, is below 4 % at s = 1 cm and shrinks at s = 5 mm."""
    e_coarse = erf_error(0.01)
    e_fine = erf_error(0.005)
    assert e_coarse < 0.04
    assert e_fine < 0.75 * e_coarse


def test_conduction_conserves_volume_weighted_temperature():
    """sum_i V_i T_i is constant under conduction alone (pair terms antisymmetric)."""
    rng = np.random.default_rng(0)
    s = 0.01
    x = lattice(10, 8, 6, s) + rng.uniform(-0.2, 0.2, size=(480, 3)) * s
    T0 = rng.uniform(-20, 40, size=len(x))
    xs, T, V, _ = conduct(x, T0.copy(), s, 20.0)
    # V depends on the (fixed) order; recompute the initial sum in the same order
    grid_order = np.lexsort((xs[:, 0],))  # any fixed order works for a sum
    assert np.std(T) < 0.5 * np.std(T0)  # it did conduct
    before = (V * _initial_in_order(x, T0, xs)).sum()
    assert (V * T).sum() == pytest.approx(before, rel=1e-12)
    assert grid_order.size == len(T)


def _initial_in_order(x, T0, xs):
    """T0 permuted to the order of xs (positions are unique)."""
    key = {tuple(np.round(p, 12)): t for p, t in zip(x, T0, strict=True)}
    return np.array([key[tuple(np.round(p, 12))] for p in xs])


def test_lone_particle_relaxes_exponentially():
    """T(t) = T_e + (T0 - T_e) exp(-c A t) for a lone particle (exposure o = 1)."""
    s, rate, t_air = 0.01, 0.8, 25.0
    x = np.zeros((1, 3))
    _, T, _, expo = conduct(x, np.array([-10.0]), s, 2.0, conv_rate=rate, t_air=t_air)
    assert expo[0] == pytest.approx(1.0)
    exact = t_air + (-10.0 - t_air) * math.exp(-rate * 2.0)
    # explicit Euler, rate dt = 0.01: (1 - r dt)^N vs e^(-r t) differs by ~ r^2 dt t / 2 relative
    dt = 0.01 / rate
    assert T[0] == pytest.approx(exact, abs=1.5 * 0.5 * rate**2 * dt * 2.0 * abs(exact - t_air))


def test_exposure_zero_inside_half_on_a_flat_surface():
    s = 0.01
    x = lattice(10, 10, 10, s)
    xs, _, _, expo = conduct(x, np.zeros(len(x)), s, 1e-9, conv_rate=1.0, t_air=10.0)
    lo, hi = xs.min(0), xs.max(0)
    deep = np.all((xs > lo + 1.5 * s) & (xs < hi - 1.5 * s), axis=1)
    assert np.all(expo[deep] == 0.0)
    # face centres (one coordinate on the boundary, the others well inside)
    on_face = (np.isclose(xs[:, 2], hi[2])) & np.all(np.abs(xs[:, :2]) < 2.6 * s, axis=1)
    assert expo[on_face] == pytest.approx(0.5, abs=0.01)  # the calibration point
    corner = np.all(np.isclose(xs, hi), axis=1)
    assert expo[corner][0] > expo[on_face].mean()


def test_air_temperature_curve():
    curve = [(0.0, -5.0), (1.0, 5.0), (3.0, 5.0)]
    assert air_temperature(curve, 99.0, -1.0) == -5.0
    assert air_temperature(curve, 99.0, 0.5) == pytest.approx(0.0)
    assert air_temperature(curve, 99.0, 10.0) == 5.0
    assert air_temperature([], 7.0, 1.0) == 7.0


def test_deep_snow_does_not_feel_the_air(make_scene):
    """In a simulated block, warm air only changes the temperature of exposed particles."""
    sim = snowsim.Simulation(make_scene({
        "simulation": {"gravity": [0, 0, 0]},
        "snow": {"conductivity": 0.0, "temperature": -10.0},
        "heat": {"air_temperature": 30.0},
        "regions": [{"shape": "box", "min": [0.05, 0.05, 0.05], "max": [0.15, 0.15, 0.15]}]}))
    sim.advance(0.2)
    st = sim.state
    warmed = st.T > -10.0 + 1e-6
    assert np.all(st.exposure[~warmed] == 0.0) and warmed.sum() > 0
    c = np.array([0.1, 0.1, 0.1])
    inner = np.all(np.abs(st.x - c) < 0.025, axis=1)
    assert inner.sum() >= 27 and np.all(st.T[inner] == pytest.approx(-10.0))
