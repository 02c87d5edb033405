"""The blocked (SIMD) backend of ``forces.KernelPass``: the two-pass forces of Section 3
with the square root and the division in vector registers.

The springs go in blocks of ``BLOCK``.  For each block three loops run:

1. gather: the spring vectors d_p (and with D != 0 in pass 2 the node shares
   J_a / b_a + J_b / b_b) into structure-of-arrays lanes, one short contiguous buffer
   per component (scalar loads: the node indices are data);
2. arithmetic: lengths, forces F_p = -k_p (L_p - L0_p), the energy, the collapse count
   and s_p = S_p / L_p over the contiguous lanes, with no gather and no scatter, so
   LLVM turns it into vector code (``vsqrtpd``, ``vdivpd`` on 4 or 8 lanes);
3. scatter: -s_p d_p to node a and +s_p d_p to node b.

fastmath: the arithmetic loops are compiled with the single LLVM flag ``reassoc``, which
lets the energy (and periodic virial) sums be split over the vector lanes.  It is safe
here because it changes only the order of those sums (relative differences ~1e-16, far
below the 1e-13 the tests demand); ``nnan`` / ``ninf`` are *not* set, so a NaN or infinite
position still propagates to the finiteness check, and ``arcp`` / ``afn`` are not set,
so every square root and division is the IEEE-rounded one (forces agree with the
compiled backend to rounding in the sums).  The collapse test is an integer count of
springs with L_p <= collapse L0_p (an integer sum vectorises; a float minimum would need
``nnan``): the backend returns +1.0 as the "gap" when the count is zero, -1.0 otherwise
(``KernelPass`` reads only its sign, and looks closer in numpy when it is not positive).

Spring order: the network's nodes are in spatial (slab) order and ``springs_within``
sorts the springs by (a, b), so the scatter of a block touches a few cache lines of
nearby nodes; the backend keeps that order (any order gives the same forces).

D != 0: pass 1 gathers, computes the lengths and scatters J_n (one number per node);
pass 2 gathers again with the node shares and scatters the forces.  Per-node virials
(ASE's ``stresses``, on request only) are delegated to the compiled backend.

``threaded``: the springs are cut into an even number of chunks of whole node ranges
(``colours``), wide enough that chunks two apart write disjoint nodes; the even chunks
run at once on numba's threads, then the odd ones (no atomics, no private buffers).
Tables whose springs are not ordered that way run serially.
"""
import functools

import numba
import numpy as np
from numba import types

from ..model.geometry import spring_vector
from . import compiled
from .compiled import SIGNATURE, _node_virial, scatter_pair

BLOCK = 256  # springs per block: the lanes (4 buffers of 2 kB) stay in L1
FASTMATH = {"reassoc"}  # see the module docstring
_I8 = types.Array(types.int64, 1, "C", readonly=True)
THREADED_SIGNATURE = types.UniTuple(types.float64, 3)(*SIGNATURE.args, _I8)


@numba.njit(inline="always")
def _gather(x_n3, cell_33, shift_p3, a_p, b_p, lo, m, dx, dy, dz, periodic):
    for i in range(m):
        p = lo + i
        dx[i], dy[i], dz[i] = spring_vector(x_n3, a_p[p], b_p[p], p, shift_p3, cell_33, periodic)


@numba.njit(inline="always")
def _scatter(f_n3, a_p, b_p, lo, m, s, dx, dy, dz):
    for i in range(m):
        a, b = a_p[lo + i], b_p[lo + i]
        scatter_pair(f_n3, a, b, s[i] * dx[i], s[i] * dy[i], s[i] * dz[i])


@numba.njit(inline="always")
def _lengths(k_p, L0_p, D, collapse, lo, m, dx, dy, dz, out, S_p, L_p, store, dispersive):
    """Lanes -> out (s_p = S_p / L_p for D = 0, j_p = D F_p L0_p / 2 for D != 0); returns
    (sum k_p dL_p^2, collapsed count)."""
    direct = 1.0 - abs(D)
    twice = 0.0
    short = 0
    for i in range(m):
        p = lo + i
        L = np.sqrt(dx[i] * dx[i] + dy[i] * dy[i] + dz[i] * dz[i])
        dL = L - L0_p[p]
        F = -k_p[p] * dL
        twice -= F * dL
        short += L <= collapse * L0_p[p]
        if store:
            L_p[p] = L
        if dispersive:
            out[i] = 0.5 * D * F * L0_p[p]
        else:
            if store:
                S_p[p] = direct * F
            out[i] = direct * F / max(L, 1e-300)
    return twice, short


@numba.njit(inline="always")
def _redistributed(k_p, L0_p, inv_L0_p, D, lo, m, dx, dy, dz, share, s, S_p, store):
    """Pass 2 lanes: s_p = S_p / L_p with S_p = (1-|D|) F_p + share_p / L0_p."""
    direct = 1.0 - abs(D)
    for i in range(m):
        p = lo + i
        L = np.sqrt(dx[i] * dx[i] + dy[i] * dy[i] + dz[i] * dz[i])
        S = -direct * k_p[p] * (L - L0_p[p]) + share[i] * inv_L0_p[p]
        if store:
            S_p[p] = S
        s[i] = S / max(L, 1e-300)


@numba.njit(inline="always")
def _lane_virial(lo, m, s, dx, dy, dz, virial_6):
    """virial_6 += -s_p d_p (x) d_p over the lanes (periodic cells: the spring sum)."""
    v0 = v1 = v2 = v3 = v4 = v5 = 0.0
    for i in range(m):
        gx, gy, gz = s[i] * dx[i], s[i] * dy[i], s[i] * dz[i]
        v0 -= gx * dx[i]
        v1 -= gy * dy[i]
        v2 -= gz * dz[i]
        v3 -= gy * dz[i]
        v4 -= gx * dz[i]
        v5 -= gx * dy[i]
    for c, v in enumerate((v0, v1, v2, v3, v4, v5)):
        virial_6[c] += v


@numba.njit(inline="always")
def _pass_1(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, D, collapse, lo_p, hi_p, f_n3, S_p, L_p, J_n, virial_6,
            dispersive, periodic, store):
    """Springs lo_p..hi_p block by block: D = 0 all the forces, else J_n; returns (sum F dL, collapsed)."""
    dx, dy, dz, out = np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK)
    twice, short = 0.0, 0
    for lo in range(lo_p, hi_p, BLOCK):
        m = min(BLOCK, hi_p - lo)
        _gather(x_n3, cell_33, shift_p3, a_p, b_p, lo, m, dx, dy, dz, periodic)
        t, c = _lengths(k_p, L0_p, D, collapse, lo, m, dx, dy, dz, out, S_p, L_p, store, dispersive)
        twice += t
        short += c
        if dispersive:
            for i in range(m):
                J_n[a_p[lo + i]] += out[i]
                J_n[b_p[lo + i]] += out[i]
        else:
            if periodic:
                _lane_virial(lo, m, out, dx, dy, dz, virial_6)
            _scatter(f_n3, a_p, b_p, lo, m, out, dx, dy, dz)
    return twice, short


@numba.njit(inline="always")
def _pass_2(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, share_n, lo_p, hi_p, f_n3, S_p, virial_6,
            periodic, store):
    """Springs lo_p..hi_p block by block: the forces with the node shares redistributed."""
    dx, dy, dz, share, s = np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK)
    for lo in range(lo_p, hi_p, BLOCK):
        m = min(BLOCK, hi_p - lo)
        for i in range(m):
            p = lo + i
            a, b = a_p[p], b_p[p]
            dx[i], dy[i], dz[i] = spring_vector(x_n3, a, b, p, shift_p3, cell_33, periodic)
            share[i] = share_n[a] + share_n[b]
        _redistributed(k_p, L0_p, inv_L0_p, D, lo, m, dx, dy, dz, share, s, S_p, store)
        if periodic:
            _lane_virial(lo, m, s, dx, dy, dz, virial_6)
        _scatter(f_n3, a_p, b_p, lo, m, s, dx, dy, dz)


@numba.njit(inline="always")
def _shares(J_n, inv_degree_n, kl2_sum_n, D, share_n, lo, hi):
    """share_n = J_n / b_n over nodes lo..hi; returns their dispersive energy (Eq. of ``forces``)."""
    energy = 0.0
    for n in range(lo, hi):
        share_n[n] = J_n[n] * inv_degree_n[n]
        if kl2_sum_n[n] > 0.0:
            energy += (J_n[n] / D) * J_n[n] / kl2_sum_n[n]  # J / D first: no underflow
    return energy


@numba.njit(inline="always")
def _finish(x_n3, f_n3, virial_6, energy, short, periodic):
    probe = 0.0  # NaN if any position is not finite (the free virial shows it itself)
    if periodic:
        for n in range(x_n3.shape[0]):
            probe += (x_n3[n, 0] + x_n3[n, 1] + x_n3[n, 2]) * 0.0
    else:
        _node_virial(x_n3, f_n3, virial_6)
    return energy, -1.0 if short else 1.0, energy + virial_6.sum() + probe


@numba.njit(inline="always")
def _body(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
          f_n3, S_p, L_p, J_n, virial_6, dispersive, periodic, store):
    f_n3[:] = 0.0
    J_n[:] = 0.0
    virial_6[:] = 0.0
    P = a_p.size
    twice, short = _pass_1(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, D, collapse, 0, P, f_n3, S_p, L_p, J_n,
                           virial_6, dispersive, periodic, store)
    energy = 0.5 * (1.0 - abs(D)) * twice
    if dispersive:
        share_n = np.empty_like(J_n)
        energy += _shares(J_n, inv_degree_n, kl2_sum_n, D, share_n, 0, J_n.size)
        _pass_2(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, share_n, 0, P, f_n3, S_p, virial_6,
                periodic, store)
    return _finish(x_n3, f_n3, virial_6, energy, short, periodic)


@numba.njit(inline="always")
def _threaded_body(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
                   f_n3, S_p, L_p, J_n, virial_6, bounds, dispersive, periodic, store):
    """``_body`` on numba's threads: chunk c = springs bounds[c]..bounds[c+1]; even chunks
    together, then odd ones (chunks two apart write disjoint nodes: ``colours``)."""
    f_n3[:] = 0.0
    J_n[:] = 0.0
    virial_6[:] = 0.0
    C = bounds.size - 1
    half = C // 2
    twice_c, short_c = np.zeros(C), np.zeros(C, np.int64)
    virial_c6 = np.zeros((C, 6))
    for colour in range(2):
        for h in numba.prange(half):
            c = 2 * h + colour
            twice_c[c], short_c[c] = _pass_1(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, D, collapse, bounds[c],
                                             bounds[c + 1], f_n3, S_p, L_p, J_n, virial_c6[c], dispersive,
                                             periodic, store)
    energy = 0.5 * (1.0 - abs(D)) * twice_c.sum()
    if dispersive:
        n_nodes = J_n.size
        share_n = np.empty_like(J_n)
        energy_c = np.zeros(C)
        for c in numba.prange(C):
            energy_c[c] = _shares(J_n, inv_degree_n, kl2_sum_n, D, share_n, c * n_nodes // C,
                                  (c + 1) * n_nodes // C)
        energy += energy_c.sum()
        for colour in range(2):
            for h in numba.prange(half):
                c = 2 * h + colour
                _pass_2(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, share_n, bounds[c],
                        bounds[c + 1], f_n3, S_p, virial_c6[c], periodic, store)
    for c in range(C):
        for i in range(6):
            virial_6[i] += virial_c6[c, i]
    return _finish(x_n3, f_n3, virial_6, energy, short_c.sum(), periodic)


def _entry(dispersive, periodic, store, threaded):
    if threaded:
        def blocked(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
                    f_n3, S_p, L_p, J_n, virial_6, node_virial_n6, bounds):
            return _threaded_body(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n,
                                  kl2_sum_n, collapse, f_n3, S_p, L_p, J_n, virial_6, bounds, dispersive, periodic,
                                  store)
    else:
        def blocked(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
                    f_n3, S_p, L_p, J_n, virial_6, node_virial_n6):
            return _body(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n,
                         collapse, f_n3, S_p, L_p, J_n, virial_6, dispersive, periodic, store)
    name = f"blocked_{int(dispersive)}{int(periodic)}{int(store)}{int(threaded)}"
    blocked.__name__ = blocked.__qualname__ = name  # the cache file's name
    signature = THREADED_SIGNATURE if threaded else SIGNATURE
    return numba.njit(signature, cache=True, error_model="numpy", parallel=threaded, fastmath=FASTMATH)(blocked)


@functools.cache
def blocked(dispersive, periodic=False, store=True, threaded=False):
    """The entry point for (D != 0, periodic cell, store S_p and L_p, on threads), compiled
    or loaded from the cache at its first use; arguments as ``compiled.two_pass`` (and
    the chunk bounds of ``colours`` when threaded)."""
    return _entry(bool(dispersive), bool(periodic), bool(store), bool(threaded))


MIN_CHUNK = 4096  # springs: smaller tables run serially (the threads' start costs more)


def colours(a_p, b_p, n_nodes, chunks):
    """Spring bounds of ``chunks`` (even) chunks of whole node ranges such that chunks two
    apart write disjoint nodes, or None if this table's order allows no such cut.

    Chunk c holds the springs whose smaller node lies in its node range; it writes nodes up
    to the largest node of its springs, which must lie below the next-but-one chunk's range."""
    P = a_p.size
    if chunks < 2 or chunks % 2 or P < MIN_CHUNK * chunks:
        return None
    low_p, high_p = np.minimum(a_p, b_p), np.maximum(a_p, b_p)
    if np.any(np.diff(low_p) < 0):  # not sorted by the smaller node
        return None
    cut_n = np.linspace(0, n_nodes, chunks + 1).astype(np.int64)
    bounds = np.searchsorted(low_p, cut_n).astype(np.int64)
    for c in range(chunks - 2):
        if bounds[c + 1] > bounds[c] and high_p[bounds[c]:bounds[c + 1]].max() >= cut_n[c + 2]:
            return None
    bounds.setflags(write=False)
    return bounds


def _bounds(arrays):
    """``colours`` of this table for numba's thread count, computed once per table and thread count."""
    threads = numba.get_num_threads()
    cache = arrays.__dict__.setdefault("simd_colours", {})
    if threads not in cache:
        cache[threads] = colours(arrays.a_p, arrays.b_p, arrays.n_nodes, 2 * threads)
    return cache[threads]


def evaluate(x_n3, cell_33, arrays, collapse, outputs, store=True, threaded=False):
    """The blocked backend of ``forces.KernelPass`` (arguments and results as ``compiled.evaluate``;
    the "gap" is +1 or -1)."""
    f_n3, S_p, L_p, J_n, virial_6, node_virial_n6 = outputs
    if node_virial_n6 is not None:
        return compiled.evaluate(x_n3, cell_33, arrays, collapse, outputs, store, False)
    dispersive = arrays.D != 0.0
    bounds = _bounds(arrays) if threaded and numba.get_num_threads() > 1 else None
    args = (x_n3, cell_33, arrays.shift_p3, *arrays.kernel_inputs, collapse, f_n3, S_p, L_p, J_n, virial_6,
            compiled._NO_NODES)
    if bounds is None:
        return blocked(dispersive, arrays.periodic, store)(*args)
    return blocked(dispersive, arrays.periodic, store, True)(*args, bounds)
