"""The compiled two-pass force loops of Section 3 (``forces`` has the physics and the wrappers).

Pass 1 over the springs gives lengths, the direct forces and the energy (D = 0: all of
the forces); with D != 0 it accumulates J_n and pass 2 redistributes it.  The virial
comes in the same call: W = -sum_n x_n (x) f_n over the nodes, which equals the spring
sum -sum_p S_p L_p u_p (x) u_p for pairwise central forces in a non-periodic body, at
the cost of N instead of P terms.  The variant ``*_nodes`` instead accumulates each
spring's virial half to each of its nodes (ASE's ``stresses``) and sums those.

A non-finite length (a NaN or infinite position) is counted, not raised: the caller
turns the count into a ValueError.  Springs no longer than ``collapse`` L0 are counted.

Four entry points ``TWO_PASS[dispersive, per_node]``, so that no flag
is tested inside the loops; each is compiled once, eagerly, for the explicit
``SIGNATURE``.  Its read-only input types accept writable arrays too, so read-only
spring tables and writable positions share one compiled version.
"""
import numba
import numpy as np
from numba import types

_F1 = types.Array(types.float64, 1, "C", readonly=True)
_F2 = types.Array(types.float64, 2, "C", readonly=True)
_I1 = types.Array(types.int32, 1, "C", readonly=True)
_W1 = types.Array(types.float64, 1, "C")
_W2 = types.Array(types.float64, 2, "C")
SIGNATURE = types.Tuple((types.float64, types.int64, types.int64))(
    _F2, _I1, _I1, _F1, _F1, _F1, types.float64, _F1, _F1, types.float64,  # inputs
    _W2, _W1, _W1, _W1, _W1, _W2)  # outputs: f_n3, S_p, L_p, J_n, virial_6, node_virial_n6


@numba.njit(inline="always")
def _body(x_n3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
          f_n3, S_p, L_p, J_n, virial_6, node_virial_n6, dispersive, per_node):
    direct = 1.0 - abs(D)
    f_n3[:] = 0.0
    J_n[:] = 0.0
    virial_6[:] = 0.0
    node_virial_n6[:] = 0.0
    twice_direct_energy = 0.0
    n_collapsed = 0
    n_bad = 0
    for p in range(a_p.size):  # pass 1
        a, b = a_p[p], b_p[p]
        dx = x_n3[b, 0] - x_n3[a, 0]
        dy = x_n3[b, 1] - x_n3[a, 1]
        dz = x_n3[b, 2] - x_n3[a, 2]
        L = np.sqrt(dx * dx + dy * dy + dz * dz)
        if not L > collapse * L0_p[p]:  # short, or NaN
            if L != L:
                n_bad += 1
            else:
                n_collapsed += 1
                L = max(L, 1e-300)
        elif L == np.inf:
            n_bad += 1
        L_p[p] = L
        dL = L - L0_p[p]
        F = -k_p[p] * dL
        twice_direct_energy -= F * dL
        if dispersive:
            j = 0.5 * D * F * L0_p[p]
            J_n[a] += j
            J_n[b] += j
        else:
            _add_spring(x_n3, f_n3, node_virial_n6, virial_6, a, b, direct * F, L, per_node)
            S_p[p] = direct * F
    energy = 0.5 * direct * twice_direct_energy
    if dispersive:
        share_n = np.empty_like(J_n)
        for n in range(J_n.size):  # the node part of the energy, and J_n / b_n for pass 2
            share_n[n] = J_n[n] * inv_degree_n[n]
            if kl2_sum_n[n] > 0.0:
                energy += J_n[n] * J_n[n] / (D * kl2_sum_n[n])
        for p in range(a_p.size):  # pass 2: redistribute J_n / b_n over the node's springs
            a, b = a_p[p], b_p[p]
            L = L_p[p]
            S = -direct * k_p[p] * (L - L0_p[p]) + (share_n[a] + share_n[b]) * inv_L0_p[p]
            S_p[p] = S
            _add_spring(x_n3, f_n3, node_virial_n6, virial_6, a, b, S, L, per_node)
    if not per_node:
        _node_virial(x_n3, f_n3, virial_6)
    return energy, n_collapsed, n_bad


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
def _add_spring(x_n3, f_n3, node_virial_n6, virial_6, a, b, S, L, per_node):
    """Forces -S u at a, +S u at b; with ``per_node`` the spring's virial too."""
    s = S / L
    dx = x_n3[b, 0] - x_n3[a, 0]
    dy = x_n3[b, 1] - x_n3[a, 1]
    dz = x_n3[b, 2] - x_n3[a, 2]
    gx, gy, gz = s * dx, s * dy, s * dz
    scatter_pair(f_n3, a, b, gx, gy, gz)
    if per_node:
        w = (-gx * dx, -gy * dy, -gz * dz, -gy * dz, -gx * dz, -gx * dy)
        for c in range(6):
            virial_6[c] += w[c]
            node_virial_n6[a, c] += 0.5 * w[c]
            node_virial_n6[b, c] += 0.5 * w[c]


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


def _entry(dispersive, per_node):
    """The compiled entry point for one (dispersive, per_node): the flags are constants in it."""
    def two_pass(x_n3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
                 f_n3, S_p, L_p, J_n, virial_6, node_virial_n6):
        return _body(x_n3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, kl2_sum_n, collapse,
                     f_n3, S_p, L_p, J_n, virial_6, node_virial_n6, dispersive, per_node)
    two_pass.__name__ = two_pass.__qualname__ = f"two_pass_{int(dispersive)}{int(per_node)}"  # cache file name
    return numba.njit(SIGNATURE, cache=True, error_model="numpy")(two_pass)


# TWO_PASS[dispersive, per_node](x_n3, ..., node_virial_n6) -> (energy, n_collapsed, n_bad)
TWO_PASS = {(d, n): _entry(d, n) for d in (False, True) for n in (False, True)}
