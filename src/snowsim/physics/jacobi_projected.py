"""The relaxed, projected Jacobi update of the implicit pressure solves (IISPH: Ihmsen et al. 2014, eq. 13)."""

from numba import njit


@njit(inline="always", cache=True)
def projected_update(p_i, r, d_i, omega, clamp):
    """(p_new, active): p_new = p_i + omega r / d_i, clamped at 0 when ``clamp``; a particle clamped
    at 0 with r <= 0 is expanding (no tension to find there) and not active (active = 0)."""
    pn = p_i + omega * r / d_i
    active = 1
    if clamp and pn <= 0.0:
        pn = 0.0
        if r <= 0.0:
            active = 0
    return pn, active
