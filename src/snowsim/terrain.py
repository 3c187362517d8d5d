"""Height fields: snow filling a box region below a surface z = z_s(x, y).

The surface is given as a fraction f(x, y) in [0, 1] of the region's height,

    z_s(x, y) = min_z + f(x, y) (max_z - min_z),

either from a file (``height_map``) or, when none is given, from seeded value
noise:  f = 1 - roughness * n(x, y), with n in [0, 1] a sum of three octaves of
smoothly interpolated random lattice values (feature size ``wavelength``).

File conventions (``height_map``):

* ``.npy``: a 2-D float array ``a[ix, iy]`` of fractions in [0, 1]; its first
  axis runs along x from min_x to max_x, its second along y.
* ``.png`` / ``.jpg`` / ``.tif`` ... (needs imageio, the ``render`` extra): a grey
  image seen from above, columns along x, the top row at max_y; the grey value
  divided by the type's maximum (255 for 8 bit, 65535 for 16 bit) is f.  Colour
  images are converted to their mean channel.

The map is sampled bilinearly at each lattice column's (x, y).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")
HEIGHT_MAP_SUFFIXES = (".npy",) + IMAGE_SUFFIXES


class HeightMapError(ValueError):
    """A height-map file is missing, unreadable or holds values outside [0, 1]."""


def value_noise(x: np.ndarray, y: np.ndarray, wavelength: float, seed: int, octaves: int = 3) -> np.ndarray:
    """Smooth fractal value noise in [0, 1] at the points (x, y) [m].

    Octave k has lattice spacing wavelength / 2^k and weight 1/2^k; lattice
    values are uniform random numbers from ``numpy.random.default_rng(seed)``,
    blended with the smoothstep 3t^2 - 2t^3.  The sum is rescaled to span
    [0, 1] over the given points (a constant field gives 0).
    """
    rng = np.random.default_rng(seed)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.size == 0:
        return np.zeros_like(x)
    x0, y0 = x.min(), y.min()
    total = np.zeros_like(x)
    for k in range(octaves):
        lam = wavelength / 2**k
        u = (x - x0) / lam
        v = (y - y0) / lam
        nx, ny = int(np.floor(u.max())) + 2, int(np.floor(v.max())) + 2
        grid = rng.random((nx, ny))
        iu, iv = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        tu, tv = u - iu, v - iv
        su, sv = tu * tu * (3 - 2 * tu), tv * tv * (3 - 2 * tv)
        g00, g10 = grid[iu, iv], grid[iu + 1, iv]
        g01, g11 = grid[iu, iv + 1], grid[iu + 1, iv + 1]
        total += ((g00 * (1 - su) + g10 * su) * (1 - sv) + (g01 * (1 - su) + g11 * su) * sv) / 2**k
    lo, hi = total.min(), total.max()
    return (total - lo) / (hi - lo) if hi > lo else np.zeros_like(total)


def load_height_map(path: Path) -> np.ndarray:
    """The fractions f[ix, iy] in [0, 1] of a height-map file (see the module doc)."""
    path = Path(path)
    if not path.is_file():
        raise HeightMapError(f"height map not found: {path}")
    suffix = path.suffix.lower()
    if suffix not in HEIGHT_MAP_SUFFIXES:
        raise HeightMapError(f"unsupported height-map type '{path.suffix}' ({path}); "
                             f"allowed: {', '.join(HEIGHT_MAP_SUFFIXES)}")
    return _load_cached(str(path), path.stat().st_mtime_ns)


@functools.lru_cache(maxsize=8)
def _load_cached(path: str, mtime_ns: int) -> np.ndarray:
    if path.lower().endswith(".npy"):
        try:
            a = np.load(path, allow_pickle=False)
        except Exception as e:
            raise HeightMapError(f"cannot read {path} as a NumPy array ({type(e).__name__}: {e})") from None
        if a.ndim != 2 or not np.issubdtype(a.dtype, np.number):
            raise HeightMapError(f"{path}: must hold a 2-D numeric array, got shape {a.shape} of {a.dtype}")
        a = a.astype(np.float64)
    else:
        try:
            import imageio.v3 as iio
        except ImportError:
            raise HeightMapError(f"{path}: reading images needs imageio (pip install 'snowsim[render]'), "
                                 "or give the height map as a .npy array") from None
        try:
            img = np.asarray(iio.imread(path))
        except Exception as e:
            raise HeightMapError(f"cannot read {path} as an image ({type(e).__name__}: {e})") from None
        scale = float(np.iinfo(img.dtype).max) if np.issubdtype(img.dtype, np.integer) else 1.0
        if img.ndim == 3:
            img = img[..., :3].mean(-1) if img.shape[-1] >= 3 else img[..., 0]
        if img.ndim != 2:
            raise HeightMapError(f"{path}: not a 2-D image (shape {img.shape})")
        a = (img.astype(np.float64) / scale)[::-1, :].T  # rows (top = max y) -> a[ix, iy]
    if a.shape[0] < 2 or a.shape[1] < 2:
        raise HeightMapError(f"{path}: needs at least 2 x 2 values, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise HeightMapError(f"{path}: holds non-finite values")
    if a.min() < 0 or a.max() > 1:
        raise HeightMapError(f"{path}: values must be fractions of the region height in [0, 1], "
                             f"got {a.min():g} .. {a.max():g}")
    a.setflags(write=False)
    return a


def sample_bilinear(a: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of a[ix, iy] at fractional positions u, v in [0, 1] of its extent."""
    nx, ny = a.shape
    fu = np.clip(u, 0, 1) * (nx - 1)
    fv = np.clip(v, 0, 1) * (ny - 1)
    i = np.minimum(np.floor(fu).astype(np.int64), nx - 2)
    j = np.minimum(np.floor(fv).astype(np.int64), ny - 2)
    tu, tv = fu - i, fv - j
    return ((a[i, j] * (1 - tu) + a[i + 1, j] * tu) * (1 - tv)
            + (a[i, j + 1] * (1 - tu) + a[i + 1, j + 1] * tu) * tv)


def surface_fraction(region: dict, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """f(x, y) in [0, 1] of a height-field region at the points (x, y) [m]."""
    lo, hi = region["min"], region["max"]
    if region.get("height_map"):
        from .meshes import resolve_data_path

        a = load_height_map(resolve_data_path(region["height_map"], None))  # absolute, or snowsim:NAME
        return sample_bilinear(a, (x - lo[0]) / (hi[0] - lo[0]), (y - lo[1]) / (hi[1] - lo[1]))
    return 1.0 - region["roughness"] * value_noise(x, y, region["wavelength"], region["seed"])


def below_surface(region: dict, pts: np.ndarray) -> np.ndarray:
    """Mask of the lattice points (n, 3) [m] at or below the region's surface."""
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    lo, hi = region["min"], region["max"]
    zs = lo[2] + surface_fraction(region, pts[:, 0], pts[:, 1]) * (hi[2] - lo[2])
    return pts[:, 2] <= zs + 1e-9
