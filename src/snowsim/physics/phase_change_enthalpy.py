"""Melting and refreezing by the enthalpy method, with pressure melting (paper §5, first future item).

Every particle carries one conserved quantity, its specific enthalpy h [J/kg];
temperature T and liquid (mass) fraction w are functions of h.  A snow or
water particle, with h relative to ice at 0 °C unloaded::

    T_m(p) = T_m0 - beta f_c max(p, 0)          pressure melting (Clausius-Clapeyron)
    h_s    = c_i T_m                            ice at its melting point
    h <  h_s:            T = h / c_i,                         w = 0
    h_s <= h <= h_s + L: T = T_m,                             w = (h - h_s) / L
    h >  h_s + L:        T = T_m + (h - h_s - L) / c_w,       w = 1

c_i, c_w: heat capacities of ice and water [J/(kg K)]; L: latent heat [J/kg];
beta: the Clausius-Clapeyron slope of ice, dT_m/dp = T (v_w - v_i) / L =
-7.4e-8 K/Pa; p: the particle's SPH pressure; f_c: the stress concentration
at the grain bonds (``melting.contact_stress_factor``, docs/physics.md#melting):
the SPH pressure is the mean stress of porous snow, the ice carries it only in
its bonds.  So heat at the melting point melts instead of warming, and a
pressure drop refreezes what the load melted.  An object particle has h = c_b T.

Conduction, eq. (9) written as a heat flux so that sum_i m_th,i h_i is conserved::

    m_th,i dh_i/dt = sum_j (lam_i + lam_j)/2 V_i V_j (T_j - T_i) lap W_visc(r_ij, l)

lam = rho c k [W/(m K)]: the paper's k is a diffusivity [m^2/s]; with
lam = rho_0 c_i k for snow and rho_b c_b k_b for a body, ice that does not melt
follows eq. (9) as before (the pair term is antisymmetric: energy is exchanged,
not made).  m_th: the thermal mass [kg] (the snow particle's mass; rho_b s^3
for a body particle); V = m / rho, the SPH volume.  Convection, eq. (10), as the
same rate of temperature change: dh_i/dt += c_ref,i c A o_i (T_e - T_i), with
c_ref = c_i for snow and water, c_b for objects.

Refreezing: r is the particle's refrozen mass fraction (ice that was meltwater);
freezing adds to it what w loses, melting takes from it in proportion.
"""

import math

from numba import njit, prange

from . import FASTMATH, OBJECT, SNOW, WATER
from .heat_conduction_convection import conduction_sum, exposure_fraction
from .sintering_takahashi import activity
from .viscosity_herschel_bulkley import GAMMA_FLOOR, shear_rate

WATER_FRACTION = 1.0 - 1e-6
"""Snow with at least this liquid fraction becomes water (phase ``WATER``): less than a millionth
of its mass ice.  Not 1 exactly: water cooled by rounding-level conduction at 0 °C would flicker
between the phases."""

ICE_FRACTION_OF_WATER = 1e-3
"""Water becomes snow again only when more than this share of its mass has frozen (a hysteresis
band).  At the melting point the liquid fraction also moves with the pressure (T_m = T_m0 - beta
f_c p): a 200 Pa swing moves w by 1e-6, so water at rest at 0 °C with a single threshold flipped
to snow where its pressure fluctuated (40 particles within 0.4 s under a snow layer), taking the
snow's density and strength deep in the water."""


@njit(inline="always", cache=True)
def melting_point(p, t_m0, slope):
    """T_m(p) = T_m0 - slope max(p, 0) [°C]; slope = beta f_c [K/Pa]."""
    return t_m0 - slope * max(p, 0.0)


@njit(inline="always", cache=True)
def temperature_and_liquid(h, t_m, c_i, c_w, latent):
    """(T [°C], w) of a snow or water particle of specific enthalpy h [J/kg] at melting point t_m."""
    hs = c_i * t_m
    if h < hs:
        return h / c_i, 0.0
    if h <= hs + latent:
        return t_m, (h - hs) / latent
    return t_m + (h - hs - latent) / c_w, 1.0


@njit(cache=True)
def initial_enthalpy(T, w, phase, c_p, t_m0, c_i, c_w, latent, h):
    """h of a state at rest (p = 0): snow c_i T + w L (w > 0 only at T_m0), water above T_m0
    c_i T_m0 + L + c_w (T - T_m0); objects c_p T."""
    for i in range(T.shape[0]):
        if phase[i] == OBJECT:
            h[i] = c_p[i] * T[i]
        else:
            h[i] = c_i * min(T[i], t_m0) + w[i] * latent + c_w * max(T[i] - t_m0, 0.0)


@njit(parallel=True, cache=True, fastmath=FASTMATH)
def enthalpy_rate(x, m, rho, fill, T, lam, m_th, c_ref, nbr_start, nbr, l, lap_coef, rho0, f_flat, f_lone,
                  conv_rate, t_air, exposure, dhdt):
    """dhdt[i] = conduction + convection [W/kg] (module doc); exposure[i] = o_i (as ``heat_rate``) from
    the kernel fill ``fill`` [kg/m^3] against rho0 (the snow-equivalent density rho_hat of
    ``density_multiphase``; rho for a single phase).

    lam: thermal conductivity [W/(m K)]; m_th: thermal mass [kg]; c_ref: the heat capacity that
    turns the convection rate into an enthalpy rate [J/(kg K)]; l, lap_coef: the heat kernel's
    radius [m] and Laplacian factor; conv_rate: c A [1/s]; t_air: T_e [°C].
    """
    for i in prange(x.shape[0]):
        acc = conduction_sum(i, x, m, rho, T, lam, nbr_start, nbr, l, lap_coef)
        ti = T[i]
        o = exposure_fraction(1.0 - fill[i] / rho0, f_flat, f_lone)
        exposure[i] = o
        dhdt[i] = m[i] / rho[i] * acc / m_th[i] + c_ref[i] * conv_rate * o * (t_air - ti)


@njit(parallel=True, cache=True)
def phase_change(h, dhdt, dt, p, phase, c_p, t_m0, slope, c_i, c_w, latent, T, w, refrozen, t_melt):
    """h += dt dh/dt; then T, w, the refrozen fraction, the melting point and the phase from h and p.

    slope = beta f_c [K/Pa]; snow becomes WATER when w reaches ``WATER_FRACTION`` and SNOW again when
    w falls below 1 - ``ICE_FRACTION_OF_WATER``;
    t_melt[i]: T_m(p_i) [°C] (objects: NaN-free 0, unused).
    """
    for i in prange(h.shape[0]):
        hi = h[i] + dt * dhdt[i]
        h[i] = hi
        if phase[i] == OBJECT:
            T[i] = hi / c_p[i]
            t_melt[i] = 0.0
            continue
        tm = melting_point(p[i], t_m0, slope)
        t_new, w_new = temperature_and_liquid(hi, tm, c_i, c_w, latent)
        w_old = w[i]
        r = refrozen[i]
        if w_new < w_old:
            r += w_old - w_new  # what froze is refrozen ice
        elif w_new > w_old:
            r *= (1.0 - w_new) / (1.0 - w_old) if w_old < 1.0 else 0.0  # melting takes ice in proportion
        refrozen[i] = min(max(r, 0.0), 1.0 - w_new)
        T[i] = t_new
        w[i] = w_new
        t_melt[i] = tm
        if phase[i] == WATER:
            if w_new < 1.0 - ICE_FRACTION_OF_WATER:
                phase[i] = SNOW
        elif w_new >= WATER_FRACTION:
            phase[i] = WATER


@njit(cache=True)
def heat_content(h, m_th):
    """sum_i m_th,i h_i [J] (relative to ice at 0 °C; objects to 0 °C of their material)."""
    e = 0.0
    for i in range(h.shape[0]):
        e += m_th[i] * h[i]
    return e


# Wet snow (docs/physics.md#wet-snow): strength and bonding as functions of the liquid fraction.

@njit(inline="always", cache=True)
def softening(w, w_soft):
    """s(w) = (e^(-w/w_s) - e^(-1/w_s)) / (1 - e^(-1/w_s)): 1 when dry, 0 at w = 1 (water)."""
    e1 = math.exp(-1.0 / w_soft)
    return max((math.exp(-w / w_soft) - e1) / (1.0 - e1), 0.0)


@njit(inline="always", cache=True)
def wet_bonding(w, w_peak, peak, w_slush):
    """g(w) = (1 + A (w/w_p) e^(1 - w/w_p)) max(0, 1 - w/w_sl): capillary bonds peak at w_p with
    1 + A times the dry bond, and vanish towards slush (w_sl)."""
    a = w / w_peak
    return (1.0 + peak * a * math.exp(1.0 - a)) * max(1.0 - w / w_slush, 0.0)


@njit(parallel=True, cache=True)
def wet_strength(w, refrozen, phase, w_soft, hardening, sigma):
    """sigma[i] = s(w_i) (1 + H r_i): the factor on the dry Herschel-Bulkley viscosity; 0 on water
    and on objects (they carry no viscous stress)."""
    for i in prange(w.shape[0]):
        if phase[i] == OBJECT:
            sigma[i] = 0.0
        else:
            sigma[i] = softening(w[i], w_soft) * (1.0 + hardening * refrozen[i])


@njit(parallel=True, cache=True)
def eta_wet(gradv, mu, n, tau0, m_reg, eta_max, mu_water, sigma, phase, eta):
    """eta = mu_w + sigma_i (mu gamma^(n-1) + tau_0 (1 - e^(-m gamma)) / gamma), capped [Pa s];
    m_reg = inf is the plain (biviscous) law; 0 on objects."""
    for i in prange(gradv.shape[0]):
        if phase[i] == OBJECT:
            eta[i] = 0.0
            continue
        gam = max(shear_rate(gradv[i]), GAMMA_FLOOR)
        dry = mu * gam ** (n - 1.0) + tau0 * (-math.expm1(-m_reg * gam)) / gam
        eta[i] = min(mu_water + sigma[i] * dry, eta_max)


@njit(cache=True)
def wet_sintering_activity(T, w, refrozen, t_cold, t_warm, w_peak, peak, w_slush, bond, theta):
    """theta[i] = clamp((T - T_cold) / (T_warm - T_cold), 0, 1) g(w_i) (1 + B r_i)."""
    inv = 1.0 / (t_warm - t_cold)
    for i in range(T.shape[0]):
        theta[i] = activity(T[i], t_cold, inv) * wet_bonding(w[i], w_peak, peak, w_slush) * (1.0 + bond * refrozen[i])

