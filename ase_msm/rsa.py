"""Random sequential addition stopped at a fixed RSA time, swept in cell order; the cell-list pair search.

The paper's rule (``network.random_points`` with ``max_rejections``) stops after a run of
consecutive rejections; the density it reaches depends on the box (a run of 10^4 is
likelier in a big box, so a big box stops earlier: 6.86 nodes per unit volume at 10^3,
6.26 at 60^3).  Here the rule is the RSA time: ``attempts`` candidates per sphere
volume (pi / 6) min_dist^3, drawn as a Poisson process.  Every region of every box sees
the same candidate stream, so its local state (bulk density, the denser layer at the
walls) does not depend on the size of the box.

Candidates come in sweeps: each sweep is a slice of RSA time drawn row by row of the
cell grid (rows along z, in x-then-y order), so consecutive candidates test
neighbouring cells (cache-local, time linear in the volume).  Every sweep adds at
most ~5 % of the nodes, so candidates of one sweep rarely exclude each other and the
sweep order does not show in the structure.  The grid stores the coordinates of the
node in each cell (a cell of edge min_dist / sqrt(3) holds at most one).
"""
import numba
import numpy as np

# RSA time that gives the paper cube (box 10^3, min_dist 0.46) the node count of the paper's rule
# (10^4 consecutive rejections): seeds 1-8 give 6,932 +- 74 nodes under that rule, 6,934 +- 37 here
PAPER_ATTEMPTS = 40.0
GROWTH = 0.05  # at most this fraction of new nodes per sweep


@numba.njit(cache=True)
def _conflict(cells, i, j, k, x, y, z, d2min, reach, skip):
    """A node closer than min_dist in the cells within ``reach`` of (i, j, k), except those within ``skip``."""
    for a in range(max(i - reach, 0), min(i + reach + 1, cells.shape[0])):
        for b in range(max(j - reach, 0), min(j + reach + 1, cells.shape[1])):
            for c in range(max(k - reach, 0), min(k + reach + 1, cells.shape[2])):
                if abs(a - i) <= skip and abs(b - j) <= skip and abs(c - k) <= skip:
                    continue
                dx = cells[a, b, c, 0] - x
                if dx * dx < d2min:  # false for NaN: an empty cell
                    dy = cells[a, b, c, 1] - y
                    dz = cells[a, b, c, 2] - z
                    if dx * dx + dy * dy + dz * dz < d2min:
                        return True
    return False


@numba.njit(cache=True)
def _is_free(cells, i, j, k, x, y, z, d2min):
    """No node within min_dist of (x, y, z) in cell (i, j, k) (cells of edge min_dist / sqrt(3), NaN = empty):
    the 3^3 nearest cells first (where most conflicts are), then the rest of the 5^3."""
    return not (_conflict(cells, i, j, k, x, y, z, d2min, 1, -1) or _conflict(cells, i, j, k, x, y, z, d2min, 2, 1))


@numba.njit(cache=True)
def _swept_addition(box, min_dist, attempts, seed, growth):
    """Fill ``cells`` (NaN = empty) with a Poisson stream of ``attempts`` candidates per sphere
    volume (pi / 6) min_dist^3; returns (cells, nodes)."""
    np.random.seed(seed)
    cell = min_dist / np.sqrt(3.0)
    s0, s1, s2 = int(np.ceil(box[0] / cell)), int(np.ceil(box[1] / cell)), int(np.ceil(box[2] / cell))
    cells = np.full((s0, s1, s2, 3), np.nan)
    d2min = min_dist * min_dist
    sphere = np.pi / 6.0 * min_dist**3
    row_volume = cell * cell * box[2]
    n, rate, t = 0, 1.0, 0.0
    while t < attempts:
        # a slice dt of RSA time, sized so that it adds about growth * n nodes
        dt = min((growth * n + 64.0) / rate * sphere / (box[0] * box[1] * box[2]), attempts - t)
        t += dt
        per_row = dt / sphere * row_volume
        before, tried = n, 0
        for i in range(s0):
            for j in range(s1):
                for _ in range(np.random.poisson(per_row)):
                    x = (i + np.random.random()) * cell
                    y = (j + np.random.random()) * cell
                    z = np.random.random() * box[2]
                    if x >= box[0] or y >= box[1]:
                        continue
                    tried += 1
                    k = min(int(z / cell), s2 - 1)
                    if cells[i, j, k, 0] == cells[i, j, k, 0] or not _is_free(cells, i, j, k, x, y, z, d2min):
                        continue
                    cells[i, j, k, 0], cells[i, j, k, 1], cells[i, j, k, 2] = x, y, z
                    n += 1
        rate = max(n - before, 0.5) / max(tried, 1)
    return cells, n


@numba.njit(cache=True)
def _occupied(cells, n):
    out = np.empty((n, 3))
    m = 0
    for i in range(cells.shape[0]):
        for j in range(cells.shape[1]):
            for k in range(cells.shape[2]):
                if cells[i, j, k, 0] == cells[i, j, k, 0]:
                    out[m, 0], out[m, 1], out[m, 2] = cells[i, j, k, 0], cells[i, j, k, 1], cells[i, j, k, 2]
                    m += 1
    return out


def swept_points(box, min_dist, attempts, seed=0):
    """Random sequential addition in ``box`` (checked) for an RSA time of ``attempts``.

    ``attempts`` candidates per sphere volume (pi / 6) min_dist^3, drawn as a Poisson
    process (so every part of every box sees the same stream); points no closer than
    ``min_dist``, returned in cell order.  Same seed, same points.
    """
    attempts = float(attempts)
    if not (np.isfinite(attempts) and 0 < attempts <= 1e5):
        raise ValueError(f"attempts={attempts!r} must be a number in (0, 1e5]")
    cells, n = _swept_addition(box, min_dist, attempts, int(seed) % (2**32), GROWTH)
    return _occupied(cells, n)


@numba.njit(cache=True)
def _cell_of(x_n3, i, lo, cell, shape, axis):
    return min(max(int((x_n3[i, axis] - lo[axis]) / cell), 0), shape[axis] - 1)


@numba.njit(cache=True)
def _cell_list(x_n3, lo, cell, shape):
    """Nodes sorted by cell: (start offsets per cell + 1, node order)."""
    n = x_n3.shape[0]
    key = np.empty(n, np.int64)
    for i in range(n):
        c0, c1, c2 = (_cell_of(x_n3, i, lo, cell, shape, 0), _cell_of(x_n3, i, lo, cell, shape, 1),
                      _cell_of(x_n3, i, lo, cell, shape, 2))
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
def _pair_pass(x_n3, cutoff, lo, shape, start, order, offset_n, pairs_p2, d_p):
    """Pairs i < j closer than ``cutoff`` per node i; fills pairs_p2 and d_p from offset_n
    (sorted by (i, j)) unless they are empty.  Returns the count per node."""
    n = x_n3.shape[0]
    count = np.zeros(n, np.int64)
    c2 = cutoff * cutoff
    for i in range(n):
        ci, cj, ck = (_cell_of(x_n3, i, lo, cutoff, shape, 0), _cell_of(x_n3, i, lo, cutoff, shape, 1),
                      _cell_of(x_n3, i, lo, cutoff, shape, 2))
        m = 0
        for a in range(max(ci - 1, 0), min(ci + 2, shape[0])):
            for b in range(max(cj - 1, 0), min(cj + 2, shape[1])):
                for c in range(max(ck - 1, 0), min(ck + 2, shape[2])):
                    key = (a * shape[1] + b) * shape[2] + c
                    for s in range(start[key], start[key + 1]):
                        j = order[s]
                        if j <= i:
                            continue
                        dx = x_n3[j, 0] - x_n3[i, 0]
                        dy = x_n3[j, 1] - x_n3[i, 1]
                        dz = x_n3[j, 2] - x_n3[i, 2]
                        r2 = dx * dx + dy * dy + dz * dz
                        if r2 < c2:
                            if pairs_p2.shape[0]:
                                p = offset_n[i] + m
                                pairs_p2[p, 0], pairs_p2[p, 1], d_p[p] = i, j, np.sqrt(r2)
                            m += 1
        count[i] = m
        if pairs_p2.shape[0]:  # insertion sort of node i's segment by j
            first = offset_n[i]
            for s in range(first + 1, first + m):
                jj, dd, t = pairs_p2[s, 1], d_p[s], s
                while t > first and pairs_p2[t - 1, 1] > jj:
                    pairs_p2[t, 1], d_p[t] = pairs_p2[t - 1, 1], d_p[t - 1]
                    t -= 1
                pairs_p2[t, 1], d_p[t] = jj, dd
    return count


def pairs_within(positions_n3, cutoff):
    """All pairs i < j closer than ``cutoff`` (P, 2), sorted by (i, j), and their distances (P,).

    A cell list of edge ``cutoff``; two passes (count, fill) write straight into the
    final arrays, so the peak memory is the output plus one integer per node and cell.
    """
    x_n3 = np.ascontiguousarray(positions_n3, dtype=np.float64)
    cutoff = float(cutoff)
    lo, hi = (x_n3.min(axis=0), x_n3.max(axis=0)) if len(x_n3) else (np.zeros(3), np.zeros(3))
    shape = np.maximum(np.ceil((hi - lo) / cutoff).astype(np.int64), 1)
    start, order = _cell_list(x_n3, lo, cutoff, shape)
    count_n = _pair_pass(x_n3, cutoff, lo, shape, start, order, np.empty(0, np.int64),
                         np.empty((0, 2), np.int64), np.empty(0))
    offset_n = np.concatenate([[0], np.cumsum(count_n)])
    pairs_p2, d_p = np.empty((offset_n[-1], 2), np.int64), np.empty(offset_n[-1])
    _pair_pass(x_n3, cutoff, lo, shape, start, order, offset_n, pairs_p2, d_p)
    return pairs_p2, d_p
