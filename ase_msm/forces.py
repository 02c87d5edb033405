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

import numpy as np

from . import kernel
from .checks import finite_points


def _frozen(array, dtype=np.float64):
    array = np.array(array, dtype=dtype, order="C")  # an own copy, read-only: one compiled signature
    array.setflags(write=False)
    return array


class SpringArrays:
    """The per-spring and per-node constants the kernel reads, built once per table (read-only)."""

    def __init__(self, springs, D):
        self.D = float(D)
        self.n_nodes = springs.n_nodes
        if self.n_nodes >= 2**31:
            raise ValueError(f"n_nodes={self.n_nodes}: the kernel indexes nodes with int32")
        self.a_p = _frozen(springs.pairs_p2[:, 0], np.int32)
        self.b_p = _frozen(springs.pairs_p2[:, 1], np.int32)
        self.k_p = _frozen(springs.stiffness_p)
        self.L0_p = _frozen(springs.rest_length_p)
        self.inv_L0_p = _frozen(1.0 / self.L0_p)
        degree_n = springs.degree_n
        self.inv_degree_n = _frozen(np.divide(1.0, degree_n, out=np.zeros(self.n_nodes), where=degree_n > 0))
        self.isolated_n = np.flatnonzero(degree_n == 0)  # nodes no spring's length would flag as non-finite

    @functools.cached_property
    def kl2_sum_n(self):
        """<k L0^2>_n * b_n, the denominator of the dispersive energy (without D)."""
        kl2_p = self.k_p * self.L0_p**2
        return _frozen(np.bincount(self.a_p, kl2_p, self.n_nodes) + np.bincount(self.b_p, kl2_p, self.n_nodes))

    def replace(self, stiffness=None, rest_length=None):
        """The same springs with other k_p and/or L0_p, unvalidated (k of any sign: tuning
        feeds search directions through the kernel, whose forces are linear in k)."""
        other = copy.copy(self)
        other.__dict__.pop("kl2_sum_n", None)
        for name, value in (("k_p", stiffness), ("L0_p", rest_length)):
            if value is not None:
                value = _frozen(value)
                if value.shape != self.L0_p.shape:
                    raise ValueError(f"{name} has shape {value.shape}, expected {self.L0_p.shape}")
                setattr(other, name, value)
        if rest_length is not None:
            other.inv_L0_p = _frozen(1.0 / other.L0_p)
        return other


class KernelPass:
    """One compiled evaluation at ``positions_n3``: forces f_n3, tensions S_p, lengths L_p,
    node sums J_n, the energy, the virial (Voigt, eV), per-node virials (or None), and
    the counts of collapsed springs and of non-finite lengths."""

    calls = 0  # compiled evaluations so far, all instances (tests count skipped work with it)

    def __init__(self, positions_n3, arrays, collapse=0.0, node_virials=False):
        KernelPass.calls += 1
        self.arrays, self.collapse = arrays, float(collapse)
        x_n3 = np.ascontiguousarray(positions_n3, dtype=np.float64)
        if x_n3.ndim != 2 or x_n3.shape[1] != 3:
            raise ValueError(f"positions must have shape (n, 3), got {x_n3.shape}")
        if len(x_n3) != arrays.n_nodes:
            raise ValueError(f"{len(x_n3)} positions but the spring table is for {arrays.n_nodes} nodes")
        n, P = arrays.n_nodes, arrays.a_p.size
        self.positions = x_n3
        self.forces, self.S_p, self.L_p, self.J_n = np.empty((n, 3)), np.empty(P), np.empty(P), np.empty(n)
        self.virial = np.empty(6)
        node_virial_n6 = np.empty((n if node_virials else 0, 6))
        function = kernel.TWO_PASS[arrays.D != 0.0, bool(node_virials)]
        kl2_sum_n = arrays.kl2_sum_n if arrays.D != 0.0 else arrays.inv_degree_n  # unread for D = 0
        self.energy, self.n_collapsed, self.n_bad = function(
            x_n3, arrays.a_p, arrays.b_p, arrays.k_p, arrays.L0_p, arrays.inv_L0_p, arrays.D, arrays.inv_degree_n,
            kl2_sum_n, self.collapse, self.forces, self.S_p, self.L_p, self.J_n, self.virial, node_virial_n6)
        self.node_virials = node_virial_n6 if node_virials else None
        if arrays.isolated_n.size and not np.isfinite(x_n3[arrays.isolated_n]).all():
            self.n_bad += 1

    def check_finite(self):
        """ValueError naming the first non-finite position (or overflowing spring), if any."""
        if self.n_bad:
            finite_points(self.positions)
            p = int(np.flatnonzero(~np.isfinite(self.L_p))[0])
            raise ValueError(f"spring {p} has a non-finite length {self.L_p[p]} (positions overflow)")


def compiled_kernel(positions_n3, arrays, collapse=0.0):
    """Two-pass forces with numba (``KernelPass`` has the energy and virial as well).

    Returns forces f_n3, tensions S_p, lengths L_p, node sums J_n and
    the number of springs no longer than ``collapse`` times their rest length.
    """
    out = KernelPass(positions_n3, arrays, collapse)
    out.check_finite()
    return out.forces, out.S_p, out.L_p, out.J_n, out.n_collapsed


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
