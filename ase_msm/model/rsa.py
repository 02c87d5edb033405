"""Random sequential addition (RSA) in a free or periodic box: the paper's rejection rule and
the RSA time swept in cell order.

The paper's rule (``random_points`` with ``max_rejections``) stops after a run of
consecutive rejections; the density it reaches depends on the box (a run of 10^4 is
likelier in a big box, so a big box stops earlier: 6.86 nodes per unit volume at 10^3,
6.26 at 60^3).  The other rule is the RSA time: ``attempts`` candidates per sphere
volume (pi / 6) min_dist^3, drawn as a Poisson process.  Every region of every box sees
the same candidate stream, so its local state (bulk density, the denser layer at the
walls) does not depend on the size of the box.

Candidates of the RSA time come in sweeps: each sweep is a slice of RSA time drawn row by
row of the cell grid (rows along z, in x-then-y order), so consecutive candidates test
neighbouring cells (cache-local, time linear in the volume).  Every sweep adds at most
~5 % of the nodes, so candidates of one sweep rarely exclude each other and the sweep
order does not show in the structure.

Both rules keep a grid that stores the coordinates of the node in each cell (edge at most
min_dist / sqrt(3), so a cell holds at most one).  In a periodic box (``pbc=True``) the
cells tile the box exactly (edge box / ceil(box sqrt(3) / min_dist) per axis), the cell
indices wrap and distances are minimum-image ones; points lie in [0, box).  A free box
draws the same candidates and decisions as before the periodic option existed.
"""
import numba
import numpy as np

from ..base.checks import check_box, plain

# RSA time that gives the paper cube (box 10^3, min_dist 0.46) the node count of the paper's rule
# (10^4 consecutive rejections): seeds 1-8 give 6,932 +- 74 nodes under that rule, 6,934 +- 37 here
PAPER_ATTEMPTS = 40.0
GROWTH = 0.05  # at most this fraction of new nodes per sweep


def _grid(box, min_dist, periodic):
    """Cell edges (3,) and counts (3,) of the RSA grid: edge min_dist / sqrt(3) over [0, box]
    when free; the largest edge <= that which tiles the box when periodic."""
    cell = min_dist / np.sqrt(3.0)
    shape = np.maximum(np.ceil(box / cell).astype(np.int64), 1)
    return (box / shape if periodic else np.full(3, cell)), shape


@numba.njit(cache=True)
def _conflict(cells, i, j, k, x, y, z, d2min, reach, most, skip, box_3, periodic):
    """A node closer than min_dist in the cells within min(``reach`` (3,), ``most``) of (i, j, k),
    except those within ``skip``; wrapped, with minimum-image distances, when ``periodic``."""
    n0, n1, n2 = cells.shape[0], cells.shape[1], cells.shape[2]
    r0, r1, r2 = min(reach[0], most), min(reach[1], most), min(reach[2], most)
    if periodic:
        a0, a1, b0, b1, c0, c1 = i - r0, i + r0 + 1, j - r1, j + r1 + 1, k - r2, k + r2 + 1
    else:
        a0, a1 = max(i - r0, 0), min(i + r0 + 1, n0)
        b0, b1 = max(j - r1, 0), min(j + r1 + 1, n1)
        c0, c1 = max(k - r2, 0), min(k + r2 + 1, n2)
    for a in range(a0, a1):
        for b in range(b0, b1):
            for c in range(c0, c1):
                if abs(a - i) <= skip and abs(b - j) <= skip and abs(c - k) <= skip:
                    continue
                ia, ib, ic = a % n0, b % n1, c % n2
                dx = cells[ia, ib, ic, 0] - x
                if periodic:
                    dx -= box_3[0] * np.rint(dx / box_3[0])
                if dx * dx < d2min:  # false for NaN: an empty cell
                    dy = cells[ia, ib, ic, 1] - y
                    dz = cells[ia, ib, ic, 2] - z
                    if periodic:
                        dy -= box_3[1] * np.rint(dy / box_3[1])
                        dz -= box_3[2] * np.rint(dz / box_3[2])
                    if dx * dx + dy * dy + dz * dz < d2min:
                        return True
    return False


@numba.njit(cache=True)
def _is_free(cells, i, j, k, x, y, z, d2min, reach, box_3, periodic):
    """Cell (i, j, k) is empty and no node lies within min_dist of (x, y, z) (NaN = empty cell):
    the 3^3 nearest cells first (where most conflicts are), then the rest within ``reach``."""
    if cells[i, j, k, 0] == cells[i, j, k, 0]:
        return False
    return not (_conflict(cells, i, j, k, x, y, z, d2min, reach, 1, -1, box_3, periodic)
                or _conflict(cells, i, j, k, x, y, z, d2min, reach, reach.max(), 1, box_3, periodic))


@numba.njit(cache=True)
def _sequential_addition(box, cell_3, shape, reach, min_dist, max_rejections, max_nodes, seed, periodic):
    """Uniform candidates over the whole box until ``max_rejections`` in a row are rejected;
    points in the order they were added."""
    np.random.seed(seed)
    cells = np.full((shape[0], shape[1], shape[2], 3), np.nan)
    points = np.empty((max_nodes, 3))
    n, rejected, d2min = 0, 0, min_dist * min_dist
    while rejected < max_rejections and n < max_nodes:
        x = np.random.random() * box[0]
        y = np.random.random() * box[1]
        z = np.random.random() * box[2]
        if periodic and (x >= box[0] or y >= box[1] or z >= box[2]):
            continue  # rounded up onto the far face, which is the near one
        ci = min(int(x / cell_3[0]), shape[0] - 1)
        cj = min(int(y / cell_3[1]), shape[1] - 1)
        ck = min(int(z / cell_3[2]), shape[2] - 1)
        if _is_free(cells, ci, cj, ck, x, y, z, d2min, reach, box, periodic):
            points[n, 0], points[n, 1], points[n, 2] = x, y, z
            cells[ci, cj, ck, 0], cells[ci, cj, ck, 1], cells[ci, cj, ck, 2] = x, y, z
            n += 1
            rejected = 0
        else:
            rejected += 1
    return points[:n].copy()


@numba.njit(cache=True)
def _swept_addition(box, cell_3, shape, reach, min_dist, attempts, seed, growth, periodic):
    """Fill ``cells`` (NaN = empty) with a Poisson stream of ``attempts`` candidates per sphere
    volume (pi / 6) min_dist^3; returns (cells, nodes)."""
    np.random.seed(seed)
    s0, s1, s2 = shape[0], shape[1], shape[2]
    cells = np.full((s0, s1, s2, 3), np.nan)
    d2min = min_dist * min_dist
    sphere = np.pi / 6.0 * min_dist**3
    row_volume = cell_3[0] * cell_3[1] * box[2]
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
                    x = (i + np.random.random()) * cell_3[0]
                    y = (j + np.random.random()) * cell_3[1]
                    z = np.random.random() * box[2]
                    if x >= box[0] or y >= box[1] or (periodic and z >= box[2]):
                        continue
                    tried += 1
                    k = min(int(z / cell_3[2]), s2 - 1)
                    if not _is_free(cells, i, j, k, x, y, z, d2min, reach, box, periodic):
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


def _check_periodic_box(box, min_dist):
    if np.any(box <= 2 * min_dist):
        raise ValueError(f"periodic box {tuple(box.tolist())} must exceed 2 * min_dist = {2 * min_dist} "
                         "along every axis (minimum-image distances)")


def swept_points(box, min_dist, attempts, seed=0, pbc=False):
    """Random sequential addition in ``box`` for an RSA time of ``attempts``.

    ``attempts`` candidates per sphere volume (pi / 6) min_dist^3, drawn as a Poisson
    process (so every part of every box sees the same stream); points no closer than
    ``min_dist`` (minimum image when ``pbc``), returned in cell order.  Same seed, same points.
    """
    box, min_dist = check_box(box), _check_min_dist(min_dist)
    attempts = float(attempts)
    if not (np.isfinite(attempts) and 0 < attempts <= 1e5):
        raise ValueError(f"attempts={plain(attempts)} must be a number in (0, 1e5]")
    if pbc:
        _check_periodic_box(box, min_dist)
    cell_3, shape = _grid(box, min_dist, pbc)
    reach = np.ceil(min_dist / cell_3).astype(np.int64)
    cells, n = _swept_addition(box, cell_3, shape, reach, min_dist, attempts, int(seed) % (2**32), GROWTH, bool(pbc))
    return _occupied(cells, n)


def _check_min_dist(min_dist):
    min_dist = float(min_dist)
    if not (np.isfinite(min_dist) and min_dist > 0):
        raise ValueError(f"min_dist={plain(min_dist)} must be a finite positive number")
    return min_dist


def random_points(box, min_dist, seed=0, max_rejections=10_000, attempts=None, pbc=False):
    """Random sequential addition in the box, no two points closer than ``min_dist``.

    Candidates are drawn uniformly over the whole box one at a time (no moving window,
    so no density seams); filling stops after ``max_rejections`` consecutive rejected
    candidates.  The default 10^4 gives the paper's ~6,900 nodes in the 10^3 cube with
    min_dist 0.46; larger values approach saturation (~7,800).  A run of 10^4 rejections
    comes sooner in a bigger box, so the density falls as the box grows.  ``attempts``
    instead stops after that many candidates per sphere volume (pi / 6) min_dist^3 (the
    RSA time), the same everywhere in any box, so every box gets the same material;
    ``rsa.PAPER_ATTEMPTS`` = 40 matches the paper cube's mean node count.  Candidates
    are then swept in cell order (``swept_points``; ``max_rejections`` is unused).
    ``pbc=True``: the box is periodic (minimum-image distances, points in [0, box)).
    """
    box, min_dist = check_box(box), _check_min_dist(min_dist)
    if attempts is not None:
        return swept_points(box, min_dist, attempts, seed, pbc)
    if int(max_rejections) < 1:
        raise ValueError(f"max_rejections={plain(max_rejections)} must be >= 1")
    if pbc:
        _check_periodic_box(box, min_dist)
    # no more points than spheres of radius min_dist/2 fit in the grown box (packing bound)
    cap = np.prod(box + min_dist) / (np.pi / 6 * min_dist**3) * 0.75 + 8
    if cap > 5e7:
        raise ValueError(f"box {tuple(box)} with min_dist={min_dist} would hold ~{cap:.3g} nodes; too many")
    cell_3, shape = _grid(box, min_dist, pbc)
    reach = np.ceil(min_dist / cell_3).astype(np.int64)
    return _sequential_addition(box, cell_3, shape, reach, min_dist, int(max_rejections), int(cap),
                                int(seed) % (2**32), bool(pbc))
