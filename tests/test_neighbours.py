"""Grid neighbour search equals brute force."""

import numpy as np
import pytest

from snowsim.physics.neighbours_grid import NeighbourGrid, permute_rows


def brute_pairs(x, h):
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    i, j = np.nonzero(d2 < h * h)
    return set(zip(i.tolist(), j.tolist(), strict=True))


@pytest.mark.parametrize("cells_per_h", [1, 2])
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_neighbour_list_equals_brute_force(seed, dtype, cells_per_h):
    rng = np.random.default_rng(seed)
    n, h = 1500, 0.05
    lo, hi = np.zeros(3), np.array([0.4, 0.3, 0.25])
    x = rng.uniform(lo - 0.05, hi + 0.05, size=(n, 3)).astype(dtype)  # some outside the grid box
    x[:50] = x[50]  # coincident points
    grid = NeighbourGrid(lo, hi, h, n, dtype, cells_per_h)
    perm = grid.sort(x)
    assert sorted(perm.tolist()) == list(range(n))  # a permutation
    xs = np.ascontiguousarray(x[perm])
    cells = grid.cell_of[perm]
    assert np.all(np.diff(cells) >= 0)  # cell order
    # stable: equal cells keep input order
    same = np.diff(cells) == 0
    assert np.all(np.diff(perm)[same] > 0)
    ns, nb = grid.build(xs)
    got = {(i, int(j)) for i in range(n) for j in nb[ns[i]:ns[i + 1]]}
    assert got == brute_pairs(xs.astype(np.float64), h) or got == brute_pairs(xs, dtype(h))
    assert grid.stride > 51  # the 51 coincident points overflowed the first 48 slots: the rescan ran
    # moved counts the particles that change slot; sorted input is the identity, and CellSort skips it
    assert grid.moved == int((perm != np.arange(n)).sum()) > 0
    assert np.array_equal(grid.sort(xs), np.arange(n)) and grid.moved == 0


def test_a_particle_with_exactly_stride_neighbours_keeps_them_all():
    """A particle with exactly as many neighbours as the scan has slots (48, self included), and
    candidates beyond h scanned after its last neighbour: the scan writes every candidate to the next
    free slot, so the last slot ends up holding one of those; a count equal to the stride must
    rescan (it did not: the 48th neighbour was replaced by a particle beyond h)."""
    h = 0.05
    centre = np.array([0.2, 0.2, 0.2])  # on a cell corner (cells of h/2): the scan reaches z < 0.275
    rng = np.random.default_rng(3)
    d = rng.normal(size=(47, 3))
    inside = centre + 0.45 * h * d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.2, 1.0, (47, 1))
    # beyond h of every inside point and of each other, in the last z-row of cells the scan visits
    outside = np.array([[a, b, 0.274] for a in (0.16, 0.2, 0.27) for b in (0.16, 0.2, 0.27)])
    x = np.concatenate([[centre], inside, outside])
    grid = NeighbourGrid(np.zeros(3), np.full(3, 0.4), h, len(x), np.float64)
    xs = np.ascontiguousarray(x[grid.sort(x)])
    i = int(np.argmin(np.linalg.norm(xs - centre, axis=1)))
    ns, nb = grid.build(xs)
    assert ns[i + 1] - ns[i] == 48
    got = set(nb[ns[i]:ns[i + 1]].tolist())
    want = set(np.nonzero(((xs - xs[i]) ** 2).sum(1) < h * h)[0].tolist())
    assert len(want) == 48 and got == want


def test_cell_start_brackets_each_cell():
    rng = np.random.default_rng(5)
    x = rng.uniform(0, 1, size=(400, 3))
    grid = NeighbourGrid([0, 0, 0], [1, 1, 1], 0.2, 400, np.float64)
    perm = grid.sort(x)
    cells = grid.cell_of[perm]
    for c in range(int(np.prod(grid.dims))):
        a, b = grid.cell_start[c], grid.cell_start[c + 1]
        assert np.all(cells[a:b] == c)
    assert grid.cell_start[-1] == 400


@pytest.mark.parametrize("dtype, shape", [(np.float32, (37, 3)), (np.float32, (37,)), (np.int8, (37,)),
                                          (np.int32, (37,)), (np.int64, (37,)), (np.float64, (37, 3))])
def test_permute_rows_moves_whole_rows_of_every_dtype(dtype, shape):
    """permute_rows copies rows as raw words or bytes: every dtype and rank must come out as a[perm]."""
    rng = np.random.default_rng(3)
    a = (rng.standard_normal(shape) * 1e3).astype(dtype)
    if dtype == np.int64:
        a = a * (1 << 40) + 7  # values whose high 32-bit word matters
    perm = rng.permutation(shape[0])
    out = np.zeros_like(a)
    permute_rows(a, perm, out)
    np.testing.assert_array_equal(out, a[perm])


def test_permute_rows_refuses_a_strided_array():
    """The raw-word copy works on C-contiguous rows; a strided view must be refused, not silently copied."""
    a = np.zeros((10, 6), np.float32)
    with pytest.raises(ValueError, match="C-contiguous"):
        permute_rows(a, np.arange(10), np.zeros((10, 6), np.float32)[:, ::2])
    with pytest.raises(ValueError, match="C-contiguous"):
        permute_rows(a[:, ::2], np.arange(10), np.zeros((10, 3), np.float32))
