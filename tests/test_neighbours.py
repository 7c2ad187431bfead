"""The neighbour list (neighbours.py) against all pairs by brute force: every j with r_ij <
max(R_i, R_j) under the minimum image, none else, on boxes whose cell grids wrap, do not
wrap (fewer than 2 reach + 1 cells) and are not cubic; rows for a prefix of the particles
(the others candidates only, as ghost copies are); the padded and the exact-row layouts."""
import numpy as np
import pytest

from sphles import neighbours as nb


def brute_force(x, R, box, rows):
    d = x[None, :, :] - x[:rows, None, :]
    d -= box * np.round(d / box)
    r2 = np.sum(d * d, axis=2)
    h = np.maximum(R[:rows, None], R[None, :])
    inside = r2 < h * h
    inside[np.arange(rows), np.arange(rows)] = False
    return [set(np.nonzero(row)[0]) for row in inside]


@pytest.mark.parametrize("box, n, rmean", [
    ((1.0, 1.0, 1.0), 1500, 0.12),        # 16 cells of R/2 per side: wraps
    ((1.0, 0.7, 1.3), 1200, 0.15),        # not cubic
    ((1.0, 1.0, 1.0), 400, 0.4),          # 2 cells per side: the whole grid, no wrap
    ((1.0, 1.0, 0.45), 600, 0.2),         # one dimension short of 2 reach + 1 cells
])
@pytest.mark.parametrize("capacity", [0, 8, 400])
def test_list_is_every_pair_within_the_larger_radius(box, n, rmean, capacity):
    rng = np.random.default_rng(7)
    box = np.array(box)
    x = rng.random((n, 3)) * box
    R = rmean * (0.6 + 0.8 * rng.random(n))
    R = np.minimum(R, 0.49 * box.min())
    rows = n - n // 5
    ids = rng.permutation(n)
    nl = nb.neighbour_list(x, R, box, capacity, ids=ids, rows=rows)
    want = brute_force(x, R, box, rows)
    assert len(nl.start) == rows
    for i in range(rows):
        got = nl.nbr[nl.start[i]:nl.end[i]]
        assert len(got) == len(set(got.tolist())), "a neighbour twice"
        assert set(got.tolist()) == want[i], i
