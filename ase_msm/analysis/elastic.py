"""The elastic tensor of a periodic network, affine and relaxed, from the linearised two-pass forces.

A homogeneous strain eps (symmetric, no rotation) of the cell and the nodes, x -> (1 + eps) x
and cell rows likewise, changes every spring vector by delta d_p = eps d_p (its cell-shift part
too).  ``Linearisation.spring_response`` maps these changes to the force changes delta f_n
(direct part plus the two-pass redistribution of delta J) and to the change of the virial W
(the spring sum; stress = W / V, ASE's sign).  The returned tensor is

    B_IJ = d sigma_I / d e_J       e = (eps_xx, eps_yy, eps_zz, 2 eps_yz, 2 eps_xz, 2 eps_xy)

in eV/Å^3, Voigt order, at e = 0: the derivative of the Cauchy stress that ``get_stress``
reports (virial over the current volume) with respect to the engineering Voigt strain, i.e.
what finite differences of ``get_stress`` and matscipy's ``fit_elastic_constants`` measure.
At a stress-free reference it is the stiffness C (stress = C : strain).  At a pre-stressed
one it is the stress-strain (Birch) coefficient, which carries the reference stress: the
volume term -sigma_I tr(eps_J) below and the stress in the geometric terms of W, and need
not be symmetric.

    affine:   B_aff[:, J] = delta W(eps_J d_p) / V - sigma tr(eps_J)
    relaxed:  H u_J = delta f(eps_J d_p),   B_rel[:, J] = B_aff[:, J] + delta W(u_b - u_a) / V

H = -df/dx is non-symmetric for D != 0; it is solved by the package's solve policy
(``ase_msm.static.policy``: sparse LU for small bodies, else ``krylov``'s BiCGSTAB, CG for
D = 0, with the LU as fallback).  Its null space in a periodic body is the rigid
translations (of H and of H^T: the forces are pairwise opposite, so sum_n delta f_n = 0), so
the best-connected node is pinned and its three equations, implied by the others, are dropped.
A node whose own block H_nn vanishes along some direction (an isolated node, a dangling one
held by one or two unstressed springs) carries no force along it: those directions are held
out of the solve (they change neither the forces nor the virial), so every solver gives
the same tensor.  An unstable tensor (the symmetric part of C not positive definite: Born)
is returned with ``stable = False`` and an ``UnstableTensorWarning``.  The relaxed
tensor needs the reference in equilibrium (zero forces); the affine one does not.  For D = 0
(forces conservative) B_aff and B_rel are symmetric at a stress-free reference; for D != 0
they need not be (docs/elastic.md gives what was measured).
"""
import warnings
from dataclasses import dataclass

import numpy as np
from ase.constraints import FixAtoms

from ..kernel.calculator import msm_calculator
from ..kernel.forces import VOIGT_I, VOIGT_J, KernelPass
from ..kernel.jacobian import Linearisation
from ..static.policy import SOLVERS, check_solver, solve_system  # noqa: F401  (SOLVERS: the choices)

# "auto": sparse LU up to this many nodes, Krylov beyond (and LU as its fallback, ``policy``).  Measured
# (benchmarks/bench_elastic.py, one thread, time of the whole tensor): LU / Krylov = 1.3-2 at 140 nodes,
# 2.5-4.6 at 520, 4-12 at 1250.
DIRECT_MAX_NODES = 100


class UnstableTensorWarning(RuntimeWarning):
    """An elastic tensor whose symmetric part is not positive definite: a mechanically unstable network."""


def voigt_strain(J: int) -> np.ndarray:
    """The symmetric 3 x 3 strain of unit engineering Voigt strain e_J (shear: 1/2 off the diagonal)."""
    eps_33 = np.zeros((3, 3))
    i, j = VOIGT_I[J], VOIGT_J[J]
    eps_33[i, j] = eps_33[j, i] = 1.0 if i == j else 0.5
    return eps_33


def moduli(C_66) -> dict:
    """Isotropic moduli of a 6 x 6 stiffness (eV/Å^3): Voigt, Reuss and Hill averages.

    K_V = sum_{I,J<3} C_IJ / 9, G_V = (tr3 C - off3 C + 3 tr_shear C) / 15 (off3: the mean of
    C_IJ and C_JI over the three pairs, so a non-symmetric C is read by its symmetric part),
    K_R, G_R the same from the compliance S = C^-1 (G_R = 15 / (4 tr3 S - 4 off3 S + 3 tr_shear S));
    K, G the Hill means, E = 9KG / (3K + G), nu = (3K - 2G) / (2 (3K + G)); the Zener ratio
    2 <C44> / (<C11> - <C12>) over the three axes (1 when isotropic) and the universal
    anisotropy index A^U = 5 G_V / G_R + K_V / K_R - 6 (0 when isotropic); ``min_eigenvalue``
    of the symmetric part of C (Voigt, engineering strain): not positive means the body is
    mechanically unstable (Born's criterion) and its moduli describe no stable solid.

    Parameters
    ----------
    C_66 : array_like, shape (6, 6)
        Stiffness, eV/Å^3, Voigt xx yy zz yz xz xy, engineering shear strain.

    Returns
    -------
    dict
        Floats: ``K``, ``G``, ``E`` (eV/Å^3, Hill), ``nu``, ``K_voigt``, ``K_reuss``,
        ``G_voigt``, ``G_reuss`` (eV/Å^3), ``zener``, ``universal_anisotropy``,
        ``min_eigenvalue`` (eV/Å^3).

    Raises
    ------
    ValueError
        For a matrix that is not finite 6 x 6, or a singular one.
    """
    C = np.asarray(C_66, dtype=np.float64)
    if C.shape != (6, 6) or not np.all(np.isfinite(C)):
        raise ValueError(f"a stiffness must be a finite 6 x 6 matrix, got shape {C.shape}")
    try:
        S = np.linalg.inv(C)
    except np.linalg.LinAlgError:
        raise ValueError("the stiffness is singular (a floppy or unstable network): no Reuss average") from None

    def parts(M):
        normal = M[:3, :3]
        return np.trace(normal), (normal.sum() - np.trace(normal)) / 2, np.trace(M[3:, 3:]), normal.sum()

    tC, oC, sC, nC = parts(C)
    tS, oS, sS, nS = parts(S)
    K_V, G_V = nC / 9, (tC - oC + 3 * sC) / 15
    K_R, G_R = 1 / nS, 15 / (4 * tS - 4 * oS + 3 * sS)
    K, G = (K_V + K_R) / 2, (G_V + G_R) / 2
    values = dict(K=K, G=G, E=9 * K * G / (3 * K + G), nu=(3 * K - 2 * G) / (2 * (3 * K + G)), K_voigt=K_V,
                  K_reuss=K_R, G_voigt=G_V, G_reuss=G_R, zener=2 * sC / (tC - oC),
                  universal_anisotropy=5 * G_V / G_R + K_V / K_R - 6,
                  min_eigenvalue=np.linalg.eigvalsh(0.5 * (C + C.T))[0])  # <= 0: mechanically unstable (Born)
    return {name: float(value) for name, value in values.items()}


@dataclass(frozen=True)
class ElasticTensor:
    """The 6 x 6 tensors d sigma / d e (eV/Å^3, Voigt xx yy zz yz xz xy, engineering shear strain).

    ``affine``: nodes follow the strain; ``relaxed``: nodes relaxed (None if not asked);
    ``C`` is the relaxed one when computed, else the affine; ``stress`` the reference stress
    (Voigt, eV/Å^3); ``moduli`` those of C (see ``moduli``), also as attributes K, G, E, nu.

    Attributes
    ----------
    affine : ndarray, shape (6, 6)
        Nodes follow the strain, eV/Å^3.
    relaxed : ndarray, shape (6, 6), or None
        Nodes relaxed, eV/Å^3 (None unless asked for).
    stress : ndarray, shape (6,)
        The reference stress, eV/Å^3, Voigt, ASE sign.
    volume : float
        The reference cell volume, Å^3.
    D : float
        The calculator's dispersion fraction.
    solver : str
        Which solver answered the relaxation ("direct", "iterative"; "none": affine only).
    """

    affine: np.ndarray
    relaxed: np.ndarray | None
    stress: np.ndarray
    volume: float
    D: float
    solver: str = "none"  # which solver answered the relaxation ("direct", "iterative"; "none": affine only)

    @property
    def C(self) -> np.ndarray:
        return self.affine if self.relaxed is None else self.relaxed

    @property
    def min_eigenvalue(self) -> float:
        """The smallest eigenvalue of the symmetric part of C (eV/Å^3)."""
        return float(np.linalg.eigvalsh(0.5 * (self.C + self.C.T))[0])

    @property
    def stable(self) -> bool:
        """Born's criterion: the symmetric part of C is positive definite (its smallest eigenvalue above
        1e-9 of the largest: a floppy network's zero eigenvalue in round-off is not stable)."""
        eig_6 = np.linalg.eigvalsh(0.5 * (self.C + self.C.T))
        return bool(eig_6[0] > 1e-9 * np.abs(eig_6).max())

    @property
    def moduli(self) -> dict:
        return moduli(self.C)

    def __getattr__(self, name):
        if name in ("K", "G", "E", "nu", "zener", "universal_anisotropy"):
            return self.moduli[name]
        raise AttributeError(name)

    def todict(self) -> dict:
        """Plain lists and floats (JSON): both tensors and their moduli."""
        out = dict(D=self.D, volume=self.volume, stress=self.stress.tolist(), affine=self.affine.tolist(),
                   affine_moduli=moduli(self.affine), stable=self.stable, min_eigenvalue=self.min_eigenvalue,
                   solver=self.solver)
        if self.relaxed is not None:
            out.update(relaxed=self.relaxed.tolist(), relaxed_moduli=moduli(self.relaxed))
        return out


def _check_atoms(atoms):
    calc = msm_calculator(atoms, "elastic_tensor needs")
    if not calc.springs.periodic:
        raise ValueError("elastic_tensor needs a periodic network (its stress would depend on the surface): the "
                         "spring table has no cell shifts; build one with pbc=True")
    cell = calc.spring_cell(atoms)  # ValueError unless atoms.pbc is all True
    if calc.volume is not None:
        raise ValueError(f"calc.volume={calc.volume:g} is fixed; the stress of a periodic network is over its "
                         "(strained) cell volume: set calc.volume = None")
    held = [c for c in atoms.constraints if not (isinstance(c, FixAtoms) and len(c.index) == 0)]
    if held:
        raise ValueError(f"elastic_tensor moves every node; remove the constraints {held!r}")
    return calc, cell


def held_projectors(lin, nodes_f):
    """Per-node projectors onto the directions the node's own block H_nn acts on (the symmetric
    part's eigenvalues above 1e-10 of the largest block's): an isolated node gets 0, a node held
    by one unstressed spring the projector on that spring."""
    B_f33 = lin.block_diagonal()[nodes_f]
    w_f3, V_f33 = np.linalg.eigh(0.5 * (B_f33 + np.swapaxes(B_f33, 1, 2)))
    scale = max(float(np.abs(w_f3).max()), 1e-300) if w_f3.size else 1.0
    keep_f3 = np.abs(w_f3) > 1e-10 * scale
    return np.einsum("fik,fk,fjk->fij", V_f33, keep_f3.astype(float), V_f33)


def _relax(lin, df_jn3, solver, rtol):
    """Solve H u_j = df_j on every node but the pinned one (the best connected), for each right-hand side j;
    returns (u_jn3, the solver that answered)."""
    n = lin.n_nodes
    u_jn3 = np.zeros_like(df_jn3)
    if n < 2:
        return u_jn3, "none"
    pinned = int(np.argmax(np.bincount(np.concatenate([lin.a_p, lin.b_p]), minlength=n)))
    free_f = np.delete(np.arange(n), pinned)
    P_f33 = held_projectors(lin, free_f)
    b_jf3 = np.einsum("fij,kfj->kfi", P_f33, df_jn3[:, free_f])
    x_jf3, answer = solve_system(lin, free_f, P_f33, b_jf3, rtol, solver, direct_first=n <= DIRECT_MAX_NODES,
                                 max_residual=max(1e3 * rtol, 1e-8), what="the Jacobian of the relaxation")
    u_jn3[:, free_f] = x_jf3
    return u_jn3, answer.solver


def elastic_tensor(atoms, relaxed: bool = True, fmax: float | None = None, solver: str = "auto",
                   rtol: float = 1e-10) -> ElasticTensor:
    """The elastic tensor of a periodic network (``atoms`` with an MSMCalculator, pbc all True).

    ``relaxed``: also the relaxed tensor (the nodes' non-affine relaxation, solved on the
    analytic Jacobian; needs the reference in equilibrium: max |f_n| <= ``fmax``, default
    1e-6 mean(k_p L0_p)).  ``solver``: "direct" (sparse LU of H, exact), "iterative" (CG for
    D = 0, else BiCGSTAB, block Jacobi, to the relative residual ``rtol``; "krylov" is an
    alias), "auto" (direct up to DIRECT_MAX_NODES nodes, else iterative with the direct one as
    fallback: ``ase_msm.static.policy``); a failure is a ``policy.SolveError`` naming its
    reason.  Constraints are refused (every node moves).  An unstable result (``stable``
    False) warns with ``UnstableTensorWarning``.  See the module docstring for
    the definition (d sigma / d e, engineering shear strain; the Birch coefficients when
    the reference is stressed).

    Parameters
    ----------
    atoms : ase.Atoms
        A periodic network (pbc all True, no constraints) with an MSMCalculator whose
        ``volume`` is None.
    relaxed : bool
        Also the relaxed tensor.
    fmax : float, optional
        Largest force allowed at the reference for the relaxed tensor, eV/Å.
    solver : {"auto", "direct", "krylov"}
        The linear solver of the relaxation.
    rtol : float
        Relative residual of the Krylov solve.

    Returns
    -------
    ElasticTensor
        The tensors (6, 6) in eV/Å^3 and the reference stress and volume.

    Raises
    ------
    ValueError
        For a free network or pbc not all True, constraints, a fixed ``calc.volume``, an
        unknown solver, a reference out of equilibrium (relaxed), or floppy modes.
    """
    solver = check_solver(solver)
    calc, cell = _check_atoms(atoms)
    last: KernelPass = calc.kernel_pass(atoms, springs=True)  # with S_p and L_p
    arrays, volume = calc.arrays, abs(float(np.linalg.det(cell)))
    lin = Linearisation(last.positions, arrays, last.S_p, last.L_p, cell=cell)
    d_p3 = arrays.spring_vectors(last.positions, cell)
    stress_6 = last.virial / volume
    affine, relaxed_66, answered = np.empty((6, 6)), None, "none"
    df_jn3 = np.empty((6, arrays.n_nodes, 3))
    for J in range(6):
        eps_33 = voigt_strain(J)
        df_jn3[J], _, dvirial_6 = lin.spring_response(d_p3 @ eps_33)
        affine[:, J] = dvirial_6 / volume - stress_6 * np.trace(eps_33)
    if relaxed:
        fmax = 1e-6 * float(np.mean(arrays.k_p * arrays.L0_p)) if fmax is None else float(fmax)
        f_max = float(np.sqrt((last.forces**2).sum(axis=1).max())) if arrays.n_nodes else 0.0
        if not f_max <= fmax:
            raise ValueError(f"the largest force is {f_max:.3g} eV/Å > fmax={fmax:.3g}: the relaxed tensor needs the "
                             "reference in equilibrium; relax it first (MSMNewton) or ask for the affine tensor alone "
                             "(relaxed=False; ase-msm elastic --affine)")
        u_jn3, answered = _relax(lin, df_jn3, solver, rtol)
        relaxed_66 = affine.copy()
        for J in range(6):
            relaxed_66[:, J] += lin.spring_response(u_jn3[J][lin.b_p] - u_jn3[J][lin.a_p])[2] / volume
    result = ElasticTensor(affine, relaxed_66, stress_6, volume, arrays.D, answered)
    if not result.stable:
        warnings.warn(f"the {'relaxed' if relaxed else 'affine'} elastic tensor is not positive definite (smallest "
                      f"eigenvalue of its symmetric part {result.min_eigenvalue:.4g} eV/Å^3): the network is "
                      "mechanically unstable (Born; a negative eigenvalue) or floppy (a zero one), its moduli describe "
                      "no stable solid", UnstableTensorWarning,
                      stacklevel=2)
    return result


def strain_differences(atoms, relax: bool, h: float = 1e-5, fmax: float = 1e-11) -> np.ndarray:
    """d sigma / d e by central differences of ``atoms.get_stress()`` (the cross-check of
    ``elastic_tensor``): cell and nodes strained by +-h e_J, then (``relax``) the nodes relaxed
    with MSMNewton to ``fmax`` in the strained cell.  12 strained states; O(h^2) error."""
    from ..static.newton import MSMNewton

    cell, x_n3 = atoms.cell.array.copy(), atoms.positions.copy()
    B = np.empty((6, 6))
    for J in range(6):
        stresses = []
        for sign in (1, -1):
            F = np.eye(3) + sign * h * voigt_strain(J)
            strained = atoms.copy()
            strained.calc = atoms.calc
            strained.set_cell(cell @ F, scale_atoms=False)
            strained.positions = x_n3 @ F
            if relax:
                MSMNewton(strained, logfile=None).run(fmax=fmax)
            stresses.append(strained.get_stress())
        B[:, J] = (stresses[0] - stresses[1]) / (2 * h)
    return B
