"""What every quasi-static breaking run shares: relax, read load ratios, break, detach pieces.

``BreakingRun`` holds the specimen (its own copy of the atoms on a ``kernel.breakable``
BreakingCalculator), the held nodes, the strengths, and the break bookkeeping: ``relax_free``
(MSMNewton from the current state to ``fmax``), ``ratios`` (load / strength of the active
springs), ``record`` (history rows, then the springs taken out) and ``detach`` (fragments and
loose nodes held and their springs taken out: ``topology``).  The loads are the subclasses':
``driver.FractureRun`` moves grips, ``shrinkage.ShrinkageRun`` shrinks rest lengths behind a
moving front.  A subclass sets ``level()`` (the control value written in each row: a grip
displacement or force, a front position), ``load`` (the row's load) and ``carries(label_n)``
(False once the run's load path is cut).
"""
import numpy as np
from ase.constraints import FixAtoms

from ...kernel.breakable import BreakingCalculator
from ...static.newton import ConvergenceError, MSMNewton, allowed_projectors
from .loading import FractureError
from .topology import components, fragments, loose_nodes


class BreakingRun:
    """The shared state of a quasi-static breaking run (module docstring).

    Parameters
    ----------
    atoms : ase.Atoms
        The specimen at rest (copied; its constraints are replaced by the run's).
    springs, strengths, D
        The table, its ``model.strengths.Strengths``, the dispersion.
    held_n : bool array
        Nodes held in place (grips, base, substrate).
    constraints : list
        More ase constraints (FixedLine, ...).
    max_breaks : int or None
        The break budget (None: every spring).
    fmax : float or None
        MSMNewton's force tolerance (None: 1e-10 of the mean k L0).
    history : HistoryFile or None
        Rows are appended as they happen.
    on_state : callable or None
        Called as ``on_state(run)`` after every relaxed state (trajectory frames).
    """

    def __init__(self, atoms, springs, strengths, D, held_n, constraints=(), max_breaks=None, fmax=None,
                 history=None, on_state=None, max_newton_steps=200):
        strengths.check_table(springs)
        if max_breaks is not None and int(max_breaks) < 1:
            raise FractureError(f"max_breaks={max_breaks!r} must be at least 1")
        self.atoms = atoms.copy()
        self.atoms.calc = BreakingCalculator(springs, D=D)
        self.springs, self.strengths = springs, strengths
        self.max_breaks = len(springs) if max_breaks is None else int(max_breaks)
        self.max_newton_steps = int(max_newton_steps)
        self.reference_n3 = self.atoms.positions.copy()
        self.fmax = 1e-10 * float(np.mean(springs.stiffness_p * springs.rest_length_p)) if fmax is None else fmax
        self.history, self.on_state = history, on_state
        self.held_n = np.asarray(held_n, bool)
        self.extra_constraints = list(constraints)
        self.out_n = np.zeros(len(atoms), bool)
        self.load = 0.0
        self.rows, self.fragment_sizes, self.broken = [], [], []
        self.avalanche = -1
        self.relaxations = self.newton_steps = 0
        self._constrain()

    @property
    def calc(self) -> BreakingCalculator:
        return self.atoms.calc

    def level(self) -> float:
        """The control value applied now (the subclass's)."""
        raise NotImplementedError

    def carries(self, label_n) -> bool:
        """False once the load path is cut (``label_n``: the components of the survivors)."""
        raise NotImplementedError

    def _constrain(self):
        self.atoms.set_constraint([FixAtoms(mask=self.held_n | self.out_n), *self.extra_constraints])

    def free_n(self) -> np.ndarray:
        return ~(self.held_n | self.out_n)

    def relax_free(self):
        """MSMNewton from the current positions to ``fmax``; ConvergenceError if it does not get there."""
        if self.free_n().any():
            optimizer = MSMNewton(self.atoms, logfile=None)
            optimizer.run(fmax=self.fmax, steps=self.max_newton_steps)
            self.newton_steps += optimizer.nsteps
            if not optimizer.converged():
                raise ConvergenceError(f"MSMNewton did not reach fmax={self.fmax:.3g} in {self.max_newton_steps} steps")
        self.relaxations += 1

    def ratios(self):
        """Load ratios of the active springs (slot order)."""
        arrays = self.calc.arrays
        S_p, L_p = self.calc.spring_tensions(self.atoms)
        return self.strengths.load_ratio(S_p, L_p, arrays.L0_p, self.strengths.threshold_p[arrays.active_table])

    def record(self, slots, kind, ratio_s, x_n3):
        """History rows for the springs in ``slots`` (of ``kind``: break, fragment, loose), then take them out."""
        arrays = self.calc.arrays
        table = arrays.active_table[slots].copy()
        a_s, b_s = arrays.a_p[slots].copy(), arrays.b_p[slots].copy()
        d_s3 = x_n3[b_s] - x_n3[a_s]
        u_s3 = d_s3 / np.linalg.norm(d_s3, axis=1)[:, None]
        for i, t in enumerate(table.tolist()):
            row = {"step": len(self.rows), "avalanche": max(self.avalanche, 0), "control": self.level(), "load": self.load,
                   "spring": t, "a": int(a_s[i]), "b": int(b_s[i]), "ux": float(u_s3[i, 0]), "uy": float(u_s3[i, 1]),
                   "uz": float(u_s3[i, 2]), "ratio": float(ratio_s[i]), "kind": kind}
            self.rows.append(row)
            if self.history is not None:
                self.history.append(row)
        if kind == "break":
            self.broken.extend(table.tolist())
        self.calc.remove_springs(table)

    def shortcut(self, touched_n) -> bool:
        """True when ``detach`` may skip the component search (the subclass's; never here)."""
        return False

    def detach(self, touched_n):
        """Hold fragments and loose nodes and take their springs out; ``carries`` of what is left."""
        arrays, x_n3, n = self.calc.arrays, self.atoms.positions, len(self.atoms)
        pinned_n = self.held_n | self.out_n
        if pinned_n[touched_n].all() and self.shortcut(touched_n):
            return True
        while True:
            _, label_n = components(n, arrays.a_p, arrays.b_p)
            piece_n = np.isin(label_n, fragments(label_n, pinned_n))
            check_n = np.zeros(n, bool)
            check_n[touched_n] = True
            check_n &= ~(pinned_n | piece_n)
            loose = (loose_nodes(x_n3, arrays.a_p, arrays.b_p, check_n, allowed_projectors(self.atoms))
                     if check_n.any() else np.zeros(0, np.int64))
            degree_n = np.bincount(arrays.a_p, minlength=n) + np.bincount(arrays.b_p, minlength=n)
            take_n = piece_n & (degree_n > 0)
            if take_n.any():
                self.fragment_sizes.append(int(np.count_nonzero(take_n)))
            self.out_n |= piece_n
            if not take_n.any() and loose.size == 0:
                break
            loose_n = np.zeros(n, bool)
            loose_n[loose] = True
            for kind, nodes_n in (("fragment", take_n), ("loose", loose_n)):
                slots = np.flatnonzero(nodes_n[arrays.a_p] | nodes_n[arrays.b_p])
                if slots.size:
                    touched_n = np.concatenate([touched_n, arrays.a_p[slots], arrays.b_p[slots]])
                    self.record(slots, kind, np.zeros(slots.size), x_n3)
            self.out_n |= loose_n
            pinned_n = self.held_n | self.out_n
        self._constrain()
        return self.carries(label_n)

    def break_slots(self, slots, r_s):
        """Break the springs in ``slots`` (within the budget); ``detach``'s answer."""
        slots = slots[: self.max_breaks - len(self.broken)]
        arrays = self.calc.arrays
        touched = np.concatenate([arrays.a_p[slots], arrays.b_p[slots]])
        self.record(slots, "break", r_s[slots], self.atoms.positions)
        return self.detach(touched)

    def damage_n(self) -> np.ndarray:
        """Per node: the fraction of its springs that broke (0 intact, 1 all broken)."""
        n = len(self.atoms)
        broken = np.asarray(self.broken, np.int64)
        pairs = self.springs.pairs_p2[broken]
        count_n = np.bincount(pairs[:, 0], minlength=n) + np.bincount(pairs[:, 1], minlength=n)
        degree_n = self.springs.degree_n
        return np.divide(count_n, degree_n, out=np.zeros(n), where=degree_n > 0)
