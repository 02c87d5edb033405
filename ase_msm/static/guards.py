"""Guards for the edges of the model: inverted springs and floppy modes.

A spring whose length passes through zero between two evaluations is not caught by the
collapse guard (``MSMCalculator(min_length_ratio=...)``): central forces see only |L|.
It is caught here by comparing the deformed network with its reference (built) state
through each node's least-squares deformation gradient (rotation invariant):

    F_n = (sum_p d_p d0_p^T) (sum_p d0_p d0_p^T)^+      over the springs p of node n,

with d0_p, d_p the spring vectors in the reference and deformed states.  Spring p is
inverted when, seen from either of its nodes, it points against the local map
(d_p . F_n d0_p <= 0), or when a node's neighbourhood is turned inside out (det F_n <= 0,
for nodes whose springs span 3D).

Floppy modes (zero-stiffness motions beyond the rigid ones) show in the force Jacobian
H = -df/dx restricted to the motions the constraints allow: ``zero_modes`` counts its
vanishing singular values (dense, for small networks), ``condition_estimate`` gives
its LU-based 1-norm condition (sparse, any size; inf when exactly singular).  A body
without constraints has 6 rigid modes.
"""
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..model.geometry import nearest_shifts, spring_vectors
from .constraints import allowed_projectors


def _now(springs, positions_n3, cell):
    """The spring vectors now: a periodic table's through the nearest images of their nodes, as the
    calculator forms them (so wrapped positions give the same answer)."""
    if not springs.periodic:
        return springs.vectors(positions_n3)
    return spring_vectors(positions_n3, springs.pairs_p2, nearest_shifts(positions_n3, springs.pairs_p2, cell), cell)


def _node_sums_n33(springs, u_p3, v_p3):
    """sum over the springs of each node of u_p v_p^T."""
    outer_p9 = (u_p3[:, :, None] * v_p3[:, None, :]).reshape(-1, 9)
    n = springs.n_nodes
    a_p, b_p = springs.pairs_p2[:, 0], springs.pairs_p2[:, 1]
    return np.stack([np.bincount(a_p, outer_p9[:, c], n) + np.bincount(b_p, outer_p9[:, c], n)
                     for c in range(9)], axis=1).reshape(n, 3, 3)


def local_deformation(springs, reference_n3, positions_n3, reference_cell=None, cell=None):
    """Per-node least-squares deformation gradients F_n (n, 3, 3), and the mask of nodes whose springs span 3D
    (the cells: a periodic table's, at the reference and now)."""
    return _local_deformation(springs, springs.vectors(reference_n3, reference_cell), _now(springs, positions_n3, cell))


def _local_deformation(springs, d0_p3, d_p3):
    B_n33 = _node_sums_n33(springs, d0_p3, d0_p3)
    eig_n3 = np.linalg.eigvalsh(B_n33)
    full_n = eig_n3[:, 0] > 1e-10 * eig_n3[:, 2]
    return _node_sums_n33(springs, d_p3, d0_p3) @ np.linalg.pinv(B_n33, hermitian=True), full_n


def inverted_springs(springs, reference_n3, positions_n3, reference_cell=None, cell=None):
    """Bool mask of springs turned inside out relative to ``reference_n3`` (module docstring)."""
    d0_p3 = springs.vectors(reference_n3, reference_cell)
    d_p3 = _now(springs, positions_n3, cell)
    F_n33, full_n = _local_deformation(springs, d0_p3, d_p3)
    a_p, b_p = springs.pairs_p2[:, 0], springs.pairs_p2[:, 1]
    flipped_n = full_n & (np.linalg.det(F_n33) <= 0)
    against_p = np.zeros(len(springs), dtype=bool)
    for end_p in (a_p, b_p):
        against_p |= np.einsum("pi,pij,pj->p", d_p3, F_n33[end_p], d0_p3) <= 0
    return against_p | flipped_n[a_p] | flipped_n[b_p]


def _allowed_basis(atoms):
    """Orthonormal columns (3N x m, sparse) spanning the displacements atoms' constraints allow."""
    w_n3, V_n33 = np.linalg.eigh(allowed_projectors(atoms))
    node_m, k_m = np.nonzero(w_n3 > 0.5)
    rows_m3 = 3 * node_m[:, None] + np.arange(3)
    cols_m3 = np.repeat(np.arange(len(node_m)), 3).reshape(-1, 3)
    return sp.csr_matrix((V_n33[node_m, :, k_m].ravel(), (rows_m3.ravel(), cols_m3.ravel())),
                         shape=(3 * len(atoms), len(node_m)))


def constrained_jacobian(atoms):
    """Q^T H Q: the force Jacobian of ``atoms.calc`` on the motions its constraints allow (sparse)."""
    Q = _allowed_basis(atoms)
    return (Q.T @ atoms.calc.get_hessian(atoms, format="sparse") @ Q).tocsc()


def condition_estimate(atoms):
    """1-norm condition estimate ||H|| ||H^-1|| of ``constrained_jacobian`` (inf if exactly singular)."""
    H = constrained_jacobian(atoms)
    try:
        lu = spla.splu(H)
    except RuntimeError:  # "Factor is exactly singular"
        return np.inf
    inverse = spla.LinearOperator(H.shape, matvec=lu.solve, rmatvec=lambda y: lu.solve(y, trans="T"), dtype=float)
    return float(spla.onenormest(H) * spla.onenormest(inverse))


def zero_modes(atoms, rtol=1e-9):
    """Number of singular values of ``constrained_jacobian`` below rtol times the largest (dense SVD)."""
    s = np.linalg.svd(constrained_jacobian(atoms).toarray(), compute_uv=False)
    return int(np.count_nonzero(s <= rtol * s[0])) if s.size else 0
