"""The two-pass dispersive force kernel of Section 3, on plain arrays (no ASE inside).

Per spring p from node a to node b, with extension dL_p = L_p - L0_p:

    F_p  = -k_p dL_p                                   spring force
    J_n  = sum_{p at n} 0.5 D F_p L0_p                 pass 1: accumulated per node
    S_p  = (1-|D|) F_p + (J_a / b_a + J_b / b_b) / L0_p   pass 2: redistributed

node a gets -S_p u_p and node b gets +S_p u_p (u_p the unit vector a -> b), so the net
force and the net torque vanish exactly.  b_n is the number of springs of node n.

The lever arm L of Section 3 is taken as the rest length L0 (the paper's L and L0 agree
to first order in the strain).  With that reading the forces derive from the energy

    E = sum_p 0.5 (1-|D|) k_p dL_p^2 + sum_n J_n^2 / (D b_n <k L0^2>_n)

whenever k L0^2 is the same for all springs of each node (or D = 0).  Otherwise the
forces are *not* the gradient of any energy (their Jacobian is not symmetric) and E
is only a report.  ``compiled_kernel`` (numba) and ``reference_kernel`` (numpy)
compute the same thing; the tests check one against the other.
"""
import copy
import functools

import numba
import numpy as np


class SpringArrays:
    """The per-spring and per-node constants the kernel reads, built once per table."""

    def __init__(self, springs, D):
        self.D = float(D)
        self.n_nodes = springs.n_nodes
        self.a_p = np.ascontiguousarray(springs.pairs_p2[:, 0])
        self.b_p = np.ascontiguousarray(springs.pairs_p2[:, 1])
        self.k_p = np.ascontiguousarray(springs.stiffness_p)
        self.L0_p = np.ascontiguousarray(springs.rest_length_p)
        self.inv_L0_p = 1.0 / self.L0_p
        degree_n = springs.degree_n
        self.inv_degree_n = np.divide(1.0, degree_n, out=np.zeros(self.n_nodes), where=degree_n > 0)

    @functools.cached_property
    def kl2_sum_n(self):
        """<k L0^2>_n * b_n, the denominator of the dispersive energy (without D)."""
        kl2_p = self.k_p * self.L0_p**2
        return np.bincount(self.a_p, kl2_p, self.n_nodes) + np.bincount(self.b_p, kl2_p, self.n_nodes)

    def replace(self, stiffness=None, rest_length=None):
        """The same springs with other k_p and/or L0_p, unvalidated (k of any sign: tuning
        feeds search directions through the kernel, whose forces are linear in k)."""
        other = copy.copy(self)
        other.__dict__.pop("kl2_sum_n", None)
        for name, value in (("k_p", stiffness), ("L0_p", rest_length)):
            if value is not None:
                value = np.ascontiguousarray(value, dtype=np.float64)
                if value.shape != self.L0_p.shape:
                    raise ValueError(f"{name} has shape {value.shape}, expected {self.L0_p.shape}")
                setattr(other, name, value)
        if rest_length is not None:
            other.inv_L0_p = 1.0 / other.L0_p
        return other


@numba.njit(cache=True, error_model="numpy")
def _two_pass(x_n3, a_p, b_p, k_p, L0_p, inv_L0_p, D, inv_degree_n, collapse, f_n3, S_p, L_p, J_n):
    direct = 1.0 - abs(D)
    half_D = 0.5 * D
    dispersive = D != 0.0
    f_n3[:] = 0.0
    J_n[:] = 0.0
    n_collapsed = 0
    for p in range(a_p.size):  # pass 1: lengths, direct part, J_n
        a, b = a_p[p], b_p[p]
        dx = x_n3[b, 0] - x_n3[a, 0]
        dy = x_n3[b, 1] - x_n3[a, 1]
        dz = x_n3[b, 2] - x_n3[a, 2]
        L = np.sqrt(dx * dx + dy * dy + dz * dz)
        if L <= collapse * L0_p[p]:
            n_collapsed += 1
            L = max(L, 1e-300)
        L_p[p] = L
        F = -k_p[p] * (L - L0_p[p])
        S = direct * F
        S_p[p] = S
        if dispersive:
            j = half_D * F * L0_p[p]
            J_n[a] += j
            J_n[b] += j
        else:
            s = S / L
            f_n3[a, 0] -= s * dx
            f_n3[a, 1] -= s * dy
            f_n3[a, 2] -= s * dz
            f_n3[b, 0] += s * dx
            f_n3[b, 1] += s * dy
            f_n3[b, 2] += s * dz
    if dispersive:
        for p in range(a_p.size):  # pass 2: redistribute J_n / b_n over the node's springs
            a, b = a_p[p], b_p[p]
            S = S_p[p] + (J_n[a] * inv_degree_n[a] + J_n[b] * inv_degree_n[b]) * inv_L0_p[p]
            S_p[p] = S
            s = S / L_p[p]
            for c in range(3):
                g = s * (x_n3[b, c] - x_n3[a, c])
                f_n3[a, c] -= g
                f_n3[b, c] += g
    return n_collapsed


def compiled_kernel(positions_n3, arrays, collapse=0.0):
    """Two-pass forces with numba.

    Returns forces f_n3, tensions S_p, lengths L_p, node sums J_n and
    the number of springs no longer than ``collapse`` times their rest length.
    """
    x_n3 = np.ascontiguousarray(positions_n3, dtype=np.float64)
    n, P = arrays.n_nodes, arrays.a_p.size
    f_n3, S_p, L_p, J_n = np.empty((n, 3)), np.empty(P), np.empty(P), np.empty(n)
    n_collapsed = _two_pass(x_n3, arrays.a_p, arrays.b_p, arrays.k_p, arrays.L0_p, arrays.inv_L0_p,
                            arrays.D, arrays.inv_degree_n, float(collapse), f_n3, S_p, L_p, J_n)
    return f_n3, S_p, L_p, J_n, n_collapsed


def reference_kernel(positions_n3, arrays, collapse=0.0):
    """The same as ``compiled_kernel`` in plain numpy, for cross-checks."""
    x_n3 = np.asarray(positions_n3, dtype=np.float64)
    a_p, b_p, n, D = arrays.a_p, arrays.b_p, arrays.n_nodes, arrays.D
    d_p3 = x_n3[b_p] - x_n3[a_p]
    L_p = np.linalg.norm(d_p3, axis=1)
    F_p = -arrays.k_p * (L_p - arrays.L0_p)
    j_p = 0.5 * D * F_p * arrays.L0_p
    J_n = np.bincount(a_p, j_p, n) + np.bincount(b_p, j_p, n)
    share_n = J_n * arrays.inv_degree_n
    S_p = (1.0 - abs(D)) * F_p + (share_n[a_p] + share_n[b_p]) / arrays.L0_p
    g_p3 = (S_p / L_p)[:, None] * d_p3
    f_n3 = np.stack([np.bincount(b_p, g_p3[:, c], n) - np.bincount(a_p, g_p3[:, c], n)
                     for c in range(3)], axis=1)
    return f_n3, S_p, L_p, J_n, int(np.count_nonzero(L_p <= collapse * arrays.L0_p))


def spring_vectors(positions_n3, pairs_p2):
    """Spring vectors d_p = x_b - x_a (P, 3) for springs ``pairs_p2`` = (a, b)."""
    x_n3 = np.asarray(positions_n3, dtype=np.float64)
    return x_n3[pairs_p2[:, 1]] - x_n3[pairs_p2[:, 0]]


VOIGT_I, VOIGT_J = [0, 1, 2, 1, 0, 0], [0, 1, 2, 2, 2, 1]


def spring_virials(positions_n3, arrays, S_p, L_p):
    """Per-spring virial -S_p L_p u_p (x) u_p as Voigt rows (xx yy zz yz xz xy), eV."""
    x_n3 = np.asarray(positions_n3, dtype=np.float64)
    d_p3 = x_n3[arrays.b_p] - x_n3[arrays.a_p]
    return (-S_p / L_p)[:, None] * d_p3[:, VOIGT_I] * d_p3[:, VOIGT_J]


def energy(arrays, L_p, J_n):
    """The energy of the module docstring (exact where the forces are conservative)."""
    dL_p = L_p - arrays.L0_p
    e = 0.5 * (1.0 - abs(arrays.D)) * np.sum(arrays.k_p * dL_p * dL_p)
    if arrays.D != 0.0:
        has = arrays.kl2_sum_n > 0
        e += np.sum(J_n[has] ** 2 / arrays.kl2_sum_n[has]) / arrays.D
    return float(e)
