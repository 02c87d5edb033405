"""Compiled Krylov solvers for the Newton system H dx = f on the allowed displacements.

The unknowns are one 3-vector per free node; P_f33 projects each onto the
displacements its constraints allow, so the operator is P (H + s I) P (``jacobian``;
s >= 0 the shift of pseudo-transient continuation), never formed.  Block-Jacobi
preconditioned CG (H symmetric: D = 0) and BiCGSTAB (any H).
Everything runs in numba: no per-iteration Python or BLAS calls.  For large bodies
``solve_newton_system`` can precondition with algebraic multigrid instead (``multigrid``).
"""
import numba
import numpy as np

from .operator import blocks_times, newton_operator

CONVERGED, STALLED, NEGATIVE_CURVATURE, BREAKDOWN = 0, 1, 2, 3  # Krylov exit states


@numba.njit(cache=True)
def _dot(x, y):
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i, 0] * y[i, 0] + x[i, 1] * y[i, 1] + x[i, 2] * y[i, 2]
    return s


@numba.njit(cache=True)
def _axpy(alpha, x, y):
    """y += alpha x"""
    for i in range(x.shape[0]):
        for c in range(3):
            y[i, c] += alpha * x[i, c]


@numba.njit(cache=True)
def _pcg(b_f3, M_f33, rtol, maxiter, op_args):
    x, r = np.zeros_like(b_f3), b_f3.copy()
    z, Ap = np.empty_like(b_f3), np.empty_like(b_f3)
    blocks_times(M_f33, r, z)
    p = z.copy()
    rz = _dot(r, z)
    target = rtol * np.sqrt(_dot(b_f3, b_f3))
    for it in range(maxiter):
        if np.sqrt(_dot(r, r)) <= target:
            return x, it, CONVERGED
        newton_operator(p, *op_args, Ap)
        pAp = _dot(p, Ap)
        if not pAp > 0.0:  # H is not positive definite on the Krylov space
            return x, it, NEGATIVE_CURVATURE
        alpha = rz / pAp
        _axpy(alpha, p, x)
        _axpy(-alpha, Ap, r)
        blocks_times(M_f33, r, z)
        rz_new = _dot(r, z)
        if rz == 0.0:
            return x, it + 1, BREAKDOWN
        beta = rz_new / rz
        for i in range(p.shape[0]):
            for c in range(3):
                p[i, c] = z[i, c] + beta * p[i, c]
        rz = rz_new
    return x, maxiter, CONVERGED if np.sqrt(_dot(r, r)) <= target else STALLED


@numba.njit(cache=True)
def _bicgstab(b_f3, M_f33, rtol, maxiter, op_args):
    x, r = np.zeros_like(b_f3), b_f3.copy()
    r_hat = b_f3.copy()
    p, v = np.zeros_like(b_f3), np.zeros_like(b_f3)
    y, z, t = np.empty_like(b_f3), np.empty_like(b_f3), np.empty_like(b_f3)
    rho = alpha = omega = 1.0
    target = rtol * np.sqrt(_dot(b_f3, b_f3))
    for it in range(maxiter):
        if np.sqrt(_dot(r, r)) <= target:
            return x, it, CONVERGED
        rho_new = _dot(r_hat, r)
        if rho_new == 0.0 or omega == 0.0:
            return x, it, BREAKDOWN
        beta = rho_new / rho * alpha / omega
        for i in range(p.shape[0]):
            for c in range(3):
                p[i, c] = r[i, c] + beta * (p[i, c] - omega * v[i, c])
        blocks_times(M_f33, p, y)
        newton_operator(y, *op_args, v)
        rv = _dot(r_hat, v)
        if rv == 0.0 or not np.isfinite(rv):  # breakdown (numba raises ZeroDivisionError on a zero division)
            return x, it, BREAKDOWN
        alpha = rho_new / rv
        _axpy(alpha, y, x)
        _axpy(-alpha, v, r)  # r is now s
        if np.sqrt(_dot(r, r)) <= target:
            return x, it + 1, CONVERGED
        blocks_times(M_f33, r, z)
        newton_operator(z, *op_args, t)
        tt = _dot(t, t)
        omega = _dot(t, r) / tt if tt > 0.0 else 0.0
        _axpy(omega, z, x)
        _axpy(-omega, t, r)
        rho = rho_new
    return x, maxiter, CONVERGED if np.sqrt(_dot(r, r)) <= target else STALLED


@numba.njit(cache=True)
def _sandwich(P, A, out):
    """out = P A P for 3x3 arrays."""
    for c in range(3):
        for d in range(3):
            s = 0.0
            for i in range(3):
                for j in range(3):
                    s += P[c, i] * A[i, j] * P[j, d]
            out[c, d] = s


@numba.njit(cache=True)
def _block_jacobi(P_f33, H_f33, out_f33):
    """out_i = P_i (P_i H_i P_i + I - P_i)^-1 P_i; returns the first singular block or -1."""
    A, inv = np.empty((3, 3)), np.empty((3, 3))
    for i in range(P_f33.shape[0]):
        _sandwich(P_f33[i], H_f33[i], A)
        for c in range(3):
            for d in range(3):
                A[c, d] += (1.0 if c == d else 0.0) - P_f33[i, c, d]
        for c in range(3):  # adjugate
            c1, c2 = (c + 1) % 3, (c + 2) % 3
            for d in range(3):
                d1, d2 = (d + 1) % 3, (d + 2) % 3
                inv[d, c] = A[c1, d1] * A[c2, d2] - A[c1, d2] * A[c2, d1]
        det = A[0, 0] * inv[0, 0] + A[0, 1] * inv[1, 0] + A[0, 2] * inv[2, 0]
        if not np.abs(det) > 1e-14 * np.abs(A).max() ** 3:
            return i
        inv /= det
        _sandwich(P_f33[i], inv, out_f33[i])
    return -1


def norm(x_f3):
    """Euclidean norm of a (F, 3) array (compiled; no BLAS threads)."""
    x_f3 = np.ascontiguousarray(x_f3, dtype=np.float64)
    return float(np.sqrt(_dot(x_f3, x_f3)))


class SingularBlockError(ArithmeticError):
    """The Jacobian block of one free node is singular on its allowed displacements."""

    def __init__(self, node):
        super().__init__(f"the Jacobian block of node {node} is singular on its allowed displacements")
        self.node = node


PRECONDITIONERS = ("auto", "jacobi", "amg")
# "auto" takes multigrid from this many free nodes on.  Measured (docs/scale.md, CPU seconds of the
# whole solve): multigrid / block Jacobi = 10 at 55k springs, 2.7 at 1.5M, 1.5 at 12M (17 against 568
# Krylov iterations); the trend P^-0.28 crosses 1 near 55M springs (~6M free nodes), where multigrid's
# ~780 B per spring no longer fit in 24 GB.
AMG_MIN_FREE_NODES = 6_000_000


def solve_newton_system(lin, free_f, P_f33, f_f3, rtol, maxiter, shift=0.0, preconditioner="jacobi",
                        positions_n3=None, cache=None):
    """Solve P (H + shift I) P dx = f_f3 on the free nodes to relative residual ``rtol``.

    CG when H is symmetric (D = 0), BiCGSTAB otherwise, preconditioned by block Jacobi
    (compiled loops) or by algebraic multigrid on the symmetric part (``multigrid``,
    needs ``positions_n3`` for the rigid-body modes); "auto" takes multigrid for at
    least AMG_MIN_FREE_NODES free nodes.  ``cache`` (a dict) keeps the multigrid
    hierarchy for later calls with the same free nodes and shift: a preconditioner
    from a nearby configuration is still a good one, and its setup costs ~10 cycles.
    Returns (dx_f3, iterations, relative residual, failure): failure is None when dx
    is usable (residual below 0.5, and for CG positive curvature p.(H + s)p along every
    search direction: an indefinite Hessian stops it), else the reason.
    SingularBlockError if a node block cannot be inverted.
    """
    if preconditioner not in PRECONDITIONERS:
        raise ValueError(f"preconditioner={preconditioner!r}; choose one of {PRECONDITIONERS}")
    if preconditioner == "auto":
        preconditioner = "amg" if len(free_f) >= AMG_MIN_FREE_NODES and positions_n3 is not None else "jacobi"
    n = lin.n_nodes
    P_f33 = np.ascontiguousarray(P_f33, dtype=np.float64)
    free_f = np.asarray(free_f, np.int64)
    M_f33 = np.empty_like(P_f33)
    singular = _block_jacobi(P_f33, lin.block_diagonal()[free_f] + shift * np.eye(3), M_f33)
    if singular >= 0:
        raise SingularBlockError(int(free_f[singular]))
    op_args = (free_f, P_f33, lin.args(), float(shift), np.zeros((n, 3)), np.empty((n, 3)), np.empty(n))
    b_f3 = np.ascontiguousarray(f_f3, dtype=np.float64)
    method = "CG" if lin.D == 0.0 else "BiCGSTAB"
    if preconditioner == "amg":
        if positions_n3 is None:
            raise ValueError("preconditioner='amg' needs positions_n3 for the rigid-body modes")
        from .multigrid import amg_hierarchy, amg_solve
        del M_f33
        cache = {} if cache is None else cache
        key = (float(shift), len(free_f), hash(free_f.tobytes()), hash(P_f33.tobytes()))
        if cache.get("key") != key:
            cache.clear()  # drop the old hierarchy before building the next one
            cache["hierarchy"] = amg_hierarchy(lin, free_f, P_f33, shift, np.asarray(positions_n3, dtype=np.float64))
            cache["key"] = key
        hierarchy = cache["hierarchy"]
        dx_f3, iterations, negative = amg_solve(hierarchy, b_f3, float(rtol), int(maxiter), op_args, lin.D == 0.0)
        status = NEGATIVE_CURVATURE if negative else CONVERGED
    else:
        solver = _pcg if lin.D == 0.0 else _bicgstab
        dx_f3, iterations, status = solver(b_f3, M_f33, float(rtol), int(maxiter), op_args)
    check_f3 = np.empty_like(b_f3)
    newton_operator(dx_f3, *op_args, check_f3)
    residual = norm(check_f3 - b_f3) / norm(b_f3)
    failure = None
    if status == NEGATIVE_CURVATURE:
        failure = f"CG met negative curvature after {iterations} iterations: the Hessian is not positive definite"
    elif status == BREAKDOWN or not (residual < 0.5 and np.all(np.isfinite(dx_f3))):
        failure = f"{method} reached relative residual {residual:.3g} after {iterations} iterations"
    return dx_f3, iterations, residual, failure
