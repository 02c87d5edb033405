"""The cell-list pair search: every pair closer than a cutoff, in a free body or a periodic box.

``pairs_within`` (free body) and ``periodic_pairs_within`` (orthorhombic periodic box,
minimum image) share one compiled pass.  For the periodic box the cells tile the box
exactly (edge box / floor(box / cutoff) >= cutoff per axis) and the cell indices wrap;
a pair's integer cell shift S (ASE/matscipy convention, x_b - x_a + S * box = the spring
vector) is the minimum image's.  With cutoff < box / 2 every pair has one image.

Why not matscipy's ``neighbour_list("ijdS", ...)`` for the periodic box: on the paper cube
(10^3, cutoff 0.885, 6,500 nodes, one thread, best of 5-7, five runs on a shared machine) it
takes 1.1-1.5x as long as this pass and returns both directions of every pair unsorted;
reduced to the sorted i < j table that this pass writes directly (the same table) 1.1-2.0x
(``benchmarks/bench_periodic.py`` prints the comparison).  And the free and periodic networks
share one code path.
"""
import numba
import numpy as np

from ..base.checks import check_box


@numba.njit(cache=True)
def _cell_of(x_n3, i, lo, cell_3, shape, axis):
    return min(max(int((x_n3[i, axis] - lo[axis]) / cell_3[axis]), 0), shape[axis] - 1)


@numba.njit(cache=True)
def _cell_list(x_n3, lo, cell_3, shape):
    """Nodes sorted by cell: (start offsets per cell + 1, node order)."""
    n = x_n3.shape[0]
    key = np.empty(n, np.int64)
    for i in range(n):
        c0, c1, c2 = (_cell_of(x_n3, i, lo, cell_3, shape, 0), _cell_of(x_n3, i, lo, cell_3, shape, 1),
                      _cell_of(x_n3, i, lo, cell_3, shape, 2))
        key[i] = (c0 * shape[1] + c1) * shape[2] + c2
    start = np.zeros(shape[0] * shape[1] * shape[2] + 1, np.int64)
    for i in range(n):
        start[key[i] + 1] += 1
    for c in range(start.size - 1):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[key[i]]] = i
        fill[key[i]] += 1
    return start, order


@numba.njit(cache=True)
def _span(c, n, periodic):
    """The cells next to cell c (itself included) along one axis of n cells, as a range
    (start, stop) of indices to take modulo n: each distinct cell once."""
    if not periodic:
        return max(c - 1, 0), min(c + 2, n)
    if n < 3:
        return 0, n
    return c - 1, c + 2


@numba.njit(cache=True)
def _pair_pass(x_n3, cutoff, lo, cell_3, shape, start, order, box_3, periodic, offset_n, pairs_p2, d_p, shift_p3):
    """Pairs i < j closer than ``cutoff`` per node i; fills pairs_p2, d_p (and shift_p3 if
    periodic) from offset_n (sorted by (i, j)) unless they are empty.  Returns the count per node."""
    n = x_n3.shape[0]
    count = np.zeros(n, np.int64)
    c2 = cutoff * cutoff
    fill = pairs_p2.shape[0] > 0
    s = np.zeros(3)
    for i in range(n):
        a0, a1 = _span(_cell_of(x_n3, i, lo, cell_3, shape, 0), shape[0], periodic)
        b0, b1 = _span(_cell_of(x_n3, i, lo, cell_3, shape, 1), shape[1], periodic)
        c0, c1 = _span(_cell_of(x_n3, i, lo, cell_3, shape, 2), shape[2], periodic)
        m = 0
        for a in range(a0, a1):
            for b in range(b0, b1):
                for c in range(c0, c1):
                    key = ((a % shape[0]) * shape[1] + b % shape[1]) * shape[2] + c % shape[2]
                    for t in range(start[key], start[key + 1]):
                        j = order[t]
                        if j <= i:
                            continue
                        dx = x_n3[j, 0] - x_n3[i, 0]
                        dy = x_n3[j, 1] - x_n3[i, 1]
                        dz = x_n3[j, 2] - x_n3[i, 2]
                        if periodic:  # the minimum image: S = -round(d / box)
                            s[0], s[1], s[2] = -np.rint(dx / box_3[0]), -np.rint(dy / box_3[1]), -np.rint(dz / box_3[2])
                            dx, dy, dz = dx + s[0] * box_3[0], dy + s[1] * box_3[1], dz + s[2] * box_3[2]
                        r2 = dx * dx + dy * dy + dz * dz
                        if r2 < c2:
                            if fill:
                                p = offset_n[i] + m
                                pairs_p2[p, 0], pairs_p2[p, 1], d_p[p] = i, j, np.sqrt(r2)
                                if periodic:
                                    shift_p3[p, 0], shift_p3[p, 1], shift_p3[p, 2] = s[0], s[1], s[2]
                            m += 1
        count[i] = m
        if fill:  # insertion sort of node i's segment by j (the shifts ride along when periodic)
            first = offset_n[i]
            for u in range(first + 1, first + m):
                jj, dd, t = pairs_p2[u, 1], d_p[u], u
                if periodic:
                    s[0], s[1], s[2] = shift_p3[u, 0], shift_p3[u, 1], shift_p3[u, 2]
                while t > first and pairs_p2[t - 1, 1] > jj:
                    pairs_p2[t, 1], d_p[t] = pairs_p2[t - 1, 1], d_p[t - 1]
                    if periodic:
                        shift_p3[t, 0], shift_p3[t, 1], shift_p3[t, 2] = shift_p3[t - 1, 0], shift_p3[t - 1, 1], shift_p3[t - 1, 2]
                    t -= 1
                pairs_p2[t, 1], d_p[t] = jj, dd
                if periodic:
                    shift_p3[t, 0], shift_p3[t, 1], shift_p3[t, 2] = s[0], s[1], s[2]
    return count


def _two_passes(x_n3, cutoff, lo, cell_3, shape, box_3, periodic):
    """Count, then fill the final arrays: the peak memory is the output plus one integer per node and cell."""
    start, order = _cell_list(x_n3, lo, cell_3, shape)
    count_n = _pair_pass(x_n3, cutoff, lo, cell_3, shape, start, order, box_3, periodic, np.empty(0, np.int64),
                         np.empty((0, 2), np.int64), np.empty(0), np.empty((0, 3), np.int8))
    offset_n = np.concatenate([[0], np.cumsum(count_n)])
    n_pairs = offset_n[-1]
    pairs_p2, d_p = np.empty((n_pairs, 2), np.int64), np.empty(n_pairs)
    shift_p3 = np.zeros((n_pairs if periodic else 0, 3), np.int8)  # untouched when free
    _pair_pass(x_n3, cutoff, lo, cell_3, shape, start, order, box_3, periodic, offset_n, pairs_p2, d_p, shift_p3)
    return pairs_p2, d_p, shift_p3


def pairs_within(positions_n3, cutoff):
    """All pairs i < j closer than ``cutoff`` (P, 2), sorted by (i, j), and their distances (P,):
    a cell list of edge ``cutoff`` over the nodes' bounding box."""
    x_n3 = np.ascontiguousarray(positions_n3, dtype=np.float64)
    cutoff = float(cutoff)
    lo, hi = (x_n3.min(axis=0), x_n3.max(axis=0)) if len(x_n3) else (np.zeros(3), np.zeros(3))
    shape = np.maximum(np.ceil((hi - lo) / cutoff).astype(np.int64), 1)
    pairs_p2, d_p, _ = _two_passes(x_n3, cutoff, lo, np.full(3, cutoff), shape, np.ones(3), False)
    return pairs_p2, d_p


def check_periodic_cutoff(cutoff, box):
    """(cutoff, box) as a float and three lengths; ValueError unless 0 < cutoff < box / 2 along every axis."""
    cutoff, box_3 = float(cutoff), check_box(box)
    if not (np.isfinite(cutoff) and 0 < cutoff < box_3.min() / 2):
        raise ValueError(f"cutoff={cutoff!r} must be below half the periodic box {tuple(box_3.tolist())} "
                         "along every axis (so that each pair has one image)")
    return cutoff, box_3


def periodic_pairs_within(positions_n3, cutoff, box):
    """All pairs i < j closer than ``cutoff`` in the periodic box [0, box) (orthorhombic,
    minimum image): pairs (P, 2) sorted by (i, j), distances (P,) and int8 cell shifts (P, 3)
    with |x_b - x_a + S * box| = d.  Needs cutoff < box / 2 along every axis (one image per
    pair) and positions inside [0, box)."""
    x_n3 = np.ascontiguousarray(positions_n3, dtype=np.float64)
    cutoff, box_3 = check_periodic_cutoff(cutoff, box)
    outside = ~np.all((x_n3 >= 0) & (x_n3 < box_3), axis=1)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise ValueError(f"node {i} at {tuple(x_n3[i].tolist())} lies outside the periodic box [0, box); wrap it")
    shape = np.floor(box_3 / cutoff).astype(np.int64)
    return _two_passes(x_n3, cutoff, np.zeros(3), box_3 / shape, shape, box_3, True)
