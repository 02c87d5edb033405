"""Static equilibrium: Newton's method on the analytic Jacobian, as an ASE optimizer.

Each MSMNewton step solves H dx = f (H = -df/dx from ``jacobian.Linearisation``,
never formed) on the displacements the constraints allow (``krylov``: conjugate
gradients for D = 0, where H is symmetric, BiCGSTAB otherwise, Section 3).  The
linear tolerance follows Eisenstat and Walker (inexact Newton, quadratic convergence
near the solution), and the step is backtracked until the constrained force norm
decreases (there is no energy to line-search on when D != 0).  See docs/solvers.md.
"""
import numpy as np
from ase import Atoms
from ase.constraints import FixAtoms, FixCartesian, FixedLine, FixedPlane
from ase.optimize.optimize import Optimizer

from ..base.checks import plain
from ..kernel.calculator import MSMCalculator, SpringCollapseError
from ..kernel.jacobian import Linearisation
from .krylov import PRECONDITIONERS, SingularBlockError, solve_newton_system
from .krylov import norm as _norm

SUPPORTED = (FixAtoms, FixCartesian, FixedPlane, FixedLine)


class ConvergenceError(RuntimeError):
    """MSMNewton cannot reach equilibrium: floppy or singular Jacobian, non-finite values, no decrease."""


def _removed_directions(constraint):
    """Unit vectors of the displacements ``constraint`` forbids (k, 3)."""
    if isinstance(constraint, FixCartesian):
        return np.eye(3)[constraint.mask]
    if isinstance(constraint, FixedPlane):
        return constraint.dir[None, :]
    return np.linalg.svd(constraint.dir[None, :])[2][1:]  # FixedLine: the plane normal to the line


def allowed_projectors(atoms):
    """Per-node orthogonal projectors (N, 3, 3) onto the displacements atoms' constraints allow.

    Constraints on the same node combine by intersecting their allowed subspaces.
    """
    P_n33 = np.tile(np.eye(3), (len(atoms), 1, 1))
    for constraint in atoms.constraints:
        if not isinstance(constraint, SUPPORTED):
            names = ", ".join(c.__name__ for c in SUPPORTED)
            raise ValueError(f"MSMNewton supports the constraints {names}; got {constraint!r}")
        index = np.unique(constraint.index)
        if isinstance(constraint, FixAtoms):
            P_n33[index] = 0.0
            continue
        for r in _removed_directions(constraint):
            q_k3 = P_n33[index] @ r  # r's part inside the allowed subspace
            qq_k = np.einsum("ki,ki->k", q_k3, q_k3)
            cut = qq_k > 1e-12
            P_n33[index[cut]] -= q_k3[cut, :, None] * q_k3[cut, None, :] / qq_k[cut, None, None]
    return P_n33


def curvature_scale(atoms) -> float:
    """Mean diagonal of H = -df/dx over the coordinates atoms' constraints leave free (eV/Å^2).

    A good ``alpha`` (initial Hessian) for ASE's BFGS and LBFGS: their default 70 is
    several times too soft for stiff networks (K = 100, nu <= 0.25), and LBFGS then
    diverges.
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

    Raises ConvergenceError (with the reason) when a free node's springs do not hold
    it in all its allowed directions, on non-finite forces, when no step lowers the
    forces even at the largest shift, or after ``patience`` steps in a row lost in
    the rounding of the positions (a tolerance below the floor of the forces).
    """

    def __init__(self, atoms, logfile="-", trajectory=None, append_trajectory=False, maxstep=None,
                 max_retries=10, max_linear_iterations=2000, patience=10, preconditioner="auto", **kwargs):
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

    def step(self):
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
            raise ConvergenceError(f"the forces are not finite at step {self.nsteps}")
        lin = Linearisation(x_n3, calc.arrays, S_p, L_p, _springs_of(free, calc.arrays), calc.spring_cell(atoms))
        if self._held is None or not np.array_equal(self._held, P_n33):
            _check_held(lin, free, P_f33)
            self._held = P_n33
        rtol = self._forcing(norm)
        for _ in range(self.max_retries + 1):
            tried = self.shift
            try:
                dx_f3, iterations, _, failure = solve_newton_system(
                    lin, free, P_f33, f_f3, rtol, self.max_linear_iterations, tried, self.preconditioner, x_n3,
                    self._multigrid)
            except SingularBlockError as error:
                raise ConvergenceError(f"the network is floppy: {error} (springs of zero stiffness?)") from None
            self.linear_iterations += iterations
            if failure is None:
                new_norm = self._try_step(x_n3, free, dx_f3, P_f33, norm)
                if new_norm is not None:
                    self._check_progress(new_norm, np.abs(atoms.positions - x_n3).max(), x_n3)
                    return
                failure = "no step along it lowered the forces"
            if self._first_shift is None:
                self._first_shift = 0.1 * _mean_trace(P_f33, lin.direction_tensors(lin.kd_p)[free])
            self.shift = max(10.0 * self.shift, self._first_shift)
        atoms.set_positions(x_n3)
        raise ConvergenceError(
            f"no step lowers the force norm {norm:.3g} at step {self.nsteps}, even with the shift "
            f"s = {tried:.3g} eV/Å^2 (last try: {failure}); the Jacobian is singular or indefinite here "
            f"(a floppy mode or a mechanical instability)")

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
                f"ask for a larger fmax")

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
            f"fix these nodes or remove them")

