"""The numpy backend of ``forces.KernelPass``: the two-pass forces of Section 3 without
compiled loops, for cross-checks of the compiled backend (``ase_msm.kernel``)."""
import numpy as np

from .forces import VOIGT_I, VOIGT_J, energy


def _node_sum(index_p, values_pk, n):
    return np.stack([np.bincount(index_p, values_pk[:, c], n) for c in range(values_pk.shape[1])], axis=1)


def evaluate(x_n3, cell_33, arrays, collapse, outputs, store=True, threaded=False):
    """Fill ``outputs`` as ``kernel.evaluate`` does (S_p and L_p always); the virial is the spring sum."""
    f_n3, S_out, L_out, J_out, virial_6, node_virial_n6 = outputs
    a_p, b_p, n, D = arrays.a_p, arrays.b_p, arrays.n_nodes, arrays.D
    with np.errstate(all="ignore"):  # non-finite input shows in the check, as in the compiled loops
        d_p3 = arrays.spring_vectors(x_n3, cell_33)
        L_p = np.sqrt(np.einsum("pc,pc->p", d_p3, d_p3))
        F_p = -arrays.k_p * (L_p - arrays.L0_p)
        j_p = 0.5 * D * F_p * arrays.L0_p
        J_n = np.bincount(a_p, j_p, n) + np.bincount(b_p, j_p, n)
        share_n = J_n * arrays.inv_degree_n
        S_p = (1.0 - abs(D)) * F_p + (share_n[a_p] + share_n[b_p]) * arrays.inv_L0_p
        g_p3 = (S_p / np.maximum(L_p, 1e-300))[:, None] * d_p3
        f_n3[:] = _node_sum(b_p, g_p3, n) - _node_sum(a_p, g_p3, n)
        virial_p6 = -g_p3[:, VOIGT_I] * d_p3[:, VOIGT_J]
        virial_6[:] = virial_p6.sum(axis=0)
        if node_virial_n6 is not None:
            node_virial_n6[:] = 0.5 * (_node_sum(a_p, virial_p6, n) + _node_sum(b_p, virial_p6, n))
        S_out[:], L_out[:], J_out[:] = S_p, L_p, J_n
        e = energy(arrays, L_p, J_n)
        gap = float(np.min(L_p - collapse * arrays.L0_p)) if len(L_p) else np.inf
        return e, gap, e + virial_6.sum() + 0.0 * float(np.sum(x_n3))
