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

H = -df/dx is non-symmetric for D != 0; it is solved as a general system (``krylov``'s
BiCGSTAB, CG for D = 0; sparse LU for small bodies).  Its null space in a periodic body is the rigid
translations (of H and of H^T: the forces are pairwise opposite, so sum_n delta f_n = 0), so
one node is pinned and its three equations, implied by the others, are dropped.  The relaxed
tensor needs the reference in equilibrium (zero forces); the affine one does not.  For D = 0
(forces conservative) B_aff and B_rel are symmetric at a stress-free reference; for D != 0
they need not be (docs/elastic.md gives what was measured).
"""
from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla
from ase.constraints import FixAtoms

from ..kernel.calculator import msm_calculator
from ..kernel.forces import VOIGT_I, VOIGT_J, KernelPass
from ..kernel.jacobian import Linearisation
from ..static.krylov import SingularBlockError, solve_newton_system

# "auto": sparse LU up to this many nodes, Krylov beyond.  Measured (benchmarks/bench_elastic.py, one
# thread, time of the whole tensor): LU / Krylov = 1.3-2 at 140 nodes, 2.5-4.6 at 520, 4-12 at 1250.
DIRECT_MAX_NODES = 100
SOLVERS = ("auto", "direct", "krylov")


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
    """

    affine: np.ndarray
    relaxed: np.ndarray | None
    stress: np.ndarray
    volume: float
    D: float

    @property
    def C(self) -> np.ndarray:
        return self.affine if self.relaxed is None else self.relaxed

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
                   affine_moduli=moduli(self.affine))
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


def _relax(lin, df_jn3, solver, rtol):
    """Solve H u_j = df_j on every node but node 0 (pinned), for each right-hand side j."""
    n = lin.n_nodes
    u_jn3 = np.zeros_like(df_jn3)
    if n < 2:
        return u_jn3
    if solver == "auto":
        solver = "direct" if n <= DIRECT_MAX_NODES else "krylov"
    b_jm = df_jn3[:, 1:].reshape(len(df_jn3), -1)
    if solver == "direct":
        A = lin.hessian()[3:, 3:].tocsc()
        symmetric = dict(options=dict(SymmetricMode=True), diag_pivot_thresh=0.01) if lin.D == 0.0 else {}
        try:  # minimum degree on A^T + A: less fill than COLAMD for these near-symmetric patterns
            x_mj = spla.splu(A, permc_spec="MMD_AT_PLUS_A", **symmetric).solve(np.ascontiguousarray(b_jm.T))
        except RuntimeError as error:  # "Factor is exactly singular"
            raise ValueError(f"the Jacobian is singular ({error}): the network has floppy modes") from None
        residual = np.linalg.norm(A @ x_mj - b_jm.T, axis=0) / np.maximum(np.linalg.norm(b_jm, axis=1), 1e-300)
        u_jn3[:, 1:] = x_mj.T.reshape(len(df_jn3), n - 1, 3)
    else:
        free_f, P_f33 = np.arange(1, n), np.tile(np.eye(3), (n - 1, 1, 1))
        residual = np.zeros(len(df_jn3))
        for j, b_f3 in enumerate(df_jn3[:, 1:]):
            if np.any(b_f3):
                try:
                    u_jn3[j, 1:], _, residual[j], _ = solve_newton_system(lin, free_f, P_f33, b_f3, rtol, 20 * n)
                except SingularBlockError as error:
                    raise ValueError(f"{error}: the network has floppy modes") from None
    bad = ~(np.isfinite(residual) & (residual <= max(1e3 * rtol, 1e-8)))
    if bad.any() or not np.all(np.isfinite(u_jn3)):
        raise ValueError(f"the relaxation of strain {int(np.argmax(bad))} reached relative residual "
                         f"{float(np.max(residual)):.3g}: the Jacobian is (nearly) singular; floppy nodes?")
    return u_jn3


def elastic_tensor(atoms, relaxed: bool = True, fmax: float | None = None, solver: str = "auto",
                   rtol: float = 1e-10) -> ElasticTensor:
    """The elastic tensor of a periodic network (``atoms`` with an MSMCalculator, pbc all True).

    ``relaxed``: also the relaxed tensor (the nodes' non-affine relaxation, solved on the
    analytic Jacobian; needs the reference in equilibrium: max |f_n| <= ``fmax``, default
    1e-6 mean(k_p L0_p)).  ``solver``: "direct" (sparse LU of H, exact), "krylov" (CG for
    D = 0, else BiCGSTAB, block Jacobi, to the relative residual ``rtol``), "auto" (direct up
    to DIRECT_MAX_NODES nodes).  Constraints are refused (every node moves).  See the module docstring for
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
    if solver not in SOLVERS:
        raise ValueError(f"solver={solver!r}; choose one of {SOLVERS}")
    calc, cell = _check_atoms(atoms)
    last: KernelPass = calc.kernel_pass(atoms, springs=True)  # with S_p and L_p
    arrays, volume = calc.arrays, abs(float(np.linalg.det(cell)))
    lin = Linearisation(last.positions, arrays, last.S_p, last.L_p, cell=cell)
    d_p3 = arrays.spring_vectors(last.positions, cell)
    stress_6 = last.virial / volume
    affine, relaxed_66 = np.empty((6, 6)), None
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
        u_jn3 = _relax(lin, df_jn3, solver, rtol)
        relaxed_66 = affine.copy()
        for J in range(6):
            relaxed_66[:, J] += lin.spring_response(u_jn3[J][lin.b_p] - u_jn3[J][lin.a_p])[2] / volume
    return ElasticTensor(affine, relaxed_66, stress_6, volume, arrays.D)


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
