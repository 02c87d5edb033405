"""The compiled two-pass force loops of Section 3 (``forces`` has the physics and the wrappers).

Pass 1 over the springs gives lengths, the direct forces and the energy (D = 0: all of
the forces); with D != 0 it accumulates J_n and pass 2 redistributes it.  The virial
comes in the same call.  In a free body it is W = -sum_n x_n (x) f_n over the nodes,
which equals the spring sum -sum_p S_p L_p u_p (x) u_p for pairwise central forces, at
the cost of N instead of P terms; in a periodic cell (where x_n (x) f_n depends on the
image) it is the spring sum.  The per-node variant gives each spring's virial half to
each of its nodes (ASE's ``stresses``) and sums those.  Spring vectors come from
``geometry.spring_vector`` (free, or with the springs' cell shifts).

No test inside the loops: the call returns the smallest L_p - collapse L0_p, and a NaN
or infinite position makes the energy or the virial non-finite (a NaN position at an
isolated node too: x (x) f = NaN * 0).  The caller looks closer only when one of these
says so, and raises.

Sixteen entry points ``two_pass(dispersive, per_node, periodic, store)``, so that no
flag is tested inside the loops (``store``: write S_p and L_p too); each is compiled once (at its first use) for the explicit
``SIGNATURE``.  Its read-only input types accept writable arrays too, so read-only
spring tables and writable positions share one compiled version.  ``two_pass_threaded()``
runs the same on numba's threads (contiguous spring chunks with private force buffers);
it is compiled at its first use, is not the default and has no periodic variant
(docs/performance.md).  ``evaluate`` fills a ``forces.KernelPass``: the compiled backend.
"""
import functools

import numba
import numpy as np
from numba import types

from ..model.geometry import spring_vector

_F1 = types.Array(types.float64, 1, "C", readonly=True)
_F2 = types.Array(types.float64, 2, "C", readonly=True)
_I1 = types.Array(types.int32, 1, "C", readonly=True)
_W1 = types.Array(types.float64, 1, "C")
_W2 = types.Array(types.float64, 2, "C")
_S2 = types.Array(types.int8, 2, "C", readonly=True)
SIGNATURE = types.UniTuple(types.float64, 3)(
    _F2, _F2, _S2, _I1, _I1, _F1, _F1, _F1, types.float64, _F1, _F1, types.float64,  # inputs
    _W2, _W1, _W1, _W1, _W1, _W2)  # outputs: f_n3, S_p, L_p, J_n, virial_6, node_virial_n6


@numba.njit(inline="always")
def _pass_1(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, D, collapse, lo, hi, f_n3, S_p, L_p, J_n, virial_6,
            node_virial_n6, dispersive, per_node, periodic, store):
    """Springs lo..hi: lengths, the direct forces (D = 0) or J_n; returns (2 E_direct / (1-|D|), gap)."""
    direct = 1.0 - abs(D)
    twice_energy = 0.0
    gap = np.inf
    for p in range(lo, hi):
        a, b = a_p[p], b_p[p]
        dx, dy, dz = spring_vector(x_n3, a, b, p, shift_p3, cell_33, periodic)
        L = np.sqrt(dx * dx + dy * dy + dz * dz)
        gap = min(gap, L - collapse * L0_p[p])
        if store:
            L_p[p] = L
        dL = L - L0_p[p]
        F = -k_p[p] * dL
        twice_energy -= F * dL
        if dispersive:
            j = 0.5 * D * F * L0_p[p]
            J_n[a] += j
            J_n[b] += j
        else:
            if store:
                S_p[p] = direct * F
            _add_spring(f_n3, node_virial_n6, virial_6, a, b, direct * F / max(L, 1e-300), dx, dy, dz, per_node,
                        periodic)
    return twice_energy, gap


@numba.njit(inline="always")
def _pass_2(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, share_n, lo, hi, f_n3, S_p, virial_6,
            node_virial_n6, per_node, periodic, store):
    """Springs lo..hi: redistribute share_n = J_n / b_n over the node's springs."""
    direct = 1.0 - abs(D)
    for p in range(lo, hi):
        a, b = a_p[p], b_p[p]
        dx, dy, dz = spring_vector(x_n3, a, b, p, shift_p3, cell_33, periodic)
        L = np.sqrt(dx * dx + dy * dy + dz * dz)  # again: cheaper than storing and reading L_p
        S = -direct * k_p[p] * (L - L0_p[p]) + (share_n[a] + share_n[b]) * inv_L0_p[p]
        if store:
            S_p[p] = S
        _add_spring(f_n3, node_virial_n6, virial_6, a, b, S / max(L, 1e-300), dx, dy, dz, per_node, periodic)


@numba.njit(inline="always")
def _node_energy(J_n, inv_degree_n, kl2_sum_n, D, share_n, n):
    """Node n's dispersive energy J_n^2 / (D b_n <k L0^2>_n); sets share_n[n] = J_n / b_n."""
    share_n[n] = J_n[n] * inv_degree_n[n]
    return (J_n[n] / D) * J_n[n] / kl2_sum_n[n] if kl2_sum_n[n] > 0.0 else 0.0  # J / D first: no underflow


@numba.njit(inline="always")
def _body(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
          f_n3, S_p, L_p, J_n, virial_6, node_virial_n6, dispersive, per_node, periodic, store):
    f_n3[:] = 0.0
    J_n[:] = 0.0
    virial_6[:] = 0.0
    node_virial_n6[:] = 0.0
    P = a_p.size
    twice_energy, gap = _pass_1(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, D, collapse, 0, P, f_n3, S_p, L_p,
                                J_n, virial_6, node_virial_n6, dispersive, per_node, periodic, store)
    energy = 0.5 * (1.0 - abs(D)) * twice_energy
    if dispersive:
        share_n = np.empty_like(J_n)
        for n in range(J_n.size):
            energy += _node_energy(J_n, inv_degree_n, kl2_sum_n, D, share_n, n)
        _pass_2(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, share_n, 0, P, f_n3, S_p, virial_6,
                node_virial_n6, per_node, periodic, store)
    probe = 0.0  # NaN if any position is not finite (the node virial shows it in the free variant)
    if per_node or periodic:
        for n in range(x_n3.shape[0]):
            probe += (x_n3[n, 0] + x_n3[n, 1] + x_n3[n, 2]) * 0.0
    if per_node:
        for n in range(node_virial_n6.shape[0]):  # each spring's whole virial went to both nodes: halve
            for c in range(6):
                node_virial_n6[n, c] *= 0.5
                virial_6[c] += node_virial_n6[n, c]
    elif not periodic:  # periodic: _add_spring summed the springs' virials
        _node_virial(x_n3, f_n3, virial_6)
    return energy, gap, energy + virial_6.sum() + probe


CHUNKS = 4  # spring chunks of the threaded kernel, each with its own force buffer (>= the threads used)


@numba.njit(inline="always")
def _threaded_body(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
                   f_n3, S_p, L_p, J_n, virial_6, dispersive):
    """``_body`` on numba's threads: contiguous spring chunks, one private force (and J)
    buffer per chunk, summed over the chunks node by node (no write conflicts)."""
    T = CHUNKS
    P, n_nodes = a_p.size, x_n3.shape[0]
    bounds = np.linspace(0, P, T + 1).astype(np.int64)
    f_t = np.zeros((T, n_nodes, 3))
    J_t = np.zeros((T, n_nodes) if dispersive else (T, 0))
    twice_t, gap_t = np.empty(T), np.empty(T)
    unused_6, unused_n6 = np.empty(6), np.empty((0, 6))
    for t in numba.prange(T):
        twice_t[t], gap_t[t] = _pass_1(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, D, collapse, bounds[t],
                                       bounds[t + 1], f_t[t], S_p, L_p, J_t[t], unused_6, unused_n6, dispersive,
                                       False, False, True)
    energy = 0.5 * (1.0 - abs(D)) * twice_t.sum()
    if dispersive:
        share_n = np.empty(n_nodes)
        node_energy = 0.0
        for n in numba.prange(n_nodes):
            J_n[n] = J_t[:, n].sum()
            node_energy += _node_energy(J_n, inv_degree_n, kl2_sum_n, D, share_n, n)
        energy += node_energy
        for t in numba.prange(T):
            _pass_2(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, share_n, bounds[t], bounds[t + 1],
                    f_t[t], S_p, unused_6, unused_n6, False, False, True)
    else:
        J_n[:] = 0.0
    for n in numba.prange(n_nodes):
        for c in range(3):
            f_n3[n, c] = f_t[:, n, c].sum()
    _node_virial(x_n3, f_n3, virial_6)
    return energy, gap_t.min(), energy + virial_6.sum()


@numba.njit(inline="always")
def scatter_pair(out_n3, a, b, g0, g1, g2):
    """out_n3[a] -= g, out_n3[b] += g: a spring's pair of opposite forces."""
    out_n3[a, 0] -= g0
    out_n3[a, 1] -= g1
    out_n3[a, 2] -= g2
    out_n3[b, 0] += g0
    out_n3[b, 1] += g1
    out_n3[b, 2] += g2


@numba.njit(inline="always")
def _add_spring(f_n3, node_virial_n6, virial_6, a, b, s, dx, dy, dz, per_node, periodic):
    """Forces -s d at a, +s d at b (s = S / L, d the spring vector); with ``per_node`` the
    spring's virial to each node (``_body`` halves them), else if ``periodic`` to the total."""
    gx, gy, gz = s * dx, s * dy, s * dz
    scatter_pair(f_n3, a, b, gx, gy, gz)
    if per_node or periodic:
        w0, w1, w2 = -gx * dx, -gy * dy, -gz * dz
        w3, w4, w5 = -gy * dz, -gx * dz, -gx * dy
    if periodic and not per_node:
        virial_6[0] += w0
        virial_6[1] += w1
        virial_6[2] += w2
        virial_6[3] += w3
        virial_6[4] += w4
        virial_6[5] += w5
    if per_node:
        for n in (a, b):
            node_virial_n6[n, 0] += w0
            node_virial_n6[n, 1] += w1
            node_virial_n6[n, 2] += w2
            node_virial_n6[n, 3] += w3
            node_virial_n6[n, 4] += w4
            node_virial_n6[n, 5] += w5


@numba.njit(inline="always")
def _node_virial(x_n3, f_n3, virial_6):
    """virial_6 = -sum_n (x_n - x_0) (x) f_n, Voigt order; x_0 (node 0) keeps the terms small."""
    if x_n3.shape[0] == 0:
        return
    o0, o1, o2 = x_n3[0, 0], x_n3[0, 1], x_n3[0, 2]
    v0 = v1 = v2 = v3 = v4 = v5 = 0.0
    for n in range(x_n3.shape[0]):
        r0, r1, r2 = x_n3[n, 0] - o0, x_n3[n, 1] - o1, x_n3[n, 2] - o2
        f0, f1, f2 = f_n3[n, 0], f_n3[n, 1], f_n3[n, 2]
        v0 -= r0 * f0
        v1 -= r1 * f1
        v2 -= r2 * f2
        v3 -= 0.5 * (r1 * f2 + r2 * f1)
        v4 -= 0.5 * (r0 * f2 + r2 * f0)
        v5 -= 0.5 * (r0 * f1 + r1 * f0)
    virial_6[0], virial_6[1], virial_6[2], virial_6[3], virial_6[4], virial_6[5] = v0, v1, v2, v3, v4, v5


def _entry(dispersive, per_node, periodic, store):
    """The compiled entry point for one (dispersive, per_node, periodic, store): the flags are constants in it."""
    def two_pass(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
                 f_n3, S_p, L_p, J_n, virial_6, node_virial_n6):
        return _body(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
                     f_n3, S_p, L_p, J_n, virial_6, node_virial_n6, dispersive, per_node, periodic, store)
    name = f"two_pass_{int(dispersive)}{int(per_node)}{int(periodic)}{int(store)}"
    two_pass.__name__ = two_pass.__qualname__ = name  # the cache file's name
    return numba.njit(SIGNATURE, cache=True, error_model="numpy")(two_pass)


@functools.cache
def two_pass(dispersive, per_node, periodic=False, store=True):
    """The entry point for (D != 0, per-node virials, periodic cell, store S_p and L_p),
    compiled or loaded from the cache at its first use: two_pass(...)(x_n3, cell_33,
    shift_p3, ..., node_virial_n6) -> (energy, min_p L_p - collapse L0_p, a finiteness
    check).  Without ``store`` the loops leave S_p and L_p unwritten (less memory traffic:
    about 1.5x faster for D = 0 at 1.4M springs)."""
    return _entry(bool(dispersive), bool(per_node), bool(periodic), bool(store))


def _two_pass_threaded(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n,
                       collapse, f_n3, S_p, L_p, J_n, virial_6, node_virial_n6):
    """``two_pass`` on numba's threads, D = 0 or not, free bodies only (node_virial_n6 is unread)."""
    if D == 0.0:
        return _threaded_body(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n,
                              collapse, f_n3, S_p, L_p, J_n, virial_6, False)
    return _threaded_body(x_n3, cell_33, shift_p3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n,
                          collapse, f_n3, S_p, L_p, J_n, virial_6, True)


@functools.cache
def two_pass_threaded():
    """The threaded kernel, compiled (or loaded from the cache) at its first use, not at import:
    parallel code takes about a minute to compile here."""
    return numba.njit(SIGNATURE, cache=True, error_model="numpy", parallel=True)(_two_pass_threaded)


_NO_NODES = np.empty((0, 6))


def evaluate(x_n3, cell_33, arrays, collapse, outputs, store=True, threaded=False):
    """The compiled backend of ``forces.KernelPass``: fills ``outputs`` (f_n3, S_p, L_p, J_n,
    virial_6, node_virial_n6 or None; S_p and L_p only with ``store``), returns (energy,
    min_p L_p - collapse L0_p, a finiteness check)."""
    f_n3, S_p, L_p, J_n, virial_6, node_virial_n6 = outputs
    per_node = node_virial_n6 is not None
    function = (two_pass_threaded() if threaded and not per_node and not arrays.periodic
                else two_pass(arrays.D != 0.0, per_node, arrays.periodic, store))
    return function(x_n3, cell_33, arrays.shift_p3, *arrays.kernel_inputs, collapse, f_n3, S_p, L_p, J_n, virial_6,
                    node_virial_n6 if per_node else _NO_NODES)
