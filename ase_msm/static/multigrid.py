"""Algebraic multigrid for the Newton system: pyamg smoothed aggregation on the symmetric part.

Block Jacobi (``krylov``) needs more Krylov iterations the bigger the body (they grow
as the body's linear size: P^0.33).  Smoothed aggregation removes that growth: its
hierarchy is built from the assembled symmetric part of the free block,

    A = P (sym(H) + s I) P + (I - P)        on the free nodes (3F x 3F, BSR 3 x 3),

(P the per-node projectors onto the allowed displacements, as in ``krylov``), with the
six rigid-body modes of the free nodes as near null space, and one V-cycle is the
preconditioner of CG (D = 0: H symmetric) or BiCGSTAB (D != 0: the operator stays the
exact, non-symmetric matrix-free H).  pyamg is imported only when this path is taken.
"""
import numba
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, bicgstab, cg

from .operator import newton_operator


@numba.njit(cache=True)
def _assemble(a_p, b_p, u_p3, c_p, kd_p, local_n, indptr, indices, data):
    """Off-diagonal node blocks -(kd_p + c_p) u u^T + c_p I of the springs between free nodes,
    written row by row after each row's diagonal slot (``indptr`` counts it)."""
    fill = indptr[:-1] + 1
    for p in range(a_p.size):
        a, b = local_n[a_p[p]], local_n[b_p[p]]
        if a < 0 or b < 0:
            continue
        for row, col in ((a, b), (b, a)):
            s = fill[row]
            fill[row] += 1
            indices[s] = col
            for i in range(3):
                for j in range(3):
                    data[s, i, j] = -(kd_p[p] + c_p[p]) * u_p3[p, i] * u_p3[p, j] + (c_p[p] if i == j else 0.0)


@numba.njit(cache=True)
def _project_blocks(indptr, indices, data, P_f33, shift):
    """data <- P_r data P_c, and on the diagonal + shift P + (I - P)."""
    out = np.empty((3, 3))
    for row in range(indptr.size - 1):
        for s in range(indptr[row], indptr[row + 1]):
            col = indices[s]
            for i in range(3):
                for j in range(3):
                    v = 0.0
                    for k in range(3):
                        for m in range(3):
                            v += P_f33[row, i, k] * data[s, k, m] * P_f33[col, m, j]
                    out[i, j] = v
            data[s] = out
            if col == row:
                for i in range(3):
                    for j in range(3):
                        data[s, i, j] += (shift - 1.0) * P_f33[row, i, j] + (1.0 if i == j else 0.0)


def free_block(lin, free_f, P_f33, shift):
    """P (A + shift I) P + (I - P) on the free nodes (3F x 3F BSR, 3 x 3 node blocks).

    A is sym(H) for D = 0: the direct and geometric parts of every spring between two
    free nodes, and the exact node blocks on the diagonal.  For D != 0 the dispersive
    part couples two-hop neighbours (a much denser matrix); A keeps it only in the
    diagonal blocks (symmetrised), which is enough for a preconditioner.
    """
    F = len(free_f)
    local_n = np.full(lin.n_nodes, -1, np.int64)
    local_n[free_f] = np.arange(F)
    both_p = (local_n[lin.a_p] >= 0) & (local_n[lin.b_p] >= 0)
    count_f = 1 + np.bincount(local_n[lin.a_p[both_p]], minlength=F) + np.bincount(local_n[lin.b_p[both_p]], minlength=F)
    del both_p
    indptr = np.concatenate([[0], np.cumsum(count_f)])
    indices, data = np.empty(indptr[-1], np.int64), np.empty((indptr[-1], 3, 3))
    indices[indptr[:-1]] = np.arange(F)
    diagonal_f33 = lin.block_diagonal()[free_f]
    data[indptr[:-1]] = 0.5 * (diagonal_f33 + np.swapaxes(diagonal_f33, 1, 2))
    del diagonal_f33
    _assemble(lin.a_p, lin.b_p, lin.u_p3, lin.c_p, lin.kd_p, local_n, indptr, indices, data)
    if shift or not np.allclose(P_f33, np.eye(3)):
        _project_blocks(indptr, indices, data, np.ascontiguousarray(P_f33, dtype=np.float64), float(shift))
    A = sp.bsr_matrix((data, indices, indptr), shape=(3 * F, 3 * F))
    A.sort_indices()
    return A


def rigid_modes(positions_f3, P_f33):
    """The six rigid-body displacements (3F, 6) of the free nodes, projected onto the allowed ones."""
    x = positions_f3 - positions_f3.mean(axis=0)
    modes = np.zeros((len(x), 3, 6))
    modes[:, :, :3] = np.eye(3)
    for axis in range(3):  # rotation about ``axis``: e_axis x (x - centre)
        modes[:, :, 3 + axis] = np.cross(np.eye(3)[axis], x)
    return np.einsum("fij,fjk->fik", P_f33, modes).reshape(-1, 6)


def amg_hierarchy(lin, free_f, P_f33, shift, positions_n3):
    """pyamg's smoothed-aggregation solver for ``free_block``, rigid-body modes as near null space."""
    try:
        import pyamg
    except ImportError as error:
        raise ImportError("preconditioner='amg' needs pyamg: pip install 'ase_msm[amg]'") from error

    A = free_block(lin, free_f, P_f33, shift)
    # improve_candidates=None: the rigid-body modes are exact near-null vectors already (setup 3x faster)
    return pyamg.smoothed_aggregation_solver(A, B=rigid_modes(positions_n3[free_f], P_f33), symmetry="symmetric",
                                             improve_candidates=None, max_coarse=300)


class _Curvature:
    """The operator as a LinearOperator; records whether some direction had p.Ap <= 0 (CG)."""

    def __init__(self, op_args, size):
        self.op_args, self.negative = op_args, False
        self.out = np.empty((size, 3))

    def __call__(self, y):
        y_f3 = np.ascontiguousarray(y.reshape(-1, 3))
        newton_operator(y_f3, *self.op_args, self.out)
        out = self.out.ravel().copy()
        if np.any(y) and not np.dot(y, out) > 0.0:
            self.negative = True
        return out


def amg_solve(hierarchy, b_f3, rtol, maxiter, op_args, symmetric):
    """CG (symmetric) or BiCGSTAB with one V-cycle of ``hierarchy`` as preconditioner.

    Returns (dx_f3, iterations, negative curvature met)."""
    F = len(b_f3)
    operator = _Curvature(op_args, F)
    A = LinearOperator((3 * F, 3 * F), matvec=operator, dtype=np.float64)
    M = hierarchy.aspreconditioner(cycle="V")
    iterations = [0]

    def count(_):
        iterations[0] += 1

    solver = cg if symmetric else bicgstab
    x, _ = solver(A, b_f3.ravel(), rtol=rtol, atol=0.0, maxiter=maxiter, M=M, callback=count)
    return x.reshape(-1, 3), iterations[0], symmetric and operator.negative
