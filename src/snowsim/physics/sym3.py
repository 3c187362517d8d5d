"""Symmetric 3x3 matrices stored as six numbers (xx, xy, xz, yy, yz, zz): inline helpers."""

from numba import njit


@njit(inline="always", cache=True)
def sym3_inverse(a0, a1, a2, a3, a4, a5):
    """The inverse of the symmetric matrix (a0..a5), by cofactors, as six numbers."""
    c00 = a3 * a5 - a4 * a4
    c01 = a2 * a4 - a1 * a5
    c02 = a1 * a4 - a2 * a3
    c11 = a0 * a5 - a2 * a2
    c12 = a1 * a2 - a0 * a4
    c22 = a0 * a3 - a1 * a1
    inv = 1.0 / (a0 * c00 + a1 * c01 + a2 * c02)
    return inv * c00, inv * c01, inv * c02, inv * c11, inv * c12, inv * c22


@njit(inline="always", cache=True)
def sym3_apply(s, i, x, y, z):
    """s[i] (a symmetric matrix as row i of an (n, 6) array) times the vector (x, y, z)."""
    return (s[i, 0] * x + s[i, 1] * y + s[i, 2] * z,
            s[i, 1] * x + s[i, 3] * y + s[i, 4] * z,
            s[i, 2] * x + s[i, 4] * y + s[i, 5] * z)


@njit(inline="always", cache=True)
def sym3_quad(s, i, x, y, z):
    """w . s[i] w for the symmetric matrix s[i] (row i of an (n, 6) array) and w = (x, y, z)."""
    return (s[i, 0] * x * x + s[i, 3] * y * y + s[i, 5] * z * z
            + 2.0 * (s[i, 1] * x * y + s[i, 2] * x * z + s[i, 4] * y * z))


@njit(inline="always", cache=True)
def store6(s, i, e):
    """s[i, :] = the six numbers e."""
    s[i, 0] = e[0]
    s[i, 1] = e[1]
    s[i, 2] = e[2]
    s[i, 3] = e[3]
    s[i, 4] = e[4]
    s[i, 5] = e[5]


@njit(inline="always", cache=True)
def scaled_or_identity(ac, i, md, use_ac):
    """md C_i as (xx, xy, xz, yy, yz, zz): C_i the symmetric matrix ac[i] with ``use_ac``, else I (the mass
    term m_i/dt C_i of the implicit viscosity's diagonal blocks)."""
    if use_ac:
        return md * ac[i, 0], md * ac[i, 1], md * ac[i, 2], md * ac[i, 3], md * ac[i, 4], md * ac[i, 5]
    return md, 0.0 * md, 0.0 * md, md, 0.0 * md, md


@njit(inline="always", cache=True)
def add_isotropic_outer(b0, b1, b2, b3, b4, b5, c, x, y, z):
    """(b0..b5) + c (|w|^2 I + w w^T) for w = (x, y, z): the diagonal block that a velocity gradient's
    stress tau = eta (G + G^T) gives through one gradient weight w (``block_preconditioner``)."""
    w2 = x * x + y * y + z * z
    return (b0 + c * (w2 + x * x), b1 + c * x * y, b2 + c * x * z,
            b3 + c * (w2 + y * y), b4 + c * y * z, b5 + c * (w2 + z * z))


@njit(inline="always", cache=True)
def normal_tangential(cn, ct, nx, ny, nz):
    """cn n n^T + ct (I - n n^T) as (xx, xy, xz, yy, yz, zz), n a unit vector: a spring or damper of
    coefficient cn along n and ct across it (contacts, sintering bonds)."""
    return (cn * nx * nx + ct * (1.0 - nx * nx), (cn - ct) * nx * ny, (cn - ct) * nx * nz,
            cn * ny * ny + ct * (1.0 - ny * ny), (cn - ct) * ny * nz, cn * nz * nz + ct * (1.0 - nz * nz))
