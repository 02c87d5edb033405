"""The Newton system's operator, matrix-free: P (H + s I) P on the free nodes (compiled).

Shared by the Krylov solvers (``krylov``) and the multigrid preconditioner (``multigrid``).
"""
import numba

from ..kernel.jacobian import hessian_product


@numba.njit(cache=True)
def blocks_times(M_f33, y_f3, out_f3):
    """out_i = M_i y_i for 3x3 blocks M_i."""
    for i in range(y_f3.shape[0]):
        y0, y1, y2 = y_f3[i, 0], y_f3[i, 1], y_f3[i, 2]
        for c in range(3):
            out_f3[i, c] = M_f33[i, c, 0] * y0 + M_f33[i, c, 1] * y1 + M_f33[i, c, 2] * y2


@numba.njit(cache=True)
def newton_operator(y_f3, free_f, P_f33, lin_args, shift, v_n3, hv_n3, dJ_n, out_f3):
    """out = P (H + shift I) P y, y and out on the free nodes; v_n3 is zero outside them."""
    for i in range(free_f.size):
        n = free_f[i]
        y0, y1, y2 = y_f3[i, 0], y_f3[i, 1], y_f3[i, 2]
        for c in range(3):
            v_n3[n, c] = P_f33[i, c, 0] * y0 + P_f33[i, c, 1] * y1 + P_f33[i, c, 2] * y2
    hessian_product(v_n3, *lin_args, hv_n3, dJ_n)
    for i in range(free_f.size):
        n = free_f[i]
        h0, h1, h2 = hv_n3[n, 0], hv_n3[n, 1], hv_n3[n, 2]
        for c in range(3):
            out_f3[i, c] = P_f33[i, c, 0] * h0 + P_f33[i, c, 1] * h1 + P_f33[i, c, 2] * h2 + shift * v_n3[n, c]
