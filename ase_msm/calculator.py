"""MSMCalculator: the two-pass dispersive spring model as an ASE calculator.

Forces come from ``forces.compiled_kernel`` (Section 3).  They are conservative only
for D = 0 or where k L0^2 is the same for all springs of each node; otherwise the
reported energy is a diagnostic, not a potential (see ``ase_msm.forces``), and an
optimizer that line-searches on it can stall.  Use FIRE, an LBFGS/BFGS without line
search, or ``ase_msm.solve.MSMNewton``.
"""
import math

import numpy as np
from ase.calculators.calculator import Calculator, PropertyNotImplementedError, all_changes

from .forces import KernelPass, SpringArrays, spring_virials
from .jacobian import Linearisation
from .state import snapshot, system_changes


class SpringCollapseError(ValueError):
    """A spring shrank below the allowed fraction of its rest length."""


class MSMCalculator(Calculator):
    """ASE calculator for a mass-spring network.

    Parameters: ``springs`` (SpringTable), the dispersion from ``material`` (a
    Material) or ``D`` directly; ``volume`` for the stress (default: the cell volume);
    ``min_length_ratio``: a spring shorter than this fraction of its rest length
    raises SpringCollapseError.

    Properties: energy (= free_energy), forces, stress (virial over the volume, ASE
    sign: tension positive, Voigt xx yy zz yz xz xy) and stresses (each spring's
    virial split half to each node, over the same volume, so they sum to stress).
    One compiled pass gives energy, forces and stress together (stress whenever a volume
    is defined); stresses run a per-node variant, on request only.
    """

    implemented_properties = ["energy", "free_energy", "forces", "stress", "stresses"]
    nolabel = True
    _pass = None  # the last KernelPass, valid for self.atoms
    threaded = False  # True: forces on numba's threads (benchmarks/peers.py --threads; docs/performance.md)

    def __init__(self, springs, material=None, D=None, volume=None, min_length_ratio=1e-6, **kwargs):
        super().__init__(**kwargs)
        if (material is None) == (D is None):
            raise ValueError("give exactly one of material= or D=")
        if D is None:
            D = material.D
        D = float(D)
        if not (-0.5 < D < 1.0):
            raise ValueError(f"D={D!r} is outside the open interval (-0.5, 1.0)")
        if volume is not None and not (np.isfinite(volume) and volume > 0):
            raise ValueError(f"volume={volume!r} must be a finite positive number")
        self.springs = springs
        self.material = material
        self.volume = volume
        self.min_length_ratio = float(min_length_ratio)
        if not (0.0 <= self.min_length_ratio < 1.0):
            raise ValueError(f"min_length_ratio={min_length_ratio!r} must lie in [0, 1)")
        self.arrays = SpringArrays(springs, D)

    @property
    def D(self):
        return self.arrays.D

    def _volume(self, atoms):
        if self.volume is not None:
            return float(self.volume)
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = atoms.cell.array.tolist()
        volume = abs(ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx))  # det
        if not (math.isfinite(volume) and volume > 0):
            raise ValueError("stress needs a volume: the atoms' cell is degenerate; set the cell or pass volume=")
        return volume

    def check_state(self, atoms, tol=1e-15):
        """ASE's check (``ase_msm.state.system_changes``: the same answer, without temporaries)."""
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
        if atoms is not None:
            self.atoms = snapshot(self.atoms, atoms, [] if self.ignored_changes else system_changes)
        node_virials = "stresses" in properties
        last = self._pass
        if (system_changes or last is None or last.arrays is not self.arrays or last.collapse != self.min_length_ratio
                or (node_virials and last.node_virials is None)):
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
        last = KernelPass(self.atoms.positions, self.arrays, self.min_length_ratio, node_virials, self.threaded)
        last.check_finite()
        if last.n_collapsed:
            L_p = last.L_p
            p = int(np.argmin(L_p / self.arrays.L0_p))
            raise SpringCollapseError(
                f"spring {p} (nodes {tuple(self.springs.pairs_p2[p].tolist())}) has length {L_p[p]:.3g}, "
                f"{L_p[p] / self.arrays.L0_p[p]:.3g} of its rest length; below min_length_ratio={self.min_length_ratio}")
        self._pass = last
        return last

    def spring_tensions(self, atoms):
        """Scalar spring forces S_p and lengths L_p at ``atoms`` (negative S: the spring pulls)."""
        self.get_property("forces", atoms)
        return self._pass.S_p, self._pass.L_p

    def region_stress(self, atoms, select_p, volume):
        """Virial stress (Voigt, ASE sign) of the springs ``select_p`` over ``volume``."""
        S_p, L_p = self.spring_tensions(atoms)
        virial_p6 = spring_virials(self._pass.positions, self.arrays, S_p, L_p)
        return virial_p6[select_p].sum(axis=0) / float(volume)

    def get_hessian(self, atoms, format="sparse"):
        """The force Jacobian H = -df/dx at ``atoms`` (3N x 3N), matscipy's ``get_hessian`` layout.

        H[3i + c, 3j + d] = -d f_ic / d x_jd, so f(x + v) ~ f(x) - H v.  Symmetric (the
        Hessian of the energy) for D = 0 or k L0^2 uniform per node; otherwise not,
        and matscipy.numerical.numerical_hessian returns its transpose (rows: the
        displaced coordinate).  Constraints are ignored.  ``format``: "sparse" (scipy
        CSR) or "dense" (numpy array).  See ``ase_msm.jacobian``.
        """
        if format not in ("sparse", "dense"):
            raise ValueError(f"format={format!r}; choose 'sparse' or 'dense'")
        S_p, L_p = self.spring_tensions(atoms)
        H = Linearisation(self._pass.positions, self.arrays, S_p, L_p).hessian()
        return H if format == "sparse" else H.toarray()
