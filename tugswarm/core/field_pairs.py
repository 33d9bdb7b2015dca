"""Neighbour search of the batch field: every pair of robots closer than a cut-off, in O(N).

:func:`neighbour_pairs` is the public face (re-exported by :mod:`tugswarm.core.field_batch`);
:func:`candidate_pairs` and :func:`pairs_in_range` are its two halves, which
:class:`~tugswarm.core.field_batch.BatchField` calls separately (a Verlet list is candidates at a
wider cut-off, filtered to the range at every step), and :class:`Scratch` their shared workspace.

Cell list: robots are sorted into square cells of side ``cut / 2`` by numpy's radix sort of the
(16-bit) cell ids; a pair closer than ``cut`` is then at most two cells apart in x and in y. For a
robot in cell ``(cx, cy)`` the candidates later in the sorted order are three contiguous runs of
it: the later robots of its own row up to ``cx + 2``, and cells ``cx - 2 .. cx + 2`` of each of
the next two rows. The runs are walked one position per step, over all robots at once (numpy
over the runs still open), and the candidates are filtered on the squared distance: about 2
candidates per pair on a uniform swarm, where the pairs themselves are ~3 per robot. A grid with
far more cells than robots (a sparse swarm spread over a huge area) falls back to
``scipy.spatial.cKDTree``, which is also faster for small swarms (below 600 robots).

The result is put in canonical ``(i, j)`` order, so it does not depend on how it was found
(grid, tree or all pairs; tested against each other and against brute force).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tugswarm.core.field_params import FieldParams

__all__ = [
    "QUERY_SLACK",
    "Pairs",
    "Scratch",
    "candidate_pairs",
    "check_positions",
    "neighbour_pairs",
    "pairs_in_range",
    "xy_columns",
]

# Searches use a cut-off slightly wider than the range and the exact filter is our own arithmetic,
# so the pair set is exactly {clearance < ds} as in the one-robot path.
QUERY_SLACK = 1e-9

# Cell grids larger than this (cells per robot, plus a constant) use the KD-tree instead: the
# grid's per-cell arrays would cost more than the tree. It also bounds the cell coordinates, so
# they are exact in float64 and the "at most two cells apart" argument holds to rounding.
_CELLS_PER_ROBOT = 16
_CELLS_FLOOR = 1 << 16
# Below this many robots the KD-tree is faster than the grid (fewer numpy calls; measured on the
# benchmark's swarms: tree 0.06 ms vs grid 0.24 ms at N = 20, equal near N = 600).
_TREE_BELOW = 600

Pairs = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def check_positions(positions: Any) -> np.ndarray:
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"positions: must have shape (N, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("positions: must be finite (found NaN or inf)")
    return p


def xy_columns(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])


class Scratch:
    """Scratch arrays by name. ``keep=True`` (a :class:`BatchField`'s): kept from call to call and
    handed out as views of the requested length, with 25 % headroom when they grow. Otherwise
    (one-shot calls) plain new arrays, freed as soon as the caller drops them."""

    __slots__ = ("_arrays",)

    def __init__(self, keep: bool = False) -> None:
        self._arrays: dict[str, np.ndarray] | None = {} if keep else None

    @property
    def keeps(self) -> bool:
        return self._arrays is not None

    def __call__(self, name: str, size: int, dtype: Any = np.float64) -> np.ndarray:
        if self._arrays is None:
            return np.empty(size, dtype)
        a = self._arrays.get(name)
        if a is None or len(a) < size:
            a = np.empty(size + size // 4, dtype)
            self._arrays[name] = a
        return a[:size]


def pairs_in_range(
    x: np.ndarray, y: np.ndarray, i: np.ndarray, j: np.ndarray, p: FieldParams,
    work: Scratch | None = None,
) -> Pairs:
    """The candidate pairs whose clearance ``|r_i - r_j| - 2 rho`` is below ``ds``, with
    ``dx, dy = r_i - r_j`` and ``dist``; order kept. With ``work`` the results are its arrays."""
    m = len(i)
    w = Scratch() if work is None else work
    # .take(out=..., mode="clip") everywhere: the indices are valid, and numpy buffers ``out`` in
    # the default mode ("raise"), ~10 us per call on small arrays
    dx, dy, dist = w("cand.dx", m), w("cand.dy", m), w("cand.dist", m)
    x.take(i, out=dx, mode="clip")
    x.take(j, out=dist, mode="clip")
    dx -= dist
    y.take(i, out=dy, mode="clip")
    y.take(j, out=dist, mode="clip")
    dy -= dist
    np.multiply(dx, dx, out=dist)
    tmp = w("cand.tmp", m)
    np.multiply(dy, dy, out=tmp)
    dist += tmp
    np.sqrt(dist, out=dist)
    np.subtract(dist, 2.0 * p.robot_radius, out=tmp)
    if tmp.max(initial=-np.inf) < p.ds:  # all in range (a fresh search at the range itself)
        return i, j, dx, dy, dist
    keep = w("cand.keep", m, np.bool_)
    np.less(tmp, p.ds, out=keep)
    k = np.flatnonzero(keep)
    mk = len(k)
    out = (w("pair.i", mk, np.int64), w("pair.j", mk, np.int64), w("pair.dx", mk),
           w("pair.dy", mk), w("pair.dist", mk))
    for src, dst in zip((i, j, dx, dy, dist), out):
        src.take(k, out=dst, mode="clip")
    return out


def neighbour_pairs(positions: Any, params: FieldParams) -> Pairs:
    """Pairs of robots within range of each other's field, in canonical order.

    Returns:
        ``(i, j, dx, dy, dist)``: int64 arrays ``i < j`` sorted by ``(i, j)``, with
        ``dx, dy = r_i - r_j`` and ``dist = |r_i - r_j|``, for every pair whose clearance
        ``dist - 2 rho`` is below ``ds`` (i.e. centre distance below ``params.neighbour_range``).

    Raises:
        ValueError: naming ``positions`` if not a finite (N, 2) array.
    """
    x, y = xy_columns(check_positions(positions))
    i, j = candidate_pairs(x, y, params.neighbour_range * (1.0 + QUERY_SLACK))
    return pairs_in_range(x, y, i, j, params)


def candidate_pairs(
    x: np.ndarray, y: np.ndarray, cut: float, groups: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(i, j)`` int64, ``i < j``, sorted by ``(i, j)``: every pair closer than ``cut``.

    A superset, to rounding, of ``{(i, j): |r_i - r_j| < cut}`` (the all-pairs path returns every
    pair): callers apply their own exact filter, with a ``cut`` slightly above their range.

    Args:
        x, y: (N,) contiguous float64 coordinates (finite), N < 2**31.
        cut: cut-off distance (> 0), same unit.
        groups: optional (N,) labels ``0 .. G-1`` (int64): only pairs within a group are returned
            (independent trials flattened into one array). The grid puts each group in its own
            band of columns; distances are always computed from ``x, y`` themselves.
    """
    n = len(x)
    if n < 2:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    found = None if n < _TREE_BELOW else _grid_candidates(x, y, cut, groups)
    if found is None:
        # imported here: scipy.spatial is ~9 MB resident, and a tug daemon never searches pairs (its core
        # evaluates one robot)
        from scipy.spatial import cKDTree

        sx = x if groups is None else x + groups * (float(np.ptp(x)) + 4.0 * cut + 1.0)
        tree = cKDTree(np.column_stack((sx, y)), balanced_tree=False, compact_nodes=False)
        raw = tree.query_pairs(cut, output_type="ndarray")  # rows (i, j) with i < j
        if groups is not None:
            raw = raw[groups[raw[:, 0]] == groups[raw[:, 1]]]
        key = raw[:, 0].astype(np.int64)
        key <<= 32
        key |= raw[:, 1]
    else:
        ia, ib = found
        key = np.minimum(ia, ib)
        key <<= 32
        np.maximum(ia, ib, out=ia)
        key |= ia
    # canonical order: sort the keys (i << 32 | j)
    key.sort()
    i = key >> 32
    key &= 0xFFFFFFFF
    return i, key


def _grid_candidates(
    x: np.ndarray, y: np.ndarray, cut: float, groups: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Unordered original indices ``(a, b)`` of the pairs with squared distance below ``cut^2``
    (each pair once, within a group if ``groups``), by the cell list; None when the grid would
    be too large."""
    n = len(x)
    inv = 2.0 / cut
    fx = x - x.min()
    fx *= inv
    np.floor(fx, out=fx)
    if groups is not None:  # group g in columns g (W + 2) + [0, W): runs reach 2 columns only
        fx += groups * (float(fx.max()) + 3.0)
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
    edge.take(sid + 3, out=hi[:n], mode="clip")
    for r in (1, 2):
        sid += w_i
        edge.take(sid - 2, out=lo[r * n:(r + 1) * n], mode="clip")
        edge.take(sid + 3, out=hi[r * n:(r + 1) * n], mode="clip")
    xs = x[order]
    ys = y[order]
    cut2 = cut * cut
    run = np.flatnonzero(lo < hi)
    own = run % n
    b = lo[run]
    hi = hi[run]
    found_a, found_b = [run[:0]], [run[:0]]  # (none, if no run is open)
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
