"""Pieces of the MPI path that run in one process (no mpi4py needed)."""
import numpy as np
import pytest

from sphles import load_config
from sphles.backends.distributed import neighbour_cells
from sphles.cases import make_initial_state, particle_count
from sphles.io.gather import gather_chunks, id_rows
from sphles.parallel import Serial, global_median


@pytest.mark.parametrize("case", [
    ["case.name=taylor_green", "case.jitter=0.3"],
    ["case.name=uniform", "case.jitter=0.5"],
    ["case.name=taylor_green_2d", "case.jitter=0.2", "case.dimension=3"],
    ["case.name=sound_wave", "case.jitter=0.1"],
    # planar
    ["case.name=taylor_green_2d", "case.jitter=0.2"],
    ["case.name=double_shear_layer", "case.jitter=0.2"],
    ["case.name=uniform", "case.jitter=0.5", "case.dimension=2"],
    ["case.name=sound_wave", "case.jitter=0.1", "case.dimension=2"],
])
def test_a_share_of_the_lattice_is_those_rows_of_the_whole_state(case):
    cfg = load_config(None, ["case.n=8"] + case)
    whole = make_initial_state(cfg)
    assert particle_count(cfg) == whole.n
    for a, b in ((0, 5), (37, min(200, whole.n)), (whole.n - 3, whole.n)):
        part = make_initial_state(cfg, (a, b))
        for k in ("x", "v", "m", "ids"):
            assert np.array_equal(getattr(part, k), getattr(whole, k)[a:b]), (k, a, b)


def test_neighbour_cells_cover_the_reach_with_periodic_wrap():
    ncell = (7, 4, 6)
    cells = np.array([0, 7 * 4 * 6 - 1, 3 * 24 + 2 * 6 + 5])
    near = neighbour_cells(cells, ncell, 2)
    for c, row in zip(cells, near):
        c0, c1, c2 = c // 24, (c // 6) % 4, c % 6
        got = {(q // 24, (q // 6) % 4, q % 6) for q in row}
        want = {((c0 + a) % 7, b, (c2 + e) % 6) for a in range(-2, 3) for b in range(4)
                for e in range(-2, 3)}       # 4 cells < 2*2+1 along y: all of them
        assert got == want


def test_global_median_and_id_rows_in_one_process():
    rng = np.random.default_rng(1)
    a = rng.random(101)
    assert global_median(Serial(), a) == np.median(a)
    ids = np.array([5, 3, 9, 0])
    rows, n = id_rows(Serial(), ids)
    assert n == 4 and list(rows) == [2, 1, 3, 0]
    rows, n = id_rows(Serial(), np.array([2, 0, 1]))
    assert list(rows) == [2, 0, 1]


def test_chunked_gather_writes_every_row_once_in_order():
    rng = np.random.default_rng(2)
    n = 1000
    rows = rng.permutation(n)
    data = {"a": rng.random((n, 3)), "b": np.arange(n)}
    out = {"a": np.full((n, 3), np.nan), "b": np.full(n, -1)}
    seen = []

    def write(a, b, block):
        seen.append((a, b))
        for k in block:
            out[k][a:b] = block[k]

    gather_chunks(Serial(), rows, data, n, write, chunk=64)
    assert seen[0] == (0, 64) and seen[-1] == (960, 1000) and len(seen) == 16
    inv = np.argsort(rows)
    assert np.array_equal(out["a"], data["a"][inv]) and np.array_equal(out["b"], inv)
