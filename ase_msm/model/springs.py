"""The spring table: which nodes a spring joins, its stiffness k and rest length L0.

The table is the one place where stiffness lives; tuning returns new tables and never
edits one in place (the arrays are read-only).
"""
import numpy as np

from ..base.checks import check_open, plain
from .geometry import SHIFT_DTYPE, spring_midpoints, spring_vectors
from .material import D_RANGE

RULES = ("k", "kL")


def _frozen(array):
    array = np.array(array)  # a private copy: the caller's array stays theirs
    array.setflags(write=False)
    return array


def _first_bad(mask):
    return int(np.flatnonzero(mask)[0])


def _strictly_sorted(pairs):
    """True if every a < b and the pairs increase strictly in (a, b) order (no temporary beyond bools)."""
    a, b = pairs[:, 0], pairs[:, 1]
    step = (a[1:] > a[:-1]) | ((a[1:] == a[:-1]) & (b[1:] > b[:-1]))
    return bool(np.all(a < b) and np.all(step))


def _check_unique(pairs, shifts=None):
    """No two springs join the same nodes (through the same cell shift, a -> b or b -> a)."""
    flip = pairs[:, 0] > pairs[:, 1]
    key = np.sort(pairs, axis=1)
    if shifts is not None:  # b -> a through S is a -> b through -S
        key = np.concatenate([key, np.where(flip[:, None], -shifts, shifts).astype(np.int64)], axis=1)
    order = np.lexsort(key.T[::-1])
    same = np.all(key[order[1:]] == key[order[:-1]], axis=1)
    if same.any():
        i = _first_bad(same)
        p, q = sorted((int(order[i]), int(order[i + 1])))
        through = "" if shifts is None else f" through the cell shift {tuple(key[order[i], 2:].tolist())}"
        raise ValueError(f"springs {p} and {q} both join nodes {tuple(key[order[i], :2].tolist())}{through}")


def _check_shifts(shifts, n_springs, periodic):
    """The cell shifts as a read-only int8 (P, 3) array for a periodic table; None for a free one."""
    if not periodic:
        if shifts is not None and np.any(np.asarray(shifts) != 0):
            raise ValueError("shifts are given but periodic=False: a free body's springs cross no cell boundary")
        return None
    shifts = np.zeros((n_springs, 3), SHIFT_DTYPE) if shifts is None else np.asarray(shifts)
    if shifts.shape != (n_springs, 3):
        raise ValueError(f"shifts must have shape ({n_springs}, 3), got {shifts.shape}")
    if shifts.size and not np.issubdtype(shifts.dtype, np.integer):
        raise ValueError(f"shifts must hold integer cell shifts, got dtype {shifts.dtype}")
    limit = np.iinfo(SHIFT_DTYPE).max
    bad = np.abs(shifts.astype(np.int64)) > limit
    if bad.any():
        p = _first_bad(bad.any(axis=1))
        raise ValueError(f"spring {p} has the cell shift {tuple(shifts[p].tolist())}; at most {limit} cells")
    return _frozen(shifts.astype(SHIFT_DTYPE))


class SpringTable:
    """Springs p = 0..P-1 between nodes ``pairs_p2[p] = (a, b)``.

    ``stiffness_p`` in eV/Å^2 and ``rest_length_p`` in Å.  ``periodic=True``: the springs
    live in a periodic cell and ``shift_p3`` (int8, default zeros) holds each spring's
    integer cell shift S_p, so that its vector is x_b - x_a + S_p . cell
    (``ase_msm.model.geometry``); a free table has ``shift_p3 = None``.  ``tuned_D``: the
    dispersion the stiffnesses were tuned for (kL-tune, ikL-tune, elastic-tune record it;
    None: a table valid for any D); ``MSMCalculator`` refuses the table with another D unless
    told ``allow_other_D=True``.  Validated on construction; each violation raises ValueError
    naming the offending spring.  The arrays are stored as read-only copies: ``replace`` and
    ``with_stiffness`` give new tables.

    Parameters
    ----------
    pairs : array_like of int, shape (P, 2)
        Node indices (a, b) of each spring, a != b, no two springs joining the same nodes
        (through the same cell shift).
    stiffness : float or array_like, shape (P,)
        Spring constants k_p, eV/Å^2, finite and >= 0 (one number: all springs).
    rest_length : array_like, shape (P,)
        Rest lengths L0_p, Å, finite and > 0.
    n_nodes : int, optional
        Number of nodes (default: the largest index + 1).
    shifts : array_like of int, shape (P, 3), optional
        Integer cell shifts S_p of a periodic table (default zeros); None for a free table.
    periodic : bool
        True for springs in a periodic cell.
    tuned_D : float, optional
        The dispersion the stiffnesses were tuned for (None: valid for any D).

    Attributes
    ----------
    pairs_p2 : ndarray of int64, shape (P, 2)
    stiffness_p : ndarray, shape (P,)
        eV/Å^2.
    rest_length_p : ndarray, shape (P,)
        Å.
    shift_p3 : ndarray of int8, shape (P, 3), or None
    n_nodes : int
    tuned_D : float or None

    Raises
    ------
    ValueError
        For a wrong shape or dtype, an index out of range, a self-spring, a repeated pair,
        a negative or non-finite stiffness, a rest length <= 0 (naming the spring).
    """

    def __init__(self, pairs, stiffness, rest_length, n_nodes: int | None = None, shifts=None,
                 periodic: bool = False, tuned_D: float | None = None):
        pairs = np.asarray(pairs)
        if pairs.ndim != 2 or pairs.shape[1] != 2:
            raise ValueError(f"pairs must have shape (P, 2), got {pairs.shape}")
        if pairs.size and not np.issubdtype(pairs.dtype, np.integer):
            raise ValueError(f"pairs must hold integer node indices, got dtype {pairs.dtype}")
        pairs = pairs.astype(np.int64, copy=False)
        n_springs = len(pairs)
        stiffness = np.asarray(stiffness, dtype=np.float64)
        if stiffness.shape not in ((), (n_springs,)):
            raise ValueError(f"stiffness must be one number or have shape ({n_springs},), got {stiffness.shape}")
        stiffness = np.broadcast_to(stiffness, (n_springs,))
        rest_length = np.asarray(rest_length, dtype=np.float64)
        if rest_length.shape != (n_springs,):
            raise ValueError(f"rest_length must have shape ({n_springs},), got {rest_length.shape}")
        if n_nodes is None:
            n_nodes = int(pairs.max()) + 1 if n_springs else 0
        n_nodes = int(n_nodes)
        if n_nodes < 0:
            raise ValueError(f"n_nodes={n_nodes} must be >= 0")
        if n_springs:
            bad = (pairs < 0) | (pairs >= n_nodes)
            if bad.any():
                p = _first_bad(bad.any(axis=1))
                raise ValueError(f"spring {p} joins nodes {tuple(pairs[p].tolist())}: index out of range [0, {n_nodes})")
            self_p = pairs[:, 0] == pairs[:, 1]
            if self_p.any():
                p = _first_bad(self_p)
                raise ValueError(f"spring {p} joins node {int(pairs[p, 0])} to itself")
        shifts = _check_shifts(shifts, n_springs, bool(periodic))
        if n_springs:
            if shifts is not None or not _strictly_sorted(pairs):  # else no two springs can join the same nodes
                _check_unique(pairs, shifts)
            bad_k = ~(np.isfinite(stiffness) & (stiffness >= 0))
            if bad_k.any():
                p = _first_bad(bad_k)
                raise ValueError(f"spring {p} has stiffness {float(stiffness[p])!r}; it must be finite and >= 0")
            bad_l = ~(np.isfinite(rest_length) & (rest_length > 0))
            if bad_l.any():
                p = _first_bad(bad_l)
                raise ValueError(f"spring {p} has rest length {float(rest_length[p])!r}; it must be finite and > 0")
        self.pairs_p2 = _frozen(pairs)
        self.stiffness_p = _frozen(stiffness)
        self.rest_length_p = _frozen(rest_length)
        self.shift_p3 = shifts
        self.n_nodes = n_nodes
        self.tuned_D = None if tuned_D is None else check_open("tuned_D", tuned_D, D_RANGE)

    @property
    def periodic(self) -> bool:
        """True when the springs live in a periodic cell (``shift_p3`` holds their cell shifts)."""
        return self.shift_p3 is not None

    def vectors(self, positions_n3, cell=None) -> np.ndarray:
        """The spring vectors at ``positions_n3`` (``geometry.spring_vectors``; ``cell`` for a periodic table)."""
        return spring_vectors(positions_n3, self.pairs_p2, self.shift_p3, cell)

    def midpoints(self, positions_n3, cell=None) -> np.ndarray:
        """The spring midpoints at ``positions_n3`` (``geometry.spring_midpoints``)."""
        return spring_midpoints(positions_n3, self.pairs_p2, self.shift_p3, cell)

    def __len__(self) -> int:
        return len(self.pairs_p2)

    def __repr__(self) -> str:
        if not len(self):
            return f"SpringTable(0 springs, {self.n_nodes} nodes)"
        k, L0 = self.stiffness_p, self.rest_length_p
        tuned = "" if self.tuned_D is None else f", tuned for D = {self.tuned_D:.6g}"
        return (f"SpringTable({len(self)} {'periodic ' if self.periodic else ''}springs, {self.n_nodes} nodes, k {k.min():.4g}..{k.max():.4g} eV/Å^2, "
                f"L0 {L0.min():.4g}..{L0.max():.4g} Å{tuned})")

    @property
    def degree_n(self) -> np.ndarray:
        """Number of springs attached to each node (b_n in Section 3)."""
        return np.bincount(self.pairs_p2.ravel(), minlength=self.n_nodes)

    def replace(self, stiffness=None, rest_length=None, tuned_D=None) -> "SpringTable":
        """A new, validated table with other stiffnesses or rest lengths; it records ``tuned_D`` (the D it
        was tuned for), None by default: new stiffnesses are not the tuned ones."""
        return SpringTable(
            self.pairs_p2,
            self.stiffness_p if stiffness is None else stiffness,
            self.rest_length_p if rest_length is None else rest_length,
            n_nodes=self.n_nodes, shifts=self.shift_p3, periodic=self.periodic, tuned_D=tuned_D,
        )

    def subset(self, keep_n) -> "SpringTable":
        """The springs between the nodes ``keep_n`` (bool mask), renumbered (free tables only)."""
        keep_n = np.asarray(keep_n, bool)
        if self.periodic or keep_n.shape != (self.n_nodes,):
            raise ValueError(f"subset needs a free table and a bool mask of shape ({self.n_nodes},), "
                             f"got periodic={self.periodic}, shape {keep_n.shape}")
        index_n = np.cumsum(keep_n) - 1
        both = keep_n[self.pairs_p2[:, 0]] & keep_n[self.pairs_p2[:, 1]]
        return SpringTable(index_n[self.pairs_p2[both]], self.stiffness_p[both], self.rest_length_p[both],
                           n_nodes=int(keep_n.sum()))

    def with_stiffness(self, material, rule: str = "k", volume: float | None = None, select_p=None) -> "SpringTable":
        """Stiffness from Eq. 15, (5/3) C = (1/(9V)) sum_p k_p L_p^2.

        ``rule="k"``: one k for all springs; ``rule="kL"``: k_p L_p constant.
        The sum runs over the springs ``select_p`` (a bool mask, default all) that
        fill the volume ``volume``; see ``Network.with_stiffness`` for the choice.

        Parameters
        ----------
        material : Material
            Its C (eV/Å^3) sets the scale.
        rule : {"k", "kL"}
        volume : float
            The volume V of Eq. 15, Å^3 (finite, > 0).
        select_p : array_like of bool, shape (P,), optional
            The springs of the sum (default all).

        Returns
        -------
        SpringTable
            A new table, stiffness in eV/Å^2, the same pairs and rest lengths.

        Raises
        ------
        ValueError
            For an unknown rule, a volume that is not finite and positive, or a selection
            without springs.
        """
        if rule not in RULES:
            raise ValueError(f"rule={rule!r}; choose one of {RULES}")
        volume = float(volume) if volume is not None else np.nan
        if not (np.isfinite(volume) and volume > 0):
            raise ValueError(f"volume={plain(volume)} must be a finite positive number")
        lengths = self.rest_length_p if select_p is None else self.rest_length_p[select_p]
        if len(lengths) == 0:
            raise ValueError("no springs selected for Eq. 15")
        target = 15.0 * volume * material.C  # = sum k L^2
        if rule == "k":
            stiffness = np.full(len(self), target / np.sum(lengths**2))
        else:
            stiffness = target / np.sum(lengths) / self.rest_length_p
        return self.replace(stiffness=stiffness)

    def save_arrays(self) -> dict:
        """The arrays of the table (a periodic one adds its ``shifts``, a tuned one ``tuned_D``)."""
        arrays = {"pairs": self.pairs_p2, "stiffness": self.stiffness_p, "rest_length": self.rest_length_p}
        if self.periodic:
            arrays["shifts"] = self.shift_p3
        if self.tuned_D is not None:
            arrays["tuned_D"] = np.array(self.tuned_D)
        return arrays

    def todict(self) -> dict:
        """The table as plain arrays plus ``n_nodes`` (a periodic one adds ``shifts``, a tuned one the float
        ``tuned_D``); ``SpringTable.fromdict`` inverts it."""
        dct = {**self.save_arrays(), "n_nodes": self.n_nodes}
        if self.tuned_D is not None:
            dct["tuned_D"] = self.tuned_D
        return dct

    @classmethod
    def fromdict(cls, dct: dict) -> "SpringTable":
        """The table of ``todict()`` (also after a JSON round trip, e.g. through ase.db)."""
        missing = {"pairs", "stiffness", "rest_length", "n_nodes"} - set(dct)
        if missing:
            raise ValueError(f"a spring table dict needs the keys {sorted(missing)}")
        pairs = np.asarray(dct["pairs"], dtype=np.int64).reshape(-1, 2)
        shifts = dct.get("shifts")
        if shifts is not None:
            shifts = np.asarray(shifts, dtype=np.int64).reshape(-1, 3)
        tuned_D = dct.get("tuned_D")
        return cls(pairs, dct["stiffness"], dct["rest_length"], n_nodes=int(dct["n_nodes"]), shifts=shifts,
                   periodic=shifts is not None, tuned_D=None if tuned_D is None else float(tuned_D))
