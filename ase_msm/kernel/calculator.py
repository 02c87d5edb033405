"""MSMCalculator: the two-pass dispersive spring model as an ASE calculator.

Forces come from ``forces.KernelPass`` (Section 3).  They are conservative only
for D = 0 or where k L0^2 is the same for all springs of each node; otherwise the
reported energy is a diagnostic, not a potential (see ``ase_msm.kernel.forces``), and an
optimizer that line-searches on it can stall.  Use FIRE, LBFGS (no line search, with
``alpha=curvature_scale(atoms)``), ODE12r or ``ase_msm.static.newton.MSMNewton``; BFGS converges
too but costs a dense 3N x 3N eigendecomposition per step (see docs/ase.md).
"""
import math

import numpy as np
from ase.calculators.calculator import (
    Calculator,
    PropertyNotImplementedError,
    all_changes,
    external_calculators,
    register_calculator_class,
)

from ..base.checks import check_open, check_positive
from ..model.geometry import follow_images
from ..model.material import D_RANGE, Material
from ..model.springs import SpringTable
from .drivers import check_driver
from .forces import BACKENDS, KernelPass, SpringArrays, spring_virials
from .jacobian import Linearisation
from .state import snapshot, system_changes


class SpringCollapseError(ValueError):
    """A spring shrank below the allowed fraction of its rest length.

    Parameters
    ----------
    message : str
        Names the spring, its length and the allowed fraction (``min_length_ratio``).
    """


PARAMETERS = ("springs", "material", "D", "volume", "min_length_ratio", "backend", "allow_other_D")


class MSMCalculator(Calculator):
    """ASE calculator for a mass-spring network.

    Parameters
    ----------
    springs : SpringTable or dict
        The springs (held by reference), or ``SpringTable.todict()``; k in eV/Å^2, L0 in Å.
    material : Material or dict, optional
        The dispersion D comes from it (give ``material`` or ``D``, exactly one).
    D : float, optional
        The dispersion fraction directly, in (-0.5, 1).
    volume : float, optional
        Volume for the stress, Å^3 (default None: the cell volume).
    min_length_ratio : float
        In [0, 1): a spring shorter than this fraction of its rest length raises
        SpringCollapseError.
    backend : str
        The kernel that evaluates the pass, a name in ``ase_msm.kernel.forces.BACKENDS``
        ("compiled": numba, the default; "reference": numpy).
    allow_other_D : bool
        Use a tuned table (``springs.tuned_D``, recorded by kL-tune, ikL-tune, elastic-tune)
        with another D than it was tuned for, which otherwise raises ValueError naming both
        (the tuning is right only with its own D).
    **kwargs
        ASE's ``label``, ``directory``, ``atoms`` and ``restart``; any other keyword
        raises TypeError.

    Raises
    ------
    TypeError
        For an unknown keyword.
    ValueError
        For both or neither of ``material`` and ``D``, a D outside (-0.5, 1), a volume
        that is not a positive finite number, a ``min_length_ratio`` outside [0, 1), an
        unknown backend, a springs or material argument of another type, a tuned table
        with another D (without ``allow_other_D``).

    Notes
    -----
    The parameters are kept in ``calc.parameters``, ASE style; ASE's own ``label``,
    ``directory``, ``atoms`` and ``restart`` are passed on to ase's Calculator.

    **Only the material's D is used.**  The stiffness lives in the spring table
    (``Network.with_stiffness(material)``, Eq. 15), so ``calc.set(material=Material(K=200,
    nu=0.1))`` after K = 100 changes D (from nu) but not the springs' k: the forces are those
    of K = 100.  For another modulus, set a new table: ``calc.springs =
    net.with_stiffness(new_material)``.  ``repr(calc)`` says so and shows the table's k.

    ``calc.set(name=value)`` or assigning ``calc.springs``, ``calc.material``, ``calc.D``,
    ``calc.volume`` or ``calc.min_length_ratio`` validates the value, drops the results
    and takes effect at the next call; setting ``material`` clears ``D`` and vice versa,
    and ``calc.D`` follows the material.  ``todict()`` is small (material or D, volume,
    min_length_ratio; no springs), as ASE writes it into every trajectory frame and ase.db
    row; ``todict(springs=True)`` adds the table, and ``MSMCalculator(**calc.todict(springs=True))``
    rebuilds the same calculator.

    A periodic table (``atoms.pbc`` must be True, the cell is the atoms') has its springs
    formed through the nearest images of their nodes, so ``atoms.wrap()`` or a node moved
    by a lattice vector changes nothing (``ase_msm.model.geometry``); ``calc.arrays`` then
    carries the current shifts, ``calc.springs`` those it was built with.

    Properties: energy (= free_energy), forces, stress (virial over the volume, ASE
    sign: tension positive, Voigt xx yy zz yz xz xy) and stresses (each spring's
    virial split half to each node, over the same volume, so they sum to stress).
    One compiled pass gives energy, forces and stress together (stress whenever a volume
    is defined); stresses run a per-node variant, on request only.
    """

    implemented_properties = ["energy", "free_energy", "forces", "stress", "stresses"]
    default_parameters = {"material": None, "D": None, "volume": None, "min_length_ratio": 1e-6,
                          "backend": "compiled", "allow_other_D": False}
    discard_results_on_any_change = True
    nolabel = True
    _pass = None  # the last KernelPass, valid for self.atoms
    _anchors = None  # a periodic table's scaled node positions when last imaged (``geometry.follow_images``)
    _springs_wanted = False  # the next pass stores S_p and L_p (kernel_pass(springs=True))
    _callers = None  # calling chains already checked for an unsuitable ASE driver (``ase_msm.kernel.drivers``)
    threaded = False  # True: forces on numba's threads (benchmarks/peers.py --threads; docs/performance.md)

    def __init__(self, springs: "SpringTable | dict", material: "Material | dict | None" = None,
                 D: float | None = None, volume: float | None = None, min_length_ratio: float = 1e-6,
                 backend: str = "compiled", allow_other_D: bool = False, **kwargs):
        if (material is None) == (D is None):
            raise ValueError("give exactly one of material= or D=")
        self._arrays = None
        super().__init__(springs=springs, material=material, D=D, volume=volume,
                         min_length_ratio=min_length_ratio, backend=backend, allow_other_D=allow_other_D, **kwargs)

    def _get_name(self) -> str:
        return "msm"  # ase.db's calculator column and get_calculator_class("msm")

    def set(self, **kwargs):
        """Set parameters (validated); any change drops the results.  Returns the changed ones."""
        unknown = sorted(set(kwargs) - set(PARAMETERS))
        if unknown:
            raise TypeError(f"MSMCalculator has no parameter {', '.join(map(repr, unknown))}; "
                            f"the parameters are {', '.join(PARAMETERS)}")
        if "springs" in kwargs:
            kwargs["springs"] = _spring_table(kwargs["springs"])
        if kwargs.get("material") is not None:
            if kwargs.get("D") is not None:
                raise ValueError("give exactly one of material= or D=")
            kwargs["material"] = _material(kwargs["material"])
            kwargs["D"] = None
        elif kwargs.get("D") is not None:
            kwargs["D"] = check_open("D", kwargs["D"], D_RANGE)
            kwargs["material"] = None
        if kwargs.get("volume") is not None:
            kwargs["volume"] = check_positive("volume", kwargs["volume"])
        if "min_length_ratio" in kwargs:
            ratio = float(kwargs["min_length_ratio"])
            if not (0.0 <= ratio < 1.0):
                raise ValueError(f"min_length_ratio={kwargs['min_length_ratio']!r} must lie in [0, 1)")
            kwargs["min_length_ratio"] = ratio
        if "backend" in kwargs and kwargs["backend"] not in BACKENDS:
            raise ValueError(f"backend={kwargs['backend']!r}; choose one of {', '.join(BACKENDS)}")
        if "allow_other_D" in kwargs:
            kwargs["allow_other_D"] = bool(kwargs["allow_other_D"])
        merged = {**self.parameters, **kwargs}
        if merged.get("material") is None and merged.get("D") is None:
            raise ValueError("give exactly one of material= or D=")
        _check_tuned_D(merged)
        changed = super().set(**kwargs)
        if changed:
            self._arrays = self._anchors = None
            self._pass = None
        return changed

    def todict(self, skip_default: bool = True, springs: bool = False) -> dict:
        """The parameters as plain values (ASE's ``todict``), without the spring table unless
        ``springs=True``: ASE's Trajectory writes ``todict()`` into every frame and ase.db into
        every row, and the table of the paper cube is ~3 MB.  ``MSMCalculator(**calc.todict(
        springs=True))`` rebuilds the calculator (bit-identical forces)."""
        dct = super().todict(skip_default)
        if not springs:
            del dct["springs"]
        return dct

    def __repr__(self) -> str:
        k_p = self.springs.stiffness_p
        stiffness = f", k {k_p.min():.4g}..{k_p.max():.4g} eV/Å^2" if len(k_p) else ""
        source = "" if self.material is None else f" (only this D is used, of material={self.material!r})"
        volume = "cell" if self.volume is None else f"{self.volume:.6g}"
        return (f"MSMCalculator({len(self.springs)} springs{stiffness}, {self.springs.n_nodes} nodes, "
                f"D={self.D:.6g}{source}, volume={volume})")

    springs = property(lambda self: self.parameters["springs"], lambda self, value: self.set(springs=value),
                       doc="The SpringTable (assigning one resets the results).")
    material = property(lambda self: self.parameters["material"], lambda self, value: self.set(material=value),
                        doc="The Material, or None when D was given directly.")
    volume = property(lambda self: self.parameters["volume"], lambda self, value: self.set(volume=value),
                      doc="Volume for the stress (None: the cell volume).")
    min_length_ratio = property(lambda self: self.parameters["min_length_ratio"],
                                lambda self, value: self.set(min_length_ratio=value),
                                doc="Shortest allowed spring length, as a fraction of its rest length.")

    backend = property(lambda self: self.parameters["backend"], lambda self, value: self.set(backend=value),
                       doc="The kernel backend's name (``ase_msm.kernel.forces.BACKENDS``).")

    @property
    def D(self) -> float:
        """The dispersion fraction in use: the material's D, or the D given directly."""
        material = self.parameters["material"]
        return float(material.D if material is not None else self.parameters["D"])

    @D.setter
    def D(self, value: float):
        self.set(D=value)

    @property
    def arrays(self) -> SpringArrays:
        """The kernel's arrays for the current parameters, built on first use after a change."""
        if self._arrays is None:
            self._arrays = SpringArrays(self.springs, self.D, self.backend)
        return self._arrays

    def _volume(self, atoms):
        if self.volume is not None:
            return float(self.volume)
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = atoms.cell.array.tolist()
        volume = abs(ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx))  # det
        if not (math.isfinite(volume) and volume > 0):
            raise ValueError("stress needs a volume: the atoms' cell is degenerate; set the cell or pass volume=")
        return volume

    def check_state(self, atoms, tol=1e-15):
        """ASE's check (``ase_msm.kernel.state.system_changes``: the same answer, without temporaries)."""
        return system_changes(self.atoms, atoms, tol, self.ignored_changes)

    def get_property(self, name, atoms=None, allow_calculation=True):
        """ASE's ``get_property``; the snapshot of ``atoms`` is taken in ``calculate``."""
        if name not in self.implemented_properties:
            raise PropertyNotImplementedError(f"{name} property not implemented")
        changes = [] if atoms is None else self.check_state(atoms)
        if changes:
            self.results = {}
        if name not in self.results:
            if not allow_calculation:
                return None
            self.calculate(self.atoms if atoms is None else atoms, [name], changes)
        result = self.results[name]
        return result.copy() if isinstance(result, np.ndarray) else result

    def calculate(self, atoms=None, properties=("energy",), system_changes=all_changes):
        """One compiled pass gives energy, forces and (with a volume) stress; ``stresses``
        asks for the per-node variant.  Results stay valid until the atoms change."""
        if self._callers is None:
            self._callers = set()
        check_driver(self, self.atoms if atoms is None else atoms, self._callers)  # MD / line search / BFGS: a warning
        if atoms is not None:
            self.atoms = snapshot(self.atoms, atoms, [] if self.ignored_changes else system_changes)
        node_virials = "stresses" in properties
        last = self._pass
        if system_changes or last is None or (node_virials and last.node_virials is None):  # set() drops the pass
            last = None  # the old pass goes before the new one is allocated: its memory is reused
            last = self._evaluate(node_virials)
        self.results.update(energy=last.energy, free_energy=last.energy, forces=last.forces)
        volume = self._volume(self.atoms) if "stress" in properties or node_virials else self._volume_or_none()
        if volume is not None:
            self.results["stress"] = last.virial / volume
        if node_virials:
            self.results["stresses"] = last.node_virials / volume

    def _volume_or_none(self):
        try:
            return self._volume(self.atoms)
        except ValueError:
            return None

    def _evaluate(self, node_virials):
        self._pass = None  # no stale pass survives an error below
        if len(self.atoms) != self.springs.n_nodes:
            raise ValueError(f"atoms has {len(self.atoms)} nodes but the spring table is for {self.springs.n_nodes}")
        cell = self.spring_cell(self.atoms)
        if cell is not None:  # periodic springs through the nearest images of their nodes
            shift_p3 = self.arrays.shift_p3
            self._anchors, new_p3 = follow_images(self.atoms.positions, self.springs.pairs_p2, cell, self._anchors,
                                                  shift_p3)
            if new_p3 is not shift_p3:
                self._arrays = self.arrays.with_shifts(new_p3)
        last = KernelPass(self.atoms.positions, self.arrays, self.min_length_ratio, node_virials, self.threaded, cell,
                          self._springs_wanted)
        last.check_finite()
        if last.n_collapsed:
            L_p = last.L_p
            slot = int(np.argmin(L_p / self.arrays.L0_p))  # the kernel's order; the message names the table's
            p = self.arrays.table_index(slot)
            raise SpringCollapseError(
                f"spring {p} (nodes {tuple(self.springs.pairs_p2[p].tolist())}) has collapsed: length {L_p[slot]:.3g} Å "
                f"against a rest length of {self.arrays.L0_p[slot]:.3g} Å (ratio {L_p[slot] / self.arrays.L0_p[slot]:.3g}, "
                f"below min_length_ratio={self.min_length_ratio:g})")
        self._pass = last
        return last

    def spring_cell(self, atoms):
        """The cell the springs live in (None for a free table); atoms.pbc must match the table."""
        pbc = atoms.pbc
        if self.springs.periodic:
            if not pbc.all():
                raise ValueError(f"the spring table is periodic but atoms.pbc is {pbc.tolist()}; set atoms.pbc = True")
            return atoms.cell.array
        if pbc.any():
            raise ValueError(f"atoms.pbc is {pbc.tolist()} but the spring table is not periodic (its springs cross no "
                             "cell boundary); build a periodic network (pbc=True) or set atoms.pbc = False")
        return None

    def kernel_pass(self, atoms, springs: bool = False) -> KernelPass:
        """The compiled pass at ``atoms`` (forces, S_p, L_p, J_n, ...), computed once per state;
        ``springs``: with S_p and L_p in the same pass if it runs now (forces alone skip them)."""
        self._springs_wanted = springs
        try:
            self.get_property("forces", atoms)
        finally:
            self._springs_wanted = False
        return self._pass

    def spring_tensions(self, atoms) -> tuple[np.ndarray, np.ndarray]:
        """Scalar spring forces S_p and lengths L_p at ``atoms`` (negative S: the spring pulls).

        Returns
        -------
        S_p : ndarray, shape (P,)
            Spring tensions, eV/Å (Section 3's S_p: direct plus dispersive part).
        L_p : ndarray, shape (P,)
            Spring lengths, Å.
        """
        last = self.kernel_pass(atoms, springs=True)
        return last.S_p, last.L_p

    def region_stress(self, atoms, select_p, volume: float) -> np.ndarray:
        """Virial stress (Voigt, ASE sign) of the springs ``select_p`` over ``volume``."""
        S_p, L_p = self.spring_tensions(atoms)
        virial_p6 = spring_virials(self._pass.positions, self.arrays, S_p, L_p, self.spring_cell(self.atoms))
        return virial_p6[select_p].sum(axis=0) / float(volume)

    def get_hessian(self, atoms, format: str = "sparse"):
        """The force Jacobian H = -df/dx at ``atoms`` (3N x 3N), matscipy's ``get_hessian`` layout.

        H[3i + c, 3j + d] = -d f_ic / d x_jd, so f(x + v) ~ f(x) - H v.  Symmetric (the
        Hessian of the energy) for D = 0 or k L0^2 uniform per node; otherwise not,
        and matscipy.numerical.numerical_hessian returns its transpose (rows: the
        displaced coordinate).  Constraints are ignored.  ``format``: "sparse" (scipy
        CSR) or "dense" (numpy array).  See ``ase_msm.kernel.jacobian``.

        Parameters
        ----------
        atoms : ase.Atoms
            The state (N nodes).
        format : {"sparse", "dense"}

        Returns
        -------
        scipy.sparse.csr_matrix or ndarray, shape (3N, 3N)
            eV/Å^2.
        """
        if format not in ("sparse", "dense"):
            raise ValueError(f"format={format!r}; choose 'sparse' or 'dense'")
        S_p, L_p = self.spring_tensions(atoms)
        H = Linearisation(self._pass.positions, self.arrays, S_p, L_p, cell=self.spring_cell(self.atoms)).hessian()
        return H if format == "sparse" else H.toarray()

def _check_tuned_D(parameters):
    """ValueError when a tuned table meets another D than it was tuned for, unless allow_other_D."""
    springs, material = parameters.get("springs"), parameters.get("material")
    tuned = getattr(springs, "tuned_D", None)
    if tuned is None or parameters.get("allow_other_D"):
        return
    D = float(material.D if material is not None else parameters["D"])
    if abs(D - tuned) > 1e-12 * max(1.0, abs(tuned)):
        source = f"material={material!r}" if material is not None else f"D={D:.6g}"
        raise ValueError(f"the spring table was tuned for D = {tuned:.10g} but the calculator is given D = {D:.10g} "
                         f"({source}); use D={tuned:.10g}, or allow_other_D=True to use the table with another D")


def _register(cls) -> None:
    """ASE's calculator name "msm" is ``cls`` from now on: it replaces the stand-in that
    ``ase_msm.io.plugin`` registers (marked ``stand_in``), and nothing replaces it."""
    current = external_calculators.get("msm")
    if current is None:
        register_calculator_class("msm", cls)
    elif getattr(current, "stand_in", False):
        external_calculators["msm"] = cls


_register(MSMCalculator)


def msm_calculator(atoms, use: str = "this needs") -> MSMCalculator:
    """``atoms.calc`` if it is an MSMCalculator, else a ValueError naming what it is and ``use``."""
    if not isinstance(atoms.calc, MSMCalculator):
        raise ValueError(f"atoms.calc is {type(atoms.calc).__name__}; {use} an MSMCalculator")
    return atoms.calc


def _spring_table(value):
    if isinstance(value, SpringTable):
        return value
    if isinstance(value, dict):
        return SpringTable.fromdict(value)
    raise ValueError(f"springs must be a SpringTable (or its todict()), got {type(value).__name__}")


def _material(value):
    if isinstance(value, Material):
        return value
    if isinstance(value, dict):
        return Material(C=value["C"], D=value["D"])
    raise ValueError(f"material must be a Material (or its todict()), got {type(value).__name__}")

