"""Snow and meltwater of one particle mass in one SPH: a density per phase from volume fractions.

Meltwater is 2.5 times as dense as the snow it came from, so a particle keeps
its mass m and shrinks as it melts, to the rest density of its mixture::

    1 / rho0_i = (1 - w_i) / rho_s + w_i / rho_w          (rho_s: snow.density; rho_w: melting.water_density)

Summing masses (``rho_i = sum_j m_j W_ij``) would count a packed water
neighbour 2.5 times where a snow neighbour counts once: a snow particle at a
water surface would read itself compressed.  The density is summed over rest
*volumes* instead (the volume-fraction form of multi-phase SPH: Solenthaler &
Pajarola 2008, "Density contrast SPH interfaces"; Akinci et al. 2012 sum a
boundary's volumes the same way)::

    phi_i      = sum_j V0_j W_ij + rho_ghost(x_i) / rho_s,    V0_j = m_j / rho0_j
    rho_hat_i  = rho_s phi_i = sum_j m_hat_j W_ij + rho_ghost,  m_hat_j = m_j rho_s / rho0_j
    rho_i      = rho0_i phi_i                                  (the density every other force reads)

phi = 1 for any phase packed at its own rest spacing and across a snow-water
interface.  Its contact radius (walls and bodies, ``coupling_bell2005``) shrinks
with its volume, r_i = (s/2) (rho_s / rho0_i)^(1/3).  The pressure is one equation of
state in phi for every phase,
``p = k rho_s (phi - 1) = k (rho_hat - rho_s)`` (the bulk modulus K = k rho_s), and
the pressure force is the negative gradient of E = sum_i m_hat_i u(rho_hat_i),
du/drho_hat = p / rho_hat^2 -- the energy-conserving force of
``pressure_conservative`` evaluated with m_hat and rho_hat -- divided by the inertial
mass m_i::

    a_i = (m_hat_i / m_i) * [ - sum_j m_hat_j (p_i / rho_hat_i^2 + p_j / rho_hat_j^2) grad_i W_ij
                              - (p_i / rho_hat_i^2) grad_i rho_ghost ]

so a water column at rest has dp/dz = -rho_w g (the bracket is -grad p / rho_hat, and
m_hat / m = rho_s / rho0).  The backward-Euler solve of ``pressure_conservative`` solves
the same system when it is given m_hat, rho_hat and the mobility (m_hat_i / m_i) M_i.
Dry snow has rho0 = rho_s, m_hat = m, rho_hat = rho: the scheme is then the
conservative one, on the kernel W of this density.  That kernel is Wendland's C2
(``sph_kernels_wendland1995``, ``stages.multiphase``), not poly6: at one smoothing length
set by the snow, water has h = 2.7 of its own spacings, where poly6 pairs particles up.
Object particles count with rho_s (as before).
"""

from numba import njit

from . import OBJECT


@njit(inline="always", cache=True)
def mixture_density(w, rho_s, rho_w):
    """1 / ((1 - w) / rho_s + w / rho_w) [kg/m^3]: the rest density at liquid fraction w."""
    return 1.0 / ((1.0 - w) / rho_s + w / rho_w)


@njit(cache=True)
def rest_density(w, phase, rho_s, rho_w, m, r_dry, rho0, m_hat, radius):
    """rho0[i] = 1 / ((1 - w_i) / rho_s + w_i / rho_w) (rho_s on objects), m_hat[i] = m_i rho_s / rho0_i,
    radius[i] = r_dry (rho_s / rho0_i)^(1/3): the contact radius of a particle packed at its rest
    density (r_dry = s/2 for dry snow and objects)."""
    for i in range(w.shape[0]):
        r = rho_s if phase[i] == OBJECT else mixture_density(w[i], rho_s, rho_w)
        rho0[i] = r
        m_hat[i] = m[i] * (rho_s / r)
        radius[i] = r_dry if r == rho_s else r_dry * (rho_s / r) ** (1.0 / 3.0)


@njit(cache=True)
def true_density(rho_hat, rho0, rho_s, rho):
    """rho[i] = rho0_i rho_hat_i / rho_s [kg/m^3]."""
    inv = 1.0 / rho_s
    for i in range(rho.shape[0]):
        rho[i] = rho0[i] * rho_hat[i] * inv


@njit(cache=True)
def scale_rows(a, m_hat, m, gravity, out):
    """out[i] = (m_hat_i / m_i) a_i + gravity [m/s^2] (the pressure acceleration of the bracket a_i)."""
    for i in range(a.shape[0]):
        f = m_hat[i] / m[i]
        out[i, 0] = f * a[i, 0] + gravity[0]
        out[i, 1] = f * a[i, 1] + gravity[1]
        out[i, 2] = f * a[i, 2] + gravity[2]


@njit(cache=True)
def scaled_mobility(minv, m_hat, m, out):
    """out[i] = (m_hat_i / m_i) minv[i] for the (n, 6) symmetric 3x3 mobilities."""
    for i in range(minv.shape[0]):
        f = m_hat[i] / m[i]
        for c in range(6):
            out[i, c] = f * minv[i, c]
