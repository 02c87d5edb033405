"""The solve policy: every linear solve of the package goes through ``solve_system``.

A system is H x = b on the free nodes, H = -df/dx (``kernel.jacobian.Linearisation``) with
the per-node projectors P onto the allowed displacements and a shift s (MSMNewton's
pseudo-transient steps): P (H + s I) P x = b.  ``solver`` chooses the path:

* "iterative": the compiled Krylov solve (``krylov``: CG for D = 0, else BiCGSTAB);
* "direct": the sparse LU factorisation (SuperLU, ``scipy.sparse.linalg.splu``) of the
  assembled matrix A = P (H + s I) P + (I - P) on the free nodes (``assembled``);
* "auto": the caller's first choice (``direct_first``: where the factorisation pays, e.g.
  the elastic tensor of a small body), else iterative; when the iterative solve fails and
  the system has at most DIRECT_MAX_UNKNOWNS unknowns, the direct one.

A failure is a ``SolveError`` (a ValueError) whose ``reason`` is told apart by a
measurement: "singular" (the factorisation finds an exactly singular pivot; the null mode
by inverse iteration names its nodes), "ill-conditioned" (the 1-norm condition estimate
``onenormest(A) onenormest(A^-1)`` above CONDITION_LIMIT and a residual that refinement does
not bring down), "unstable" (``UnstableError``, raised by callers: the smallest eigenvalue of
the symmetric part, ``smallest_symmetric_eigenvalue``, is negative), "unreachable" (a
calibration's target outside the range it measured), "not converged" (the iterative
solve failed and the system is too large to factorise).  The solver that answered
is in ``Answer.solver``.
"""
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .krylov import SingularBlockError, solve_newton_system

SOLVERS = ("auto", "iterative", "direct")
ALIASES = {"krylov": "iterative"}  # the elastic tensor's name before the policy
# The direct fallback's size limit.  Measured (benchmarks/solve_edges.py --lu, one thread, periodic random
# networks, kL rule, MMD ordering): CPU seconds / LU memory of the factorisation at nu = 0.25 and 0.45:
# 1,284 unknowns 0.08 s / 8 MB and 0.22 s / 17 MB; 4,161: 1.6 s / 61 MB and 4.8 s / 140 MB;
# 9,900: 24 s / 266 MB and 41 s / 658 MB (time ~ m^2, memory ~ m^1.7).
DIRECT_MAX_UNKNOWNS = 10_000
CONDITION_LIMIT = 1e12  # beyond it a double-precision solve keeps fewer than 4 digits
NAMED = 10  # nodes named in a message


class SolveError(ValueError):
    """A linear solve without an answer; ``reason`` says why, ``solver`` which path gave up.

    Parameters
    ----------
    message : str
        What failed, with the measurement that tells the cause.
    solver : str, optional
        The path that gave up ("iterative", "direct").
    **details
        The measurement, kept as attributes (``nodes``, ``mode``, ``condition``,
        ``eigenvalue``, ``reachable``: by subclass).
    """

    reason = "failed"

    def __init__(self, message, solver=None, **details):
        super().__init__(message)
        self.solver = solver
        self.details = details
        for name, value in details.items():
            setattr(self, name, value)


class SingularError(SolveError):
    """The system is singular: ``nodes`` carry the null (floppy) mode, ``mode`` its displacement (F, 3).

    Parameters
    ----------
    message, solver, **details
        As ``SolveError``.
    """

    reason = "singular"


class IllConditionedError(SolveError):
    """The system is regular but too ill-conditioned to solve: ``condition`` is the 1-norm estimate.

    Parameters
    ----------
    message, solver, **details
        As ``SolveError``.
    """

    reason = "ill-conditioned"


class UnstableError(SolveError):
    """The state is mechanically unstable: ``eigenvalue`` < 0 of the symmetric part, ``nodes`` of its mode.

    Parameters
    ----------
    message, solver, **details
        As ``SolveError``.
    """

    reason = "unstable"


class UnreachableError(SolveError):
    """A calibration's target lies outside the measured ``reachable`` range (lo, hi).

    Parameters
    ----------
    message, solver, **details
        As ``SolveError``.
    """

    reason = "unreachable"


class NotConvergedError(SolveError):
    """The iterative solve failed and the system is too large for the direct fallback.

    Parameters
    ----------
    message, solver, **details
        As ``SolveError``.
    """

    reason = "not converged"


def check_solver(solver):
    """The solver's canonical name; ValueError unless one of SOLVERS (or an alias)."""
    solver = ALIASES.get(solver, solver)
    if solver not in SOLVERS:
        raise ValueError(f"solver={solver!r}; choose one of {SOLVERS}")
    return solver


@dataclass
class Answer:
    """Which solver answered (``solver``), its Krylov ``iterations``, the worst relative ``residual``, ``seconds``."""

    solver: str
    iterations: int = 0
    residual: float = 0.0
    seconds: float = 0.0
    fallback: str = ""  # why the iterative solve gave way to the direct one ("" if it did not)


def _dofs(free_f):
    return (3 * np.asarray(free_f, np.int64)[:, None] + np.arange(3)).ravel()


def assembled(lin, free_f, P_f33, shift=0.0):
    """A = P (H + shift I) P + (I - P) on the free nodes (3F x 3F CSC): regular on the forbidden directions,
    so A x = P b has its solution in the allowed displacements."""
    dofs = _dofs(free_f)
    H = lin.hessian()[dofs][:, dofs]
    P = sp.block_diag(list(P_f33), format="csr") if len(free_f) else sp.csr_matrix((0, 0))
    eye = sp.identity(len(dofs), format="csr")
    return (P @ (H + shift * eye) @ P + (eye - P)).tocsc()


def _nodes_of(v_m, free_f):
    """The free nodes carrying the most of the vector v_m (3F), largest first."""
    amplitude_f = np.linalg.norm(np.asarray(v_m).reshape(-1, 3), axis=1)
    order = np.argsort(-amplitude_f)[:NAMED]
    return np.asarray(free_f)[order[amplitude_f[order] > 0.1 * amplitude_f.max()]].tolist()


def null_mode(A):
    """The near-null vector of A (inverse iteration on A + sigma I, sigma = 1e-9 of its mean diagonal) and |A v|."""
    scale = float(np.abs(A.diagonal()).mean()) or 1.0
    lu = spla.splu((A + 1e-9 * scale * sp.identity(A.shape[0], format="csc")).tocsc(), permc_spec="MMD_AT_PLUS_A")
    v = np.random.default_rng(0).standard_normal(A.shape[0])
    for _ in range(4):
        v = lu.solve(v)
        v /= np.linalg.norm(v)
    return v, float(np.linalg.norm(A @ v))


def condition_1norm(A, lu=None):
    """The 1-norm condition estimate onenormest(A) onenormest(A^-1) (inf if A is exactly singular)."""
    try:
        lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A") if lu is None else lu
    except RuntimeError:
        return np.inf
    inverse = spla.LinearOperator(A.shape, matvec=lu.solve, rmatvec=lambda y: lu.solve(y, trans="T"), dtype=float)
    return float(spla.onenormest(A) * spla.onenormest(inverse))


def smallest_symmetric_eigenvalue(A):
    """(lambda_min, its eigenvector) of the symmetric part (A + A^T) / 2 (dense below 1,500 unknowns, else ARPACK,
    at most 2,000 restarts; NaN when it does not converge)."""
    S = 0.5 * (A + A.T)
    if S.shape[0] <= 1500:
        w, V = np.linalg.eigh(S.toarray())
        return float(w[0]), V[:, 0]
    try:
        w, V = spla.eigsh(S.tocsc(), k=1, which="SA", tol=1e-6, maxiter=2000)
    except spla.ArpackNoConvergence as error:  # no converged Ritz value: not measured
        if not len(error.eigenvalues):
            return np.nan, np.zeros(S.shape[0])
        w, V = error.eigenvalues, error.eigenvectors
    return float(w[0]), V[:, 0]


def singular_error(A, free_f, what, solver="direct"):
    """The SingularError of a factorisation that met an exactly singular pivot, with its null mode's nodes."""
    mode, size = null_mode(A)
    nodes = _nodes_of(mode, free_f)
    return SingularError(f"{what} is singular (the LU factorisation met a zero pivot; |A v| = {size:.2g} for the unit "
                         f"null mode v): a floppy mode on the node(s) {nodes}; hold or remove them", solver,
                         nodes=nodes, mode=mode.reshape(-1, 3))


def direct_solve(A, b_jm, free_f, what, rtol, symmetric=False):
    """(x_jm, residual): A x = b for every row of b_jm (LU, one step of iterative refinement; ``symmetric``:
    SuperLU's symmetric mode); SolveError when there is none."""
    options = dict(options=dict(SymmetricMode=True), diag_pivot_thresh=0.01) if symmetric else {}
    try:  # minimum degree on A^T + A: less fill than COLAMD for these near-symmetric patterns
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", **options)
    except RuntimeError:  # "Factor is exactly singular"
        raise singular_error(A, free_f, what) from None
    b_mj = np.ascontiguousarray(np.atleast_2d(b_jm).T)
    x_mj = lu.solve(b_mj)
    x_mj += lu.solve(b_mj - A @ x_mj)  # one refinement step
    norm_j = np.maximum(np.linalg.norm(b_mj, axis=0), 1e-300)
    residual = float(np.max(np.linalg.norm(A @ x_mj - b_mj, axis=0) / norm_j)) if b_mj.size else 0.0
    if not (np.all(np.isfinite(x_mj)) and residual <= max(1e3 * rtol, 1e-8)):
        condition = condition_1norm(A, lu)
        if not np.isfinite(condition):
            raise singular_error(A, free_f, what)
        raise IllConditionedError(f"{what} is ill-conditioned: 1-norm condition estimate {condition:.3g} (limit "
                                  f"{CONDITION_LIMIT:.0e}); the direct solve reached relative residual {residual:.3g}",
                                  "direct", condition=condition, residual=residual)
    return x_mj.T, residual


def diagnose(A, free_f, cause=None):
    """(reason, sentence): why a state admits no Newton step, measured on its constrained Jacobian A
    (``assembled``): "unstable" when the symmetric part has a negative eigenvalue (its mode's nodes
    named), else the linear solve's own failure (``cause``, a SolveError), else "no decrease"."""
    smallest, mode_m = smallest_symmetric_eigenvalue(A)
    if smallest < -1e-10 * float(np.abs(A.diagonal()).max()):
        return "unstable", (f"the state is mechanically unstable: the symmetric part of the constrained Jacobian has "
                            f"the eigenvalue {smallest:.4g} eV/Å^2, its mode largest on the nodes "
                            f"{_nodes_of(mode_m, free_f)} (for D != 0 it can be indefinite at a stable equilibrium "
                            "near nu = 0.5: compare with FIRE)")
    if cause is not None:
        return cause.reason, f"the linear solve failed here ({cause.reason}) and the state is not unstable"
    return "no decrease", (f"the symmetric part of the Jacobian is positive definite here (smallest eigenvalue "
                           f"{smallest:.4g} eV/Å^2): the forces are too far from linear for the steps tried")


def solve_system(lin, free_f, P_f33, b_jf3, rtol, solver="auto", *, shift=0.0, maxiter=None,
                 preconditioner="jacobi", positions_n3=None, cache=None, direct_first=False, max_residual=0.5,
                 what="the Jacobian"):
    """Solve P (H + shift I) P x = b for each right-hand side b_jf3[j] (F, 3) by the policy (module docstring).

    Parameters
    ----------
    lin : Linearisation
        H at the state.
    free_f, P_f33 : array
        The free nodes and their projectors onto the allowed displacements.
    b_jf3 : array (J, F, 3)
        Right-hand sides (projected).
    rtol : float
        Relative residual of the iterative solve.
    solver : {"auto", "iterative", "direct"}
    shift, maxiter, preconditioner, positions_n3, cache
        Passed to ``krylov.solve_newton_system`` (maxiter default 20 F).
    direct_first : bool
        "auto" starts with the direct solve (where it pays and fits DIRECT_MAX_UNKNOWNS).
    max_residual : float
        An iterative answer with a larger relative residual is a failure (the direct solve: 1e3 rtol).
    what : str
        The system's name in messages.

    Returns
    -------
    (x_jf3, Answer).  SolveError (its ``reason``) when no solver answers.
    """
    solver = check_solver(solver)
    t0 = time.perf_counter()
    b_jf3 = np.asarray(b_jf3, dtype=np.float64)
    m = b_jf3[0].size if len(b_jf3) else 0
    fits = m <= DIRECT_MAX_UNKNOWNS
    x_jf3 = np.zeros_like(b_jf3)
    answer = Answer("iterative")
    if solver == "iterative" or (solver == "auto" and not (direct_first and fits)):
        failure = None
        maxiter = 20 * len(free_f) if maxiter is None else maxiter
        for j, b_f3 in enumerate(b_jf3):
            if not np.any(b_f3):
                continue
            try:
                x_jf3[j], iterations, residual, failure = solve_newton_system(
                    lin, free_f, P_f33, b_f3, rtol, maxiter, shift, preconditioner, positions_n3, cache)
            except SingularBlockError as error:
                failure = str(error)
            else:
                if failure is None and not residual <= max_residual:
                    failure = f"relative residual {residual:.3g} after {iterations} iterations"
            if failure is not None:
                break
            answer.iterations += iterations
            answer.residual = max(answer.residual, residual)
        if failure is None:
            answer.seconds = time.perf_counter() - t0
            return x_jf3, answer
        if solver == "iterative" or not fits:
            limit = "" if solver == "iterative" else (f"; {m} unknowns exceed the direct solve's limit "
                                                      f"DIRECT_MAX_UNKNOWNS = {DIRECT_MAX_UNKNOWNS}")
            raise NotConvergedError(f"the iterative solve of {what} failed: {failure}{limit}; solver='direct' "
                                    "factorises it", "iterative", failure=failure)
        answer.fallback = failure
    A = assembled(lin, free_f, P_f33, shift)
    x_jm, residual = direct_solve(A, b_jf3.reshape(len(b_jf3), -1), free_f, what, rtol, lin.D == 0.0)
    answer.solver, answer.residual = "direct", residual
    answer.seconds = time.perf_counter() - t0
    return x_jm.reshape(b_jf3.shape), answer
