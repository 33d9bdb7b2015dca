"""Neighbour search of the batch field: every pair of robots closer than a cut-off, in O(N).

Cell list: robots are sorted into square cells of side ``cut / 2`` by numpy's radix sort of the
(16-bit) cell ids; a pair closer than ``cut`` is then at most two cells apart in x and in y. For a
robot in cell ``(cx, cy)`` the candidates later in the sorted order are three contiguous runs of
it: the later robots of its own row up to ``cx + 2``, and cells ``cx - 2 .. cx + 2`` of each of
the next two rows. The runs are walked one position per step, over all robots at once (numpy
over the runs still open), and the candidates are filtered on the squared distance: about 2
candidates per pair on a uniform swarm, where the pairs themselves are ~3 per robot. A grid with
far more cells than robots (a sparse swarm spread over a huge area) falls back to
``scipy.spatial.cKDTree``; up to 64 robots every pair is a candidate (at most 2016: cheaper than
any search, and a bounded cost).

The result is put in canonical ``(i, j)`` order, so it does not depend on how it was found
(grid, tree or all pairs; tested against each other and against brute force).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["candidate_pairs"]

# Cell grids larger than this (cells per robot, plus a constant) use the KD-tree instead: the
# grid's per-cell arrays would cost more than the tree. It also bounds the cell coordinates, so
# they are exact in float64 and the "at most two cells apart" argument holds to rounding.
_CELLS_PER_ROBOT = 16
_CELLS_FLOOR = 1 << 16
_ALL_PAIRS_UP_TO = 64


def candidate_pairs(x: np.ndarray, y: np.ndarray, cut: float) -> tuple[np.ndarray, np.ndarray]:
    """``(i, j)`` int64, ``i < j``, sorted by ``(i, j)``: every pair closer than ``cut``.

    A superset, to rounding, of ``{(i, j): |r_i - r_j| < cut}`` (the all-pairs path returns every
    pair): callers apply their own exact filter, with a ``cut`` slightly above their range.

    Args:
        x, y: (N,) contiguous float64 coordinates (finite), N < 2**31.
        cut: cut-off distance (> 0), same unit.
    """
    n = len(x)
    if n <= _ALL_PAIRS_UP_TO:  # already in canonical order
        i, j = np.triu_indices(n, 1)
        return i.astype(np.int64), j.astype(np.int64)
    found = _grid_candidates(x, y, cut)
    if found is None:
        tree = cKDTree(np.column_stack((x, y)), balanced_tree=False, compact_nodes=False)
        raw = tree.query_pairs(cut, output_type="ndarray")
        ia, ib = raw[:, 0].astype(np.int64), raw[:, 1].astype(np.int64)
    else:
        ia, ib = found
    # canonical order: sort the keys (min << 32 | max)
    key = np.minimum(ia, ib)
    key <<= 32
    np.maximum(ia, ib, out=ia)
    key |= ia
    key.sort()
    i = key >> 32
    key &= 0xFFFFFFFF
    return i, key


def _grid_candidates(
    x: np.ndarray, y: np.ndarray, cut: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """Unordered original indices ``(a, b)`` of the pairs with squared distance below ``cut^2``
    (each pair once), by the cell list; None when the grid would be too large."""
    n = len(x)
    inv = 2.0 / cut
    fx = x - x.min()
    fx *= inv
    np.floor(fx, out=fx)
    fy = y - y.min()
    fy *= inv
    np.floor(fy, out=fy)
    w = float(fx.max()) + 5.0  # two empty columns on either side: runs never wrap into a row
    h = float(fy.max()) + 3.0  # two empty rows on top
    if w * h > _CELLS_PER_ROBOT * n + _CELLS_FLOOR:
        return None
    ncell, w_i = int(w * h), int(w)
    fy *= w
    fy += fx
    fy += 2.0
    cid = fy.astype(np.intp)
    order = _argsort_cells(cid, ncell)
    edge = np.zeros(ncell + 1, dtype=np.intp)  # cell c holds sorted positions edge[c]:edge[c+1]
    np.cumsum(np.bincount(cid, minlength=ncell), out=edge[1:])
    sid = cid[order]
    # the runs [lo, hi) of each robot: own row (later robots, up to cx + 2), then the next rows
    lo = np.empty(3 * n, dtype=np.intp)
    hi = np.empty(3 * n, dtype=np.intp)
    lo[:n] = np.arange(1, n + 1)
    np.take(edge, sid + 3, out=hi[:n])
    for r in (1, 2):
        sid += w_i
        np.take(edge, sid - 2, out=lo[r * n:(r + 1) * n])
        np.take(edge, sid + 3, out=hi[r * n:(r + 1) * n])
    xs = x[order]
    ys = y[order]
    cut2 = cut * cut
    run = np.flatnonzero(lo < hi)
    own = run % n
    b = lo[run]
    hi = hi[run]
    found_a, found_b = [], []
    while b.size:  # one step along every open run
        dx = xs[own]
        dx -= xs[b]
        dy = ys[own]
        dy -= ys[b]
        dx *= dx
        dy *= dy
        dx += dy
        k = np.flatnonzero(dx < cut2)
        found_a.append(own[k])
        found_b.append(b[k])
        b += 1
        k = np.flatnonzero(b < hi)
        own, b, hi = own[k], b[k], hi[k]
    return order[np.concatenate(found_a)], order[np.concatenate(found_b)]


def _argsort_cells(cid: np.ndarray, ncell: int) -> np.ndarray:
    """Argsort of cell ids in ``[0, ncell)``: numpy's radix sort of 16-bit keys, in two stable
    passes above 2**16 cells (several times faster than a comparison sort of int64). The order
    within a cell does not matter to the search."""
    if ncell <= 1 << 16:
        return np.argsort(cid.astype(np.uint16), kind="stable")
    low = np.argsort((cid & 0xFFFF).astype(np.uint16), kind="stable")
    return low[np.argsort((cid[low] >> 16).astype(np.uint16), kind="stable")]
