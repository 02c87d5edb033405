"""Static equilibrium: Newton's method on the analytic Jacobian, as an ASE optimizer.

Each MSMNewton step solves H dx = f (H = -df/dx from ``jacobian.Linearisation``,
never formed) on the displacements the constraints allow (``krylov``: conjugate
gradients for D = 0, where H is symmetric, BiCGSTAB otherwise, Section 3).  The
linear tolerance follows Eisenstat and Walker (inexact Newton, quadratic convergence
near the solution), and the step is backtracked until the constrained force norm
decreases (there is no energy to line-search on when D != 0).  See docs/solvers.md.
"""
import warnings

import numpy as np
from ase import Atoms
from ase.optimize.optimize import Optimizer

from ..base.checks import plain
from ..kernel.calculator import MSMCalculator, SpringCollapseError
from ..kernel.jacobian import Linearisation
from .constraints import SUPPORTED, allowed_projectors  # noqa: F401  (allowed_projectors: public here too)
from .guards import inverted_springs
from .krylov import PRECONDITIONERS
from .krylov import norm as _norm
from .policy import (
    DIRECT_MAX_UNKNOWNS,
    SolveError,
    assembled,
    check_solver,
    diagnose,
    solve_system,
)


class FoldedSpringsWarning(RuntimeWarning):
    """An unconverged MSMNewton run stopped with springs turned inside out."""


class ConvergenceError(RuntimeError):
    """MSMNewton cannot reach equilibrium: floppy or singular Jacobian, non-finite values, no decrease.

    ``reason``: "singular", "ill-conditioned", "unstable", "not converged" (``policy``) or
    "floppy", "not finite", "no progress"; ``cause``: the linear solve's SolveError, if any;
    ``left_at``: "best" (the atoms hold the state of lowest force norm found) or "start"
    (restored to the run's start, because the best one had folded springs), None when the
    error came before any step; ``folded_p``: the springs turned inside out (relative to the
    run's start) at the state where the run gave up.

    Parameters
    ----------
    message : str
        The reason, naming the node or the step where it was found.
    reason : str
        One of the reasons above ("failed" when none is known).
    cause : SolveError, optional
        The linear solve's error behind it.
    """

    def __init__(self, message, reason="failed", cause=None):
        super().__init__(message)
        self.reason, self.cause = reason, cause
        self.left_at, self.folded_p = None, np.zeros(0, dtype=np.int64)


def curvature_scale(atoms) -> float:
    """Mean diagonal of H = -df/dx over the coordinates atoms' constraints leave free (eV/Å^2).

    A good ``alpha`` (initial Hessian) for ASE's BFGS and LBFGS: their default 70 is
    several times too soft for stiff networks (K = 100, nu <= 0.25), and LBFGS then
    diverges.

    Parameters
    ----------
    atoms : ase.Atoms
        With an MSMCalculator; its constraints (FixAtoms, FixCartesian, FixedPlane,
        FixedLine) decide which coordinates count.

    Returns
    -------
    float
        The mean curvature, eV/Å^2.

    Raises
    ------
    ValueError
        When the constraints leave no coordinate free or are not supported.
    """
    calc = atoms.calc
    S_p, L_p = calc.spring_tensions(atoms)
    P_n33 = allowed_projectors(atoms)
    if np.einsum("nii->", P_n33) < 0.5:
        raise ValueError("the constraints leave no coordinate free")
    return _mean_trace(P_n33, Linearisation(atoms.positions, calc.arrays, S_p, L_p,
                                                    cell=calc.spring_cell(atoms)).block_diagonal())


class MSMNewton(Optimizer):
    """Newton's method with the analytic Jacobian of MSMCalculator, as an ASE Optimizer.

    ``atoms.calc`` must be an MSMCalculator.  Supports the constraints FixAtoms,
    FixCartesian, FixedPlane and FixedLine (others: ValueError).  ``maxstep`` (Å)
    caps the largest node displacement of a step (default 0.3 of the mean rest
    length, so the method is scale-free); ``max_linear_iterations`` bounds each
    Krylov solve.  ``run(fmax=...)``, ``attach``, ``trajectory=``, ``logfile=``,
    ``nsteps`` behave as for any ASE optimizer; ``linear_iterations`` counts the
    Krylov iterations so far.  ``preconditioner``: "jacobi" (node blocks, compiled),
    "amg" (pyamg smoothed aggregation, ``ase_msm.static.multigrid``; 30x fewer iterations at
    12M springs but 1.5x the time and 3.5x the memory here) or "auto" (block Jacobi below krylov.AMG_MIN_FREE_NODES).

    A Newton step is backtracked (1, 1/2, 1/4) until the constrained force norm drops
    by the Armijo factor.  When that fails, or the linear solve does (for D = 0 also
    when CG meets negative curvature, so saddles are left rather than converged to),
    the step becomes pseudo-transient: (H + s I) dx = f, an implicit Euler step of
    the overdamped flow dx/dt = f with dt = 1/s.  s starts at 0.1 of the mean spring
    stiffness per coordinate (the diagonal of B^T K B), grows tenfold
    while steps fail (up to ``max_retries`` times) and shrinks with the force norm
    (switched evolution relaxation, at least halving per accepted step) back to pure
    Newton.  ``shift`` is the current s.  For
    D != 0 there is no such curvature test (the symmetric part of a stable Jacobian
    can be indefinite near nu = 0.5), so after large deformations the equilibrium
    found may be unstable: compare with FIRE there.

    ``solver``: "auto" (Krylov, and the sparse LU when it fails and the system fits
    ``policy.DIRECT_MAX_UNKNOWNS``), "iterative" or "direct" (``ase_msm.static.policy``);
    ``solvers`` counts the steps each answered.  After a ConvergenceError the atoms hold the
    best state found (lowest force norm at a step's start) if it has no spring folded relative
    to the start, else the start (``error.left_at``; ``error.folded_p`` the folded springs);
    a run out of steps returns False and warns (FoldedSpringsWarning) if springs are folded.

    Raises ConvergenceError (with the reason) when a free node's springs do not hold
    it in all its allowed directions, on non-finite forces, when no step lowers the
    forces even at the largest shift, or after ``patience`` steps in a row lost in
    the rounding of the positions (a tolerance below the floor of the forces).

    Parameters
    ----------
    atoms : ase.Atoms
        With an MSMCalculator attached (N nodes).
    logfile : str, file or None
        ASE's log: '-' for standard output, None for none.
    trajectory : str or None
        ASE trajectory file of the steps.
    append_trajectory : bool
        Append to an existing trajectory.
    maxstep : float, optional
        Largest node displacement per step, Å (default 0.3 of the mean rest length).
    max_retries : int
        How many times the pseudo-transient shift may grow tenfold in one step.
    max_linear_iterations : int
        Krylov iterations allowed per linear solve.
    patience : int
        Steps in a row lost in the rounding of the positions before ConvergenceError.
    preconditioner : {"auto", "jacobi", "amg"}
        The Krylov preconditioner (above).
    solver : {"auto", "iterative", "direct"}
        The solve policy of each Newton step (``ase_msm.static.policy``, above).
    **kwargs
        Passed on to ``ase.optimize.Optimizer``.

    Raises
    ------
    ValueError
        Without an MSMCalculator, for maxstep not positive, an unknown preconditioner
        or an unsupported constraint.
    ConvergenceError
        From ``run``, as described above.
    """

    def __init__(self, atoms, logfile="-", trajectory=None, append_trajectory=False, maxstep=None,
                 max_retries=10, max_linear_iterations=2000, patience=10, preconditioner="auto", solver="auto",
                 **kwargs):
        if not isinstance(atoms, Atoms):  # a cell filter (FrechetCellFilter, ...) or another wrapper
            raise TypeError(f"MSMNewton takes the Atoms themselves, not a {type(atoms).__name__}: it relaxes the node "
                            "positions at a fixed cell. To relax the cell too, run FIRE(FrechetCellFilter(atoms)) or "
                            "LBFGS(FrechetCellFilter(atoms), alpha=curvature_scale(atoms)); use MSMNewton(atoms) "
                            "for the positions at the cell you set")
        if not isinstance(getattr(atoms, "calc", None), MSMCalculator):
            raise ValueError(f"MSMNewton needs ase.Atoms with an MSMCalculator attached; got {atoms!r}")
        if maxstep is None:
            rest_length_p = atoms.calc.springs.rest_length_p
            maxstep = 0.3 * float(np.mean(rest_length_p)) if len(rest_length_p) else 0.2
        if not (np.isfinite(maxstep) and maxstep > 0):
            raise ValueError(f"maxstep={plain(maxstep)} must be a finite positive number")
        self.maxstep = float(maxstep)
        self.max_retries = int(max_retries)
        self.max_linear_iterations = int(max_linear_iterations)
        self.patience = int(patience)
        if preconditioner not in PRECONDITIONERS:
            raise ValueError(f"preconditioner={preconditioner!r}; choose one of {PRECONDITIONERS}")
        self.preconditioner = preconditioner
        self.solver = check_solver(solver)
        allowed_projectors(atoms)  # unsupported constraints fail here already
        super().__init__(atoms, restart=None, logfile=logfile, trajectory=trajectory,
                         append_trajectory=append_trajectory, **kwargs)

    def initialize(self):
        self.linear_iterations = 0
        self.shift = 0.0
        self._first_shift = None  # set at the first failed Newton step
        self._last_norm = None
        self._best_norm, self._stalled = np.inf, 0
        self._multigrid = {}  # the multigrid hierarchy, kept across steps (krylov.solve_newton_system)
        self._held = None  # the projectors for which the network was checked to hold every free node
        self._start = self._best = None  # the run's first positions; (positions, force norm, step) of the best state
        self.solvers = {"iterative": 0, "direct": 0}  # the linear solves each solver answered

    def run(self, fmax=0.05, steps=100_000_000):
        """ASE's ``run``; a run that ends unconverged with springs folded relative to its start (the atoms stay
        where it stopped, so that ``run`` can go on) warns with FoldedSpringsWarning naming them (``folded_p``)."""
        converged = super().run(fmax=fmax, steps=steps)
        self.folded_p = np.zeros(0, dtype=np.int64)
        if not converged and self._start is not None:
            cell = self.atoms.calc.spring_cell(self.atoms)
            self.folded_p = np.flatnonzero(inverted_springs(self.atoms.calc.springs, self._start, self.atoms.positions,
                                                            cell, cell))
            if self.folded_p.size:
                warnings.warn(f"MSMNewton stopped unconverged after {self.nsteps} steps with {self.folded_p.size} "
                              f"spring(s) folded (turned inside out relative to the run's start): "
                              f"{self.folded_p[:10].tolist()}{' ...' if self.folded_p.size > 10 else ''}",
                              FoldedSpringsWarning, stacklevel=2)
        return converged

    def step(self):
        """One Newton step (``_step``); on a ConvergenceError the atoms are left clean (``_leave_clean``)."""
        if self._start is None:
            self._start = self.atoms.get_positions()
        try:
            self._step()
        except ConvergenceError as error:
            self._leave_clean(error)
            raise

    def _leave_clean(self, error):
        """Count the springs folded (relative to the run's start) where the run gave up, then leave the atoms at
        the best state found when it has none folded, else at the start; say which in ``error``."""
        atoms, springs = self.atoms, self.atoms.calc.springs
        cell = self.atoms.calc.spring_cell(atoms)
        folded_p = np.flatnonzero(inverted_springs(springs, self._start, atoms.positions, cell, cell))
        best_x, best_norm, best_step = self._best if self._best is not None else (self._start, np.inf, 0)
        clean = best_step > 0 and not inverted_springs(springs, self._start, best_x, cell, cell).any()
        atoms.set_positions(best_x if clean else self._start)
        error.left_at, error.folded_p = ("best" if clean else "start"), folded_p
        folded = "" if not folded_p.size else (
            f"; {folded_p.size} spring(s) folded (turned inside out relative to the run's start) there: "
            f"{folded_p[:10].tolist()}{' ...' if folded_p.size > 10 else ''}")
        where = (f"the best state found (force norm {best_norm:.3g} at step {best_step})" if clean else
                 "the start of the run" + (" (the best state found had folded springs)" if best_step > 0 else ""))
        error.args = (f"{error.args[0]}{folded}; the atoms are left at {where}",)

    def _step(self):
        atoms, calc = self.atoms, self.atoms.calc
        P_n33 = allowed_projectors(atoms)
        free = np.flatnonzero(np.einsum("nii->n", P_n33) > 0.5)
        if free.size == 0:
            return
        P_f33 = P_n33[free]
        x_n3 = atoms.get_positions()
        S_p, L_p = calc.spring_tensions(atoms)
        f_f3 = _project(P_f33, calc.get_forces(atoms)[free])
        norm = _norm(f_f3)
        if not np.isfinite(norm):
            raise ConvergenceError(f"the forces are not finite at step {self.nsteps}", "not finite")
        if self._best is None or norm < self._best[1]:
            self._best = (x_n3, norm, self.nsteps)
        lin = Linearisation(x_n3, calc.arrays, S_p, L_p, _springs_of(free, calc.arrays), calc.spring_cell(atoms))
        if self._held is None or not np.array_equal(self._held, P_n33):
            _check_held(lin, free, P_f33)
            self._held = P_n33
        rtol = self._forcing(norm)
        cause = None
        for _ in range(self.max_retries + 1):
            tried = self.shift
            try:
                dx_jf3, answer = solve_system(lin, free, P_f33, f_f3[None], rtol, self.solver, shift=tried,
                                              maxiter=self.max_linear_iterations, preconditioner=self.preconditioner,
                                              positions_n3=x_n3, cache=self._multigrid)
            except SolveError as error:  # a larger shift regularises: try it
                cause, failure = error, str(error)
            else:
                dx_f3, failure = dx_jf3[0], None
                self.linear_iterations += answer.iterations
                self.solvers[answer.solver] += 1
                new_norm = self._try_step(x_n3, free, dx_f3, P_f33, norm)
                if new_norm is not None:
                    self._check_progress(new_norm, np.abs(atoms.positions - x_n3).max(), x_n3)
                    return
                failure = "no step along it lowered the forces"
            if self._first_shift is None:
                self._first_shift = 0.1 * _mean_trace(P_f33, lin.direction_tensors(lin.kd_p)[free])
            self.shift = max(10.0 * self.shift, self._first_shift)
        atoms.set_positions(x_n3)
        reason, why = _diagnose(lin, free, P_f33, cause)
        raise ConvergenceError(
            f"no step lowers the force norm {norm:.3g} at step {self.nsteps}, even with the shift "
            f"s = {tried:.3g} eV/Å^2 (last try: {failure}); {why}", reason, cause)

    def _forcing(self, norm):
        """Relative linear tolerance: Eisenstat-Walker choice 2, floored near the target."""
        eta = 1e-2 if self._last_norm is None else min(1e-2, 0.9 * (norm / self._last_norm) ** 2)
        self._last_norm = norm
        if self.fmax is not None:
            eta = max(eta, min(1e-2, 0.2 * self.fmax / norm))
        return max(eta, 1e-14)

    def _check_progress(self, norm, step, x_n3):
        """ConvergenceError after ``patience`` steps in a row lost in the rounding of the positions.

        Such a step moves no node by more than 1000 ulps of the largest coordinate and
        does not lower the best force norm by 0.1 %: the tolerance is below the
        rounding floor of the forces.
        """
        if norm < (1.0 - 1e-3) * self._best_norm or step > 1e3 * np.finfo(float).eps * np.abs(x_n3).max():
            self._best_norm, self._stalled = min(norm, self._best_norm), 0
            return
        self._stalled += 1
        if self._stalled >= self.patience:
            raise ConvergenceError(
                f"no progress in {self.patience} steps: the force norm stays above {self._best_norm:.3g} with steps "
                f"of at most {step:.2g} Å, the rounding floor of the forces at positions up to {np.abs(x_n3).max():.3g} Å; "
                f"ask for a larger fmax", "no progress")

    def _try_step(self, x_n3, free, dx_f3, P_f33, norm0):
        """Move along dx_f3 if that lowers the forces enough; the new force norm, or None.

        Newton (shift 0): backtrack 1, 1/2, 1/4 with the Armijo test on the constrained
        force norm.  Shifted: one step, kept if the norm at most doubles; the shift then
        scales with the norm and returns to 0 once negligible.
        """
        atoms, calc = self.atoms, self.atoms.calc
        longest = np.linalg.norm(dx_f3, axis=1).max()
        alpha = min(1.0, self.maxstep / longest) if longest > 0 else 1.0
        for _ in range(3 if self.shift == 0.0 else 1):
            x = x_n3.copy()
            x[free] += alpha * dx_f3
            atoms.set_positions(x)  # applies the constraints: fixed coordinates stay bitwise
            try:
                norm = _norm(_project(P_f33, calc.get_forces(atoms)[free]))
            except SpringCollapseError:
                norm = np.inf
            if self.shift == 0.0 and norm <= (1.0 - 1e-4 * alpha) * norm0:
                return norm
            if self.shift > 0.0 and norm < 2.0 * norm0:
                self.shift *= norm / norm0
                if self.shift < 1e-6 * self._first_shift:
                    self.shift = 0.0
                return norm
            alpha *= 0.5
        atoms.set_positions(x_n3)
        return None


def _diagnose(lin, free, P_f33, cause):
    """(reason, sentence): why no step helped, measured on the constrained Jacobian (``policy.diagnose``)."""
    if 3 * len(free) > DIRECT_MAX_UNKNOWNS:
        return ("not converged" if cause is None else cause.reason,
                f"the Jacobian ({3 * len(free)} unknowns) is too large to diagnose here (guards.condition_estimate)")
    return diagnose(assembled(lin, free, P_f33), free, cause)


def _springs_of(free, arrays):
    """Mask of the springs that touch a free node, or None (all springs) when it would keep most:
    a spring between two fixed nodes adds nothing to the free block, so keeping it is exact and
    spares the copies of the per-spring arrays (memory at scale)."""
    touches = np.zeros(arrays.n_nodes, bool)
    touches[free] = True
    select_p = touches[arrays.a_p] | touches[arrays.b_p]
    return None if np.count_nonzero(select_p) > 0.75 * select_p.size else select_p


def _project(P_f33, v_f3):
    return np.einsum("fij,fj->fi", P_f33, v_f3)


def _mean_trace(P_f33, H_f33):
    """Mean diagonal of P H P over the allowed coordinates."""
    return float(np.einsum("fij,fji->", P_f33, H_f33) / np.einsum("fii->", P_f33))


def _check_held(lin, free, P_f33):
    """Raise ConvergenceError if some free node's springs do not span its allowed directions."""
    T_f33 = P_f33 @ lin.direction_tensors()[free] @ P_f33
    scale = np.maximum(np.einsum("fii->f", T_f33), 1e-300)
    held_f = np.sum(np.linalg.eigvalsh(T_f33) > 1e-8 * scale[:, None], axis=1)
    allowed_f = np.rint(np.einsum("fii->f", P_f33)).astype(int)
    loose = np.flatnonzero(held_f < allowed_f)
    if loose.size:
        f = loose[0]
        n = int(free[f])
        degree = int(np.count_nonzero((lin.a_p == n) | (lin.b_p == n)))
        raise ConvergenceError(
            f"the network is floppy: node {n} may move in {allowed_f[f]} direction(s) but its {degree} spring(s) "
            f"hold it in only {held_f[f]} ({loose.size} such node(s): {free[loose[:10]].tolist()}); "
            f"fix these nodes or remove them", "floppy")

