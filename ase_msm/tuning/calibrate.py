"""elastic-tune: a periodic network whose *relaxed* bulk modulus and Poisson ratio are the material's.

kL-tune and ikL-tune balance the forces and stresses of a uniform pre-strain, an affine
state; the relaxed network then comes out softer, the more so the further nu is from
0.25 (docs/elastic.md).  elastic-tune calibrates the response itself, with two global
knobs, by the relaxed elastic tensor (``ase_msm.analysis.elastic``):

* the relaxed Poisson ratio depends on the kernel's dispersion D but not on a common
  factor of all k (the reference state is stress-free, so forces, Jacobian and tensor
  all scale with k): Brent's method on D makes the relaxed nu (from the isotropic
  averages of the tensor) the material's;
* then every k is scaled by K_material / K_relaxed.

The result is the scaled table and that D, which the table records (``tuned_D``): the network
delivers the material with ``MSMCalculator(table, D=report.D)`` (not the material's own D,
which Eq. 12 gives for an affine network; the calculator refuses it unless told
``allow_other_D=True``).  Each evaluation is one relaxed tensor (solved by the package's
solve policy, ``solver=``); 5-10 are typical.  A nu the network cannot reach raises
``UnreachableError`` with the relaxed nu measured at both ends of the D range.
"""
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from ..model.material import D_RANGE
from ..static.policy import SolveError, UnreachableError, check_solver

STEP = 0.05  # the first bracketing step in D
MARGIN = 1e-4  # D stays this far inside D_RANGE


@dataclass
class ElasticReport:
    """What elastic-tune found: the kernel's ``D``, the common ``scale`` of k, the relaxed
    ``K``, ``G`` and ``nu`` the tuned table gives with that D, the (D, relaxed nu) of every
    evaluation in ``history``, and ``seconds``."""

    D: float
    scale: float
    K: float
    G: float
    nu: float
    history: list = field(default_factory=list)
    seconds: float = 0.0

    def summary(self) -> dict:
        """The scalars a scene report keeps: the calibrated D, the k scale, the relaxed moduli."""
        return dict(D=self.D, scale=self.scale, K=self.K, G=self.G, nu=self.nu, tensors=len(self.history))

    def __str__(self):
        return (f"elastic-tune: D {self.D:.6g}, k x {self.scale:.6g}: relaxed K {self.K:.6g}, nu {self.nu:.6g} "
                f"({len(self.history)} tensors, {self.seconds:.2f} s)")


def poisson_ratio(K, G):
    """nu of an isotropic solid from its bulk and shear moduli."""
    return (3.0 * K - 2.0 * G) / (2.0 * (3.0 * K + G))


def relaxed_moduli(network, springs, D, solver="auto"):
    """(K, G) of the relaxed elastic tensor of the periodic ``network`` with ``springs`` and D (``solver``:
    ``elastic_tensor``'s)."""
    from ..analysis.elastic import elastic_tensor
    from ..kernel.calculator import MSMCalculator

    atoms = network.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(springs, D=D, allow_other_D=True)  # a calibration tries many D
    values = elastic_tensor(atoms, solver=solver).moduli  # computed once (each attribute access would redo it)
    return values["K"], values["G"]


def elastic_tune(network, springs, material, *, xtol: float = 1e-5, moduli=None, solver: str = "auto"):
    """(table, ElasticReport): ``springs`` scaled and a D such that the relaxed K and nu of the
    periodic ``network`` are ``material``'s (module docstring); the table records that D
    (``tuned_D``).  ``moduli(network, springs, D) -> (K, G)``: the relaxed moduli (default:
    ``relaxed_moduli`` with ``solver``, "auto" | "iterative" | "direct").  ValueError if the
    network is not periodic; ``UnreachableError`` (a ValueError) if no D in the allowed range
    reaches the material's nu, with ``reachable`` the relaxed nu measured at the range's ends
    (or up to the last D whose tensor could be solved).

    Parameters
    ----------
    network : Network
        A periodic network.
    springs : SpringTable
        Its start table (scaled, not modified).
    material : Material
        The K (eV/Å^3) and nu to reach.
    xtol : float, keyword only
        Tolerance on D of the root search.
    moduli : callable, keyword only
        ``moduli(network, springs, D) -> (K, G)`` in eV/Å^3 (default: the relaxed elastic
        tensor's, solved by ``solver``).
    solver : str, keyword only
        "auto", "iterative" or "direct" (``ase_msm.static.policy``).

    Returns
    -------
    springs : SpringTable
        ``springs`` with k scaled by ``report.scale`` (eV/Å^2) and ``tuned_D = report.D``.
    report : ElasticReport
        D, scale, the relaxed K, G, nu, the history of (D, nu), seconds.

    Raises
    ------
    ValueError
        For a free network.
    UnreachableError
        When no D in (-0.5, 1) gives the material's nu (``reachable``: the nu measured).
    """
    solver = check_solver(solver)
    if moduli is None:
        def moduli(network, springs, D):
            return relaxed_moduli(network, springs, D, solver)
    if not springs.periodic:
        raise ValueError("elastic-tune needs a periodic network (random_network(..., pbc=True)): "
                         "a free body's relaxed response includes its surface")
    t0 = time.perf_counter()
    history = {}

    def miss(D):
        K, G = moduli(network, springs, D)
        history[D] = (K, G, poisson_ratio(K, G))
        return history[D][2] - material.nu

    lo, hi = D_RANGE[0] + MARGIN, D_RANGE[1] - MARGIN
    a = float(np.clip(material.D, lo, hi))
    fa = miss(a)
    step = STEP if fa < 0 else -STEP  # the relaxed nu grows with D
    b = float(np.clip(a + step, lo, hi))
    fb = _miss_or_unreachable(miss, b, history, material, (lo, hi))
    while fa * fb > 0:
        if b in (lo, hi):
            other = hi if b == lo else lo
            _miss_or_unreachable(miss, other, history, material, (lo, hi))
            raise _unreachable(history, material, (lo, hi))
        step *= 2.0
        a, fa = b, fb
        b = float(np.clip(a + step, lo, hi))
        fb = _miss_or_unreachable(miss, b, history, material, (lo, hi))
    D = brentq(miss, min(a, b), max(a, b), xtol=xtol)
    if D not in history:
        miss(D)
    K, G, nu = history[D]
    scale = material.K / K
    report = ElasticReport(D=float(D), scale=float(scale), K=float(K * scale), G=float(G * scale), nu=float(nu),
                           history=[(d, v[2]) for d, v in history.items()], seconds=time.perf_counter() - t0)
    return springs.replace(stiffness=springs.stiffness_p * scale, tuned_D=float(D)), report


def _unreachable(history, material, bounds, failed=None):
    """The UnreachableError of a nu outside the relaxed nu measured over the D tried (``history``)."""
    nu_d = [value[2] for value in history.values()]
    reachable = (min(nu_d), max(nu_d))
    D_d = sorted(history)
    tail = "" if failed is None else f"; at D = {failed[0]:.6g} the relaxed tensor has no solution ({failed[1]})"
    return UnreachableError(
        f"no D in ({bounds[0]}, {bounds[1]}) gives the relaxed nu = {material.nu}: over D = {D_d[0]:.6g} .. "
        f"{D_d[-1]:.6g} the network gives nu = {reachable[0]:.6g} .. {reachable[1]:.6g}{tail}", "calibration",
        reachable=reachable, tried=sorted((D, value[2]) for D, value in history.items()))


def _miss_or_unreachable(miss, D, history, material, bounds):
    """miss(D); a tensor that cannot be solved there ends the reachable range at the D tried before."""
    try:
        return miss(D)
    except SolveError as error:
        raise _unreachable(history, material, bounds, (D, f"{error.reason}: {error}")) from error
