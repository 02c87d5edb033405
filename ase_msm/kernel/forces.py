"""The two-pass dispersive force kernel of Section 3, on plain arrays (no ASE inside).

Per spring p from node a to node b, with extension dL_p = L_p - L0_p:

    F_p  = -k_p dL_p                                   spring force
    J_n  = sum_{p at n} 0.5 D F_p L0_p                 pass 1: accumulated per node
    S_p  = (1-|D|) F_p + (J_a / b_a + J_b / b_b) / L0_p   pass 2: redistributed

node a gets -S_p u_p and node b gets +S_p u_p (u_p the unit vector a -> b), so the net
force and the net torque vanish exactly.  b_n is the number of springs of node n.

Broken springs (``kernel.breakable``, fracture): a broken spring carries no force in either
pass and no longer counts in b_n; J_n / b_n and <k L0^2>_n run over the survivors.  The
dispersion was set for the intact network, so a node that lost springs keeps the material's
nu only approximately.  The arrays are compacted in place: the loops never see a broken spring.

The lever arm L of Section 3 is taken as the rest length L0 (the paper's L and L0 agree
to first order in the strain).  With that reading the forces derive from the energy

    E = sum_p 0.5 (1-|D|) k_p dL_p^2 + sum_n J_n^2 / (D b_n <k L0^2>_n)

whenever k L0^2 is the same for all springs of each node (or D = 0).  Otherwise the
forces are *not* the gradient of any energy (their Jacobian is not symmetric) and E
is only a report.  Spring vectors come from ``ase_msm.model.geometry`` (free or periodic).

``KernelPass`` is one evaluation (forces, energy and virial in one call) by the backend
that ``SpringArrays.backend`` names: "compiled" (the numba loops of ``ase_msm.kernel.compiled``,
the default), "simd" (the same in blocks with vectorised square roots and divisions,
``ase_msm.kernel.simd``) or "reference" (numpy, ``ase_msm.kernel.reference``).  A backend
is a module with

    evaluate(x_n3, cell_33, arrays, collapse, outputs, store=True, threaded=False)

that fills ``outputs`` = (f_n3, S_p, L_p, J_n, virial_6, node_virial_n6 or None), the
KernelPass's own arrays, in place (S_p and L_p may be left unwritten when ``store`` is
false; ``threaded`` asks for the multi-threaded loop where the backend has one) and
returns (energy, a number > 0 iff no spring has L_p <= collapse L0_p (min_p L_p -
collapse L0_p, or +-1), a number that is finite iff the inputs and sums were);
``BACKENDS`` lists them, so a new one (a GPU kernel, say) is one module and one line
here.  The tests check the backends
against each other.  ``compiled_kernel`` and ``reference_kernel`` give a pass as a
tuple, raising on non-finite positions.
"""
import copy
import functools
import importlib
import math

import numpy as np

from ..base.checks import finite_points
from ..base.counters import count
from ..model.geometry import NO_SHIFTS, check_cell, spring_vectors

BACKENDS = {"compiled": "ase_msm.kernel.compiled", "reference": "ase_msm.kernel.reference",
            "simd": "ase_msm.kernel.simd"}  # name -> module with evaluate()


def _frozen(array, dtype=np.float64):
    array = np.array(array, dtype=dtype, order="C")  # an own copy, read-only: one compiled signature
    array.setflags(write=False)
    return array


class SpringArrays:
    """The per-spring and per-node constants the kernel reads, built once per table (read-only),
    and the ``backend`` (a name in ``BACKENDS``) that evaluates them."""

    def __init__(self, springs, D, backend: str = "compiled"):
        self._use(backend)
        self.D = float(D)
        self.n_nodes = springs.n_nodes
        if self.n_nodes >= 2**31:
            raise ValueError(f"n_nodes={self.n_nodes}: the kernel indexes nodes with int32")
        self.a_p = _frozen(springs.pairs_p2[:, 0], np.int32)
        self.b_p = _frozen(springs.pairs_p2[:, 1], np.int32)
        self.k_p = _frozen(springs.stiffness_p)
        self.L0_p = _frozen(springs.rest_length_p)
        self.inv_L0_p = _frozen(1.0 / self.L0_p)
        self.periodic = springs.periodic
        self.shift_p3 = springs.shift_p3 if self.periodic else NO_SHIFTS
        degree_n = springs.degree_n
        self.inv_degree_n = _frozen(np.divide(1.0, degree_n, out=np.zeros(self.n_nodes), where=degree_n > 0))

    @functools.cached_property
    def kl2_sum_n(self):
        """<k L0^2>_n * b_n, the denominator of the dispersive energy (without D)."""
        kl2_p = self.k_p * self.L0_p**2
        return _frozen(np.bincount(self.a_p, kl2_p, self.n_nodes) + np.bincount(self.b_p, kl2_p, self.n_nodes))

    @functools.cached_property
    def kernel_inputs(self):
        """The arguments of ``kernel.two_pass(...)`` after the positions (kl2_sum_n is unread for D = 0)."""
        kl2_sum_n = self.kl2_sum_n if self.D != 0.0 else self.inv_degree_n
        return self.a_p, self.b_p, self.k_p, self.L0_p, self.inv_L0_p, self.D, self.inv_degree_n, kl2_sum_n

    def table_index(self, slot) -> int:
        """The table index of the spring in kernel slot ``slot`` (the same for an intact table)."""
        return int(slot)

    def spring_vectors(self, positions_n3, cell=None):
        """The spring vectors at ``positions_n3`` (``cell``: a periodic table's cell)."""
        shifts = self.shift_p3 if self.periodic else None
        return spring_vectors(positions_n3, np.stack([self.a_p, self.b_p], axis=1), shifts, cell)

    def with_shifts(self, shift_p3):
        """The same periodic springs through other cell images (``geometry.nearest_shifts``)."""
        other = copy.copy(self)
        other.shift_p3 = _frozen(shift_p3, self.shift_p3.dtype)
        return other

    def _use(self, backend):
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r}; choose one of {sorted(BACKENDS)}")
        self.backend, self.evaluate = backend, importlib.import_module(BACKENDS[backend]).evaluate

    def with_backend(self, backend: str):
        """The same arrays evaluated by another backend."""
        other = copy.copy(self)
        other._use(backend)
        return other

    def replace(self, stiffness=None, rest_length=None):
        """The same springs with other k_p and/or L0_p, unvalidated (k of any sign: tuning
        feeds search directions through the kernel, whose forces are linear in k)."""
        other = copy.copy(self)
        other.__dict__.pop("kl2_sum_n", None)
        other.__dict__.pop("kernel_inputs", None)
        for name, value in (("k_p", stiffness), ("L0_p", rest_length)):
            if value is not None:
                value = _frozen(value)
                if value.shape != self.L0_p.shape:
                    raise ValueError(f"{name} has shape {value.shape}, expected {self.L0_p.shape}")
                setattr(other, name, value)
        if rest_length is not None:
            other.inv_L0_p = _frozen(1.0 / other.L0_p)
        return other


class KernelPass:
    """One evaluation at ``positions_n3`` (and ``cell``, for a periodic table): forces f_n3,
    tensions S_p, lengths L_p, node sums J_n, the energy, the virial (Voigt, eV), per-node
    virials (or None), and the counts of collapsed springs and of non-finite lengths.
    ``springs=False``: the loops skip writing S_p and L_p (the forces-only path of the
    calculator); reading ``S_p`` or ``L_p`` later runs the pass once more with them.
    ``threaded``: on numba's threads (``numba.set_num_threads``); not with ``node_virials``
    or periodic tables (the serial loops run then)."""


    def __init__(self, positions_n3, arrays, collapse=0.0, node_virials=False, threaded=False, cell=None,
                 springs=True):
        self.cell_33 = check_cell(cell, arrays.periodic)
        self.arrays, self.collapse, self.threaded = arrays, float(collapse), threaded
        x_n3 = np.ascontiguousarray(positions_n3, dtype=np.float64)
        if x_n3.shape != (arrays.n_nodes, 3):
            raise ValueError(f"positions have shape {x_n3.shape}; the spring table is for ({arrays.n_nodes}, 3)")
        n, P = arrays.n_nodes, arrays.a_p.size
        self.positions = x_n3
        # np.empty maps no memory until written: the unwritten S_p, L_p of springs=False cost nothing
        self.forces, self._S_p, self._L_p, self.J_n = np.empty((n, 3)), np.empty(P), np.empty(P), np.empty(n)
        self.virial = np.empty(6)
        self.node_virials = np.empty((n, 6)) if node_virials else None
        gap, check = self._run(springs)
        self.n_collapsed = self.n_bad = 0
        if not (gap > 0.0 and math.isfinite(check)):  # look closer
            finite_p = np.isfinite(self.L_p)
            self.n_collapsed = int(np.count_nonzero(finite_p & (self.L_p <= self.collapse * arrays.L0_p)))
            self.n_bad = int(np.count_nonzero(~finite_p)) + int(not np.isfinite(x_n3).all())
            self.n_bad += int(not self.n_bad and not math.isfinite(check))  # finite lengths, overflowing sums

    def _run(self, springs):
        count("kernel_pass")
        self.has_springs = bool(springs)
        outputs = self.forces, self._S_p, self._L_p, self.J_n, self.virial, self.node_virials
        self.energy, gap, check = self.arrays.evaluate(self.positions, self.cell_33, self.arrays, self.collapse,
                                                       outputs, springs, self.threaded)
        return gap, check

    @property
    def S_p(self) -> np.ndarray:
        """The spring tensions (computed now if the pass ran without them)."""
        if not self.has_springs:
            self._run(True)
        return self._S_p

    @property
    def L_p(self) -> np.ndarray:
        """The spring lengths (computed now if the pass ran without them)."""
        if not self.has_springs:
            self._run(True)
        return self._L_p

    def check_finite(self):
        """ValueError naming the first non-finite position (or overflowing spring), if any."""
        if self.n_bad:
            finite_points(self.positions)
            bad_p = np.flatnonzero(~np.isfinite(self.L_p))
            if bad_p.size:
                raise ValueError(f"spring {bad_p[0]} has a non-finite length {self.L_p[bad_p[0]]} (positions overflow)")
            raise ValueError("the energy or the virial overflows (positions too large)")


def compiled_kernel(positions_n3, arrays, collapse=0.0, cell=None):
    """Two-pass forces by ``arrays``' backend (``KernelPass`` has the energy and virial as well).

    Returns forces f_n3, tensions S_p, lengths L_p, node sums J_n and
    the number of springs no longer than ``collapse`` times their rest length.
    """
    out = KernelPass(positions_n3, arrays, collapse, cell=cell)
    out.check_finite()
    return out.forces, out.S_p, out.L_p, out.J_n, out.n_collapsed


def reference_kernel(positions_n3, arrays, collapse=0.0, cell=None):
    """The same as ``compiled_kernel`` by the numpy backend, for cross-checks."""
    return compiled_kernel(positions_n3, arrays.with_backend("reference"), collapse, cell)


VOIGT_I, VOIGT_J = [0, 1, 2, 1, 0, 0], [0, 1, 2, 2, 2, 1]


def virial_rows(d_p3, S_p, L_p):
    """Per-spring virial -S_p L_p u_p (x) u_p of spring vectors d_p3 as Voigt rows (xx yy zz yz xz xy), eV."""
    return (-S_p / L_p)[:, None] * d_p3[:, VOIGT_I] * d_p3[:, VOIGT_J]


def spring_virials(positions_n3, arrays, S_p, L_p, cell=None):
    """``virial_rows`` of every spring at ``positions_n3`` (``cell``: a periodic table's)."""
    return virial_rows(arrays.spring_vectors(positions_n3, cell), S_p, L_p)


def energy(arrays, L_p, J_n):
    """The energy of the module docstring (exact where the forces are conservative)."""
    dL_p = L_p - arrays.L0_p
    e = 0.5 * (1.0 - abs(arrays.D)) * np.sum(arrays.k_p * dL_p * dL_p)
    if arrays.D != 0.0:
        has = arrays.kl2_sum_n > 0
        e += np.sum(J_n[has] ** 2 / arrays.kl2_sum_n[has]) / arrays.D
    return float(e)
