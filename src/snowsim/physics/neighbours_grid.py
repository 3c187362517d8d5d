"""Uniform-grid neighbour search with a parallel counting sort.

The grid has cell size ``h / cells_per_h`` (h the support radius; default
h / 2, so a particle's neighbours lie in the 5 x 5 x 5 cells around it: 42 %
fewer candidate distances than 3 x 3 x 3 cells of size h, 1.13x faster scan
on stomp measured, h / 3 was 1.6x slower) over the domain box; a
particle outside the box is clamped into the nearest boundary cell, which keeps
the search exact (it only makes that cell fuller).  Each step:

1. ``assign_cells``: linear cell index of every particle;
2. ``counting_sort``: a stable, chunk-parallel counting sort giving the
   permutation into cell order and ``cell_start`` (particles of cell c are
   ``cell_start[c] : cell_start[c+1]`` once permuted);
3. the caller permutes every per-particle array into that order (memory then
   follows the grid, which is what makes the neighbour loops fast);
4. ``scan_neighbours`` (one pass): every j with ``|x_i - x_j| < h``, self
   included, found in the cells around i, written to particle i's own block
   of ``stride`` slots (no race; a particle with more neighbours than slots is
   counted, the stride grown and the scan repeated: rare, the stride only grows);
   for each (dy, dz) row the x-cells are contiguous in memory, so one range;
5. ``compact_neighbours``: the blocks packed into a CSR list
   (``nbr_start[i] : nbr_start[i+1]`` indexes ``nbr``), the form every pair
   loop reads.  One scan and a copy cost less than a counting scan and a
   filling scan (both compute every distance).
"""

import numpy as np
from numba import get_num_threads, njit, prange


@njit(inline="always", cache=True)
def _cell_axis(xa, lo, inv_cell, n):
    c = int(np.floor((xa - lo) * inv_cell))
    if c < 0:
        return 0
    if c >= n:
        return n - 1
    return c


@njit(cache=True)
def assign_cells(x, lo, inv_cell, dims, cell_of):
    """cell_of[i] = linear index (z-major) of the cell holding particle i."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    for i in range(x.shape[0]):
        cx = _cell_axis(x[i, 0], lo[0], inv_cell, nx)
        cy = _cell_axis(x[i, 1], lo[1], inv_cell, ny)
        cz = _cell_axis(x[i, 2], lo[2], inv_cell, nz)
        cell_of[i] = (cz * ny + cy) * nx + cx


@njit(parallel=True, cache=True)
def counting_sort(cell_of, counts, cell_start, perm):
    """Stable counting sort of particles by cell, parallel over particle chunks.

    counts: scratch, shape (nchunks, ncells) int64; cell_start: out, (ncells+1,);
    perm: out, (n,): perm[k] = old index of the particle that goes to slot k.  Returns how many
    particles change slot (0: perm is the identity, the particles are in cell order already).
    """
    n = cell_of.shape[0]
    nchunks, ncells = counts.shape
    size = (n + nchunks - 1) // nchunks
    for c in prange(nchunks):
        row = counts[c]
        row[:] = 0
        for i in range(c * size, min(n, (c + 1) * size)):
            row[cell_of[i]] += 1
    # exclusive prefix over (cell, chunk): chunk c's particles of cell k start at counts[c, k]
    total = 0
    for k in range(ncells):
        cell_start[k] = total
        for c in range(nchunks):
            cnt = counts[c, k]
            counts[c, k] = total
            total += cnt
    cell_start[ncells] = total
    moved = 0
    for c in prange(nchunks):
        row = counts[c]
        for i in range(c * size, min(n, (c + 1) * size)):
            k = cell_of[i]
            moved += 1 if row[k] != i else 0
            perm[row[k]] = i
            row[k] += 1
    return moved


@njit(parallel=True, cache=True)
def _permute_words(src, perm, dst):
    """dst[k, c] = src[perm[k], c] for 2-D arrays of one word type (explicit loops: a row
    assignment ``dst[k] = src[perm[k]]`` compiled 8x slower, 3 s per signature)."""
    for k in prange(perm.shape[0]):
        p = perm[k]
        for c in range(src.shape[1]):
            dst[k, c] = src[p, c]


def permute_rows(src, perm, dst):
    """dst[k] = src[perm[k]] for a 1-D or 2-D C-contiguous array (rows permuted).

    Every row is copied as raw 4-byte words (float32, int32, int64 rows) or bytes (int8
    rows), so two compiled signatures serve every per-particle array (cold JIT: 5 dtype /
    rank signatures took 5.6 s to compile, these two 0.7 s).
    """
    if not (src.flags.c_contiguous and dst.flags.c_contiguous):  # a reshaped view of one would be a copy
        raise ValueError("permute_rows needs C-contiguous arrays (per-particle state arrays are)")
    n = src.shape[0]
    if n == 0:
        return
    word = np.uint32 if (src.dtype.itemsize * (src.size // n)) % 4 == 0 else np.uint8
    _permute_words(src.reshape(n, -1).view(word), perm, dst.reshape(n, -1).view(word))


@njit(inline="always", cache=True)
def _row_range(cell_start, base, cx, nx, reach):
    x0 = cx - reach if cx >= reach else 0
    x1 = cx + reach if cx + reach < nx else nx - 1
    return cell_start[base + x0], cell_start[base + x1 + 1]


@njit(parallel=True, cache=True)
def scan_neighbours(x, cell_start, lo, inv_cell, dims, reach, h2, stride, nbr_count, slots):
    """Find every j (self included) with |x_i - x_j|^2 < h2 in the (2 reach + 1)^3 cells around i.

    nbr_count[i] = how many; the first ``stride - 1`` of them are sure to be in
    slots[i * stride : (i + 1) * stride] (a count of stride or more means: grow and rescan).

    Branch-free: every candidate is written to the next free slot and the slot
    is kept (k += 1) only if it is within h.  About a third of the candidates
    of the 5 x 5 x 5 cells are, so a test-and-write branch mispredicts often;
    this ran 1.11-1.32x faster on the stomp scene (docs/performance.md).
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    last = stride - 1  # from the stride on the last slot is overwritten: a count >= stride forces a rescan
    for i in prange(x.shape[0]):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        cx = _cell_axis(xi, lo[0], inv_cell, nx)
        cy = _cell_axis(yi, lo[1], inv_cell, ny)
        cz = _cell_axis(zi, lo[2], inv_cell, nz)
        base_i = i * stride
        k = 0
        for z in range(max(cz - reach, 0), min(cz + reach + 1, nz)):
            for y in range(max(cy - reach, 0), min(cy + reach + 1, ny)):
                a, b = _row_range(cell_start, (z * ny + y) * nx, cx, nx, reach)
                for j in range(a, b):
                    dx = xi - x[j, 0]
                    dy = yi - x[j, 1]
                    dz = zi - x[j, 2]
                    slots[base_i + min(k, last)] = j
                    k += 1 if dx * dx + dy * dy + dz * dz < h2 else 0
        nbr_count[i] = k


@njit(parallel=True, cache=True)
def compact_neighbours(slots, stride, nbr_start, nbr):
    """nbr[nbr_start[i] + t] = slots[i * stride + t] for t < nbr_start[i+1] - nbr_start[i]."""
    for i in prange(nbr_start.shape[0] - 1):
        a = nbr_start[i]
        base_i = i * stride
        for t in range(nbr_start[i + 1] - a):
            nbr[a + t] = slots[base_i + t]


@njit(cache=True)
def exclusive_scan(count, start):
    """start[0] = 0, start[i+1] = start[i] + count[i]; returns (total, largest count)."""
    total = 0
    largest = 0
    start[0] = 0
    for i in range(count.shape[0]):
        c = count[i]
        total += c
        largest = max(largest, c)
        start[i + 1] = total
    return total, largest


class NeighbourGrid:
    """Buffers of the grid search, allocated once and reused every step.

    lo: lower corner of the grid [m], shape (3,); cell size h / cells_per_h [m];
    dims: cells per axis, shape (3,) int64.
    """

    def __init__(self, lo, hi, h, n, dtype, cells_per_h=2):
        self.lo = np.asarray(lo, dtype=dtype)
        self.h = float(h)
        self.reach = int(cells_per_h)  # cells searched on each side of a particle's own
        cell = self.h / self.reach
        self.inv_cell = dtype(1.0 / cell)
        ext = np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)
        self.dims = np.maximum(1, np.ceil(ext / cell).astype(np.int64))
        ncells = int(np.prod(self.dims))
        self.nchunks = max(1, get_num_threads())
        self.counts = np.zeros((self.nchunks, ncells), dtype=np.int64)
        self.cell_start = np.zeros(ncells + 1, dtype=np.int64)
        self.cell_of = np.zeros(n, dtype=np.int64)
        self.perm = np.zeros(n, dtype=np.int64)
        self.moved = n  # particles the last sort moved
        self.nbr_count = np.zeros(n, dtype=np.int64)
        self.nbr_start = np.zeros(n + 1, dtype=np.int64)
        self.stride = 48  # slots per particle in the scan; grows when a particle has more neighbours
        self.slots = np.zeros(max(self.stride * n, 1), dtype=np.int32)
        self.nbr = np.zeros(max(40 * n, 1), dtype=np.int32)
        self.h2 = dtype(h * h)

    def sort(self, x):
        """Compute the permutation into cell order (``self.perm``) for positions x and return it;
        ``self.moved`` is how many particles it moves (0: the identity, nothing to permute)."""
        assign_cells(x, self.lo, self.inv_cell, self.dims, self.cell_of)
        self.moved = counting_sort(self.cell_of, self.counts, self.cell_start, self.perm)
        return self.perm

    def build(self, x):
        """Neighbour list of x, which must already be in cell order (after ``sort``)."""
        args = (x, self.cell_start, self.lo, self.inv_cell, self.dims, self.reach, self.h2)
        scan_neighbours(*args, self.stride, self.nbr_count, self.slots)
        total, largest = exclusive_scan(self.nbr_count, self.nbr_start)
        # a crowded particle: more slots for everyone, scan again.  At a count of exactly `stride` the
        # last slot may hold a later candidate beyond h (the scan writes every candidate to the next
        # free slot, the last one over and over), so that count is a rescan too
        if largest >= self.stride:
            self.stride = int(largest * 1.25) + 8
            self.slots = np.zeros(self.stride * x.shape[0], dtype=np.int32)
            scan_neighbours(*args, self.stride, self.nbr_count, self.slots)
        if total > self.nbr.shape[0]:
            self.nbr = np.zeros(int(total * 1.25) + 16, dtype=np.int32)
        compact_neighbours(self.slots, self.stride, self.nbr_start, self.nbr)
        return self.nbr_start, self.nbr
