"""Müller 2003 kernels: normalisation and moments, against closed forms."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from snowsim.physics import sph_kernels_mueller2003 as k
from snowsim.physics.sph_kernels_mueller2003 import lattice_mass

H = 0.02


def poly6(r, h=H):
    return k.w_poly6(r * r, h * h, k.poly6_coef(h))


def spiky_dwdr(r, h=H):
    # grad W = s (x_i - x_j) with |x_i - x_j| = r, so dW/dr = s r
    return k.spiky_grad_scale(r, h, k.spiky_grad_coef(h)) * r


def test_poly6_normalised():
    """int W dV = 4 pi int_0^h W(r) r^2 dr = 1."""
    val, _ = quad(lambda r: 4 * math.pi * r * r * poly6(r), 0, H)
    assert val == pytest.approx(1.0, rel=1e-10)


def test_kernels_vanish_beyond_support():
    assert poly6(H) == 0.0 and poly6(1.5 * H) == 0.0
    assert spiky_dwdr(H) == 0.0 and spiky_dwdr(2 * H) == 0.0
    assert k.visc_laplacian(H, H, k.visc_lap_coef(H)) == 0.0


def test_spiky_gradient_first_moment_is_minus_identity():
    """int x_a d_b W dV = -delta_ab, i.e. (4 pi / 3) int_0^h r^3 W'(r) dr = -1."""
    val, _ = quad(lambda r: 4 * math.pi / 3 * r**3 * spiky_dwdr(r), 0, H)
    assert val == pytest.approx(-1.0, rel=1e-10)


def test_spiky_gradient_points_away_from_neighbour():
    """grad_i W(x_i - x_j) points from i towards j (W falls with distance): s < 0."""
    assert k.spiky_grad_scale(0.5 * H, H, k.spiky_grad_coef(H)) < 0


def test_viscosity_laplacian_second_moment():
    """SPH Laplacian of f = |x|^2 (exact value 6): int |x|^2 lap W dV = 6."""
    c = k.visc_lap_coef(H)
    val, _ = quad(lambda r: 4 * math.pi * r**4 * k.visc_laplacian(r, H, c), 0, H)
    assert val == pytest.approx(6.0, rel=1e-10)


@pytest.mark.parametrize("ratio", [1.5, 2.0, 3.0])
def test_lattice_sum_converges_to_integral(ratio):
    """On a cubic lattice of spacing s, s^3 sum W -> int W dV = 1 as s/h -> 0,
    with error shrinking under refinement."""
    errs = []
    for s in (H / ratio, H / (2 * ratio), H / (4 * ratio)):
        m = lattice_mass(1.0, s, H)  # = 1 / sum W
        errs.append(abs(s**3 / m - 1.0))
    assert errs[2] < errs[0]
    assert errs[2] < 0.01


def test_lattice_mass_gives_rest_density_in_bulk():
    """Density summation in the interior of a lattice block equals rho0 exactly."""
    from snowsim.physics.neighbours_grid import NeighbourGrid
    from snowsim.physics.pressure_mueller2003 import density_summation

    s, h, rho0 = 0.01, 0.02, 400.0
    g = np.arange(12) * s
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3).astype(np.float64)
    m = np.full(len(x), lattice_mass(rho0, s, h))
    grid = NeighbourGrid([-0.01] * 3, [0.13] * 3, h, len(x), np.float64)
    perm = grid.sort(x)
    x, m = x[perm], m[perm]
    ns, nb = grid.build(x)
    rho = np.zeros(len(x))
    density_summation(x, m, ns, nb, h * h, k.poly6_coef(h), rho)
    inner = np.all((x > 2.5 * s) & (x < 8.5 * s), axis=1)
    assert inner.sum() > 100
    np.testing.assert_allclose(rho[inner], rho0, rtol=1e-9)
    assert rho[~inner].min() < 0.8 * rho0  # surface particles lack neighbours
