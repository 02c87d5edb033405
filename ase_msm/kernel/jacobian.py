"""The Jacobian of the two-pass forces (Section 3): explicit sparse and matrix-free.

H = -df/dx (3N x 3N, H[3i + c, 3j + d] = -d f_ic / d x_jd, so f(x + v) ~ f(x) - H v),
the Hessian of the energy where the forces are conservative.  Per spring p (a -> b)
with unit vector u_p, c_p = S_p / L_p and d(dL) = B v (row p of B: -u_p at a, +u_p at b):

    H = B^T [(1-|D|) K + 0.5 D diag(1/L0) E W E^T diag(k L0)] B - G

E the P x N incidence (1 at a and b), W = diag(1/b_n), K = diag(k_p), and G the
geometric term sum_p c_p (I - u_p u_p^T) on blocks (a, a), (b, b), minus it on
(a, b), (b, a).  The dispersive part couples springs that share a node, so its
explicit product fills in two-hop neighbours: ``Linearisation.matvec`` applies H
without forming it, in two passes like the force kernel.  H is symmetric for D = 0
or k L0^2 uniform per node, and non-symmetric otherwise.

``Linearisation.spring_response`` is the same linear map from per-spring vector changes
delta d_p (the node matvec is delta d_p = v_b - v_a) to the changes of the forces, the
tensions and the virial: an affine strain of cell and nodes (``ase_msm.analysis.elastic``) is
delta d_p = eps d_p.
"""
import numba
import numpy as np
import scipy.sparse as sp

from ..model.geometry import check_cell, spring_vector
from .compiled import scatter_pair
from .forces import VOIGT_I, VOIGT_J


@numba.njit(cache=True)
def _linear_response(v_n3, dd_p3, from_nodes, a_p, b_p, u_p3, c_p, kd_p, kl_p, inv_L0_p, inv_degree_n, dispersive,
                     out_n3, dJ_n, dS_p):
    """out_n3 = -delta f for the spring vector changes delta d_p: v_b - v_a (``from_nodes``) or dd_p3;
    with dS_p of length P also the tension changes delta S_p.  Two passes like the force kernel."""
    out_n3[:] = 0.0
    dJ_n[:] = 0.0
    tensions = dS_p.size > 0
    for p in range(a_p.size):  # pass 1: direct and geometric parts, dJ_n = -delta J
        a, b = a_p[p], b_p[p]
        if from_nodes:
            d0, d1, d2 = v_n3[b, 0] - v_n3[a, 0], v_n3[b, 1] - v_n3[a, 1], v_n3[b, 2] - v_n3[a, 2]
        else:
            d0, d1, d2 = dd_p3[p, 0], dd_p3[p, 1], dd_p3[p, 2]
        e = u_p3[p, 0] * d0 + u_p3[p, 1] * d1 + u_p3[p, 2] * d2
        if dispersive:
            j = kl_p[p] * e
            dJ_n[a] += j
            dJ_n[b] += j
        if tensions:
            dS_p[p] = -kd_p[p] * e
        g = (kd_p[p] + c_p[p]) * e
        scatter_pair(out_n3, a, b, g * u_p3[p, 0] - c_p[p] * d0, g * u_p3[p, 1] - c_p[p] * d1, g * u_p3[p, 2] - c_p[p] * d2)
    if dispersive:
        for p in range(a_p.size):  # pass 2: the redistributed change of J (= -delta S_p, dispersive part)
            a, b = a_p[p], b_p[p]
            g = (dJ_n[a] * inv_degree_n[a] + dJ_n[b] * inv_degree_n[b]) * inv_L0_p[p]
            if tensions:
                dS_p[p] -= g
            scatter_pair(out_n3, a, b, g * u_p3[p, 0], g * u_p3[p, 1], g * u_p3[p, 2])


@numba.njit(cache=True)
def hessian_product(v_n3, a_p, b_p, u_p3, c_p, kd_p, kl_p, inv_L0_p, inv_degree_n, dispersive, out_n3, dJ_n):
    """out_n3 = H v_n3 (compiled; ``Linearisation.args()`` gives the arrays, dJ_n is scratch):
    the linear response to the spring vector changes delta d_p = v_b - v_a."""
    _linear_response(v_n3, np.empty((0, 3)), True, a_p, b_p, u_p3, c_p, kd_p, kl_p, inv_L0_p, inv_degree_n,
                     dispersive, out_n3, dJ_n, np.empty(0))


@numba.njit(cache=True)
def _node_blocks(a_p, b_p, u_p3, c_p, kd_p, kl_p, inv_L0_p, inv_degree_n, dispersive, out_n33, g_n3, h_n3):
    out_n33[:] = 0.0
    g_n3[:] = 0.0
    h_n3[:] = 0.0
    for p in range(a_p.size):
        a, b = a_p[p], b_p[p]
        # at a the other node is b and vice versa (0.5 D k_p w_m u u^T, see block_diagonal)
        ka = kd_p[p] + c_p[p] + (kl_p[p] * inv_L0_p[p] * inv_degree_n[b] if dispersive else 0.0)
        kb = kd_p[p] + c_p[p] + (kl_p[p] * inv_L0_p[p] * inv_degree_n[a] if dispersive else 0.0)
        for i in range(3):
            out_n33[a, i, i] -= c_p[p]
            out_n33[b, i, i] -= c_p[p]
            for j in range(3):
                uu = u_p3[p, i] * u_p3[p, j]
                out_n33[a, i, j] += ka * uu
                out_n33[b, i, j] += kb * uu
            if dispersive:
                g = u_p3[p, i] * inv_L0_p[p]
                h = u_p3[p, i] * kl_p[p]
                g_n3[a, i] -= g
                g_n3[b, i] += g
                h_n3[a, i] -= h
                h_n3[b, i] += h
    if dispersive:
        for n in range(out_n33.shape[0]):
            for i in range(3):
                for j in range(3):
                    out_n33[n, i, j] += inv_degree_n[n] * g_n3[n, i] * h_n3[n, j]


@numba.njit(cache=True)
def _unit_vectors(x_n3, cell_33, shift_p3, keep_p, L_p, a_p, b_p, periodic, out_p3):
    """u_p = d_p / L_p of the springs ``keep_p`` (``geometry.spring_vector``)."""
    for i in range(keep_p.size):
        p = keep_p[i]
        dx, dy, dz = spring_vector(x_n3, a_p[p], b_p[p], p, shift_p3, cell_33, periodic)
        out_p3[i, 0], out_p3[i, 1], out_p3[i, 2] = dx / L_p[p], dy / L_p[p], dz / L_p[p]


def _readonly(array):
    array.setflags(write=False)
    return array


class Linearisation:
    """H = -df/dx of the two-pass forces at one configuration.

    Built from the positions (and the cell, for a periodic table) and the kernel's
    tensions S_p and lengths L_p there (``forces.compiled_kernel``); ``arrays`` is the
    kernel's ``SpringArrays``.
    ``select_p`` (bool mask) keeps only some springs: H stays exact in the rows and
    columns of every node all of whose springs are kept (drop springs between fixed
    nodes to save work; the degrees b_n remain those of the whole table).
    """

    def __init__(self, positions_n3, arrays, S_p, L_p, select_p=None, cell=None):
        x_n3 = np.ascontiguousarray(positions_n3, dtype=np.float64)
        keep_p = np.arange(len(arrays.a_p)) if select_p is None else np.flatnonzero(select_p)
        keep = slice(None) if select_p is None else keep_p
        self.D, self.n_nodes, self.inv_degree_n = arrays.D, arrays.n_nodes, arrays.inv_degree_n
        # read-only whether or not select_p copies them: one compiled signature of the loops below
        self.a_p, self.b_p, self.inv_L0_p = (_readonly(v[keep]) for v in (arrays.a_p, arrays.b_p, arrays.inv_L0_p))
        L_p = np.ascontiguousarray(L_p, dtype=np.float64)
        self.u_p3 = np.empty((len(keep_p), 3))
        _unit_vectors(x_n3, check_cell(cell, arrays.periodic), arrays.shift_p3, keep_p, L_p, arrays.a_p, arrays.b_p,
                      arrays.periodic, self.u_p3)
        self.L_p, self.S_p = L_p[keep], np.asarray(S_p, dtype=np.float64)[keep]
        self.c_p = self.S_p / self.L_p
        self.k_p = arrays.k_p[keep]
        self.kd_p = (1.0 - abs(arrays.D)) * self.k_p
        self.kl_p = 0.5 * arrays.D * arrays.k_p[keep] * arrays.L0_p[keep]
        self._dJ_n = np.empty(self.n_nodes)

    def args(self):
        """The arrays ``hessian_product`` reads after v_n3, for compiled callers."""
        return (self.a_p, self.b_p, self.u_p3, self.c_p, self.kd_p, self.kl_p, self.inv_L0_p,
                self.inv_degree_n, self.D != 0.0)

    def matvec(self, v_n3):
        """H v for displacements v_n3 (N, 3); returns (N, 3)."""
        v_n3 = np.ascontiguousarray(v_n3, dtype=np.float64).reshape(self.n_nodes, 3)
        out_n3 = np.empty_like(v_n3)
        hessian_product(v_n3, *self.args(), out_n3, self._dJ_n)
        return out_n3

    def spring_response(self, dd_p3):
        """The linear response to changes dd_p3 (P, 3) of the (kept) springs' vectors.

        Returns (df_n3, dS_p, dvirial_6): the node force changes, the tension changes (direct
        part plus the two-pass redistribution of delta J) and the change of the spring-sum
        virial -sum_p S_p L_p u_p (x) u_p (Voigt, eV).  ``matvec(v)`` is -df_n3 for
        dd_p = v_b - v_a; an affine strain eps of cell and nodes is dd_p = eps d_p.
        """
        dd_p3 = np.ascontiguousarray(dd_p3, dtype=np.float64)
        if dd_p3.shape != self.u_p3.shape:
            raise ValueError(f"spring vector changes have shape {dd_p3.shape}, expected {self.u_p3.shape}")
        out_n3, dS_p = np.empty((self.n_nodes, 3)), np.empty(len(self.a_p))
        _linear_response(out_n3, dd_p3, False, *self.args(), out_n3, self._dJ_n, dS_p)
        # virial_ij = -L (S u_i u_j): delta = -L [(dS - c e) u_i u_j + c (dd_i u_j + u_i dd_j)]
        u_p3, c_p = self.u_p3, self.c_p
        e_p = np.einsum("pc,pc->p", u_p3, dd_p3)
        uu_p6 = u_p3[:, VOIGT_I] * u_p3[:, VOIGT_J]
        du_p6 = dd_p3[:, VOIGT_I] * u_p3[:, VOIGT_J] + u_p3[:, VOIGT_I] * dd_p3[:, VOIGT_J]
        dvirial_6 = -(self.L_p * (dS_p - c_p * e_p)) @ uu_p6 - (self.L_p * c_p) @ du_p6
        return -out_n3, dS_p, dvirial_6

    def block_diagonal(self):
        """The node blocks H_nn (N, 3, 3), dispersive part included.

        Per spring: (k_p(1-|D|) + c_p) u u^T - c_p I on both nodes, plus the
        dispersive part 0.5 D k_p w_m u_p u_p^T (m the other node, w = 1/b) and, per
        node, w_n g_n h_n^T with g_n, h_n the sums of -+u_p / L0_p and -+0.5 D k_p L0_p u_p
        over its springs (minus at a, plus at b).
        """
        n = self.n_nodes
        out_n33 = np.empty((n, 3, 3))
        _node_blocks(*self.args(), out_n33, np.empty((n, 3)), np.empty((n, 3)))
        return out_n33

    def direction_tensors(self, weight_p=None):
        """sum_p w_p u_p u_p^T over each node's springs (N, 3, 3), w_p = 1 by default.

        With w = 1 its rank counts the directions the node's springs hold; with
        w = k_p it is the node block of the plain spring stiffness B^T K B.
        """
        n, P = self.n_nodes, len(self.a_p)
        w_p = np.ones(P) if weight_p is None else np.ascontiguousarray(weight_p, dtype=np.float64)
        out_n33 = np.empty((n, 3, 3))
        _node_blocks(self.a_p, self.b_p, self.u_p3, np.zeros(P), w_p, self.kl_p, self.inv_L0_p,
                     self.inv_degree_n, False, out_n33, np.empty((n, 3)), np.empty((n, 3)))
        return out_n33

    def hessian(self):
        """The explicit sparse H (3N x 3N CSR); the dispersive part fills in two-hop neighbours."""
        n, P = self.n_nodes, len(self.a_p)
        spring = np.repeat(np.arange(P), 6)
        cols_p6 = np.concatenate([3 * self.a_p[:, None] + np.arange(3), 3 * self.b_p[:, None] + np.arange(3)], axis=1)
        B = sp.csr_matrix((np.concatenate([-self.u_p3, self.u_p3], axis=1).ravel(), (spring, cols_p6.ravel())),
                          shape=(P, 3 * n))
        H = B.T @ sp.diags(self.kd_p + self.c_p) @ B  # axial part plus c u u^T of the geometric term
        ia, ib = cols_p6[:, :3].ravel(), cols_p6[:, 3:].ravel()
        c3 = np.repeat(self.c_p, 3)
        H = H - sp.csr_matrix((np.concatenate([c3, c3, -c3, -c3]), (np.concatenate([ia, ib, ia, ib]),
                                                                   np.concatenate([ia, ib, ib, ia]))), shape=H.shape)
        if self.D != 0.0:
            E = sp.csr_matrix((np.ones(2 * P), (np.repeat(np.arange(P), 2), np.stack([self.a_p, self.b_p], 1).ravel())),
                              shape=(P, n))
            U = B.T @ sp.diags(self.inv_L0_p) @ E @ sp.diags(self.inv_degree_n)
            H = H + U @ (E.T @ sp.diags(self.kl_p) @ B)
        return H.tocsr()
