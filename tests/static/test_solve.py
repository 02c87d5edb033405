"""The analytic Jacobian, MSMNewton and ASE's optimizers on expanded cubes (Section 4)."""
import warnings

import numpy as np
import pytest
import scipy.sparse as sp
from ase import Atoms
from ase.constraints import FixAtoms, FixBondLength, FixCartesian, FixedLine, FixedPlane
from ase.optimize import BFGS, FIRE, LBFGS
from ase.optimize.ode import ODE12r
from conftest import jiggle
from matscipy.numerical import numerical_hessian

from ase_msm import Material, MSMCalculator, SpringTable, random_network
from ase_msm.kernel.forces import SpringArrays, compiled_kernel
from ase_msm.kernel.jacobian import Linearisation
from ase_msm.scenes import expand
from ase_msm.static.newton import ConvergenceError, MSMNewton, allowed_projectors, curvature_scale

NU_VALUES = [0.25, 0.3, 0.0, 0.45]  # D = 0, 0.23, -0.375, 0.83


@pytest.fixture(scope="module")
def tiny_cube():
    """A 2.4^3 random network (129 nodes) whose surface layer (0.4 thick, 101 nodes) will be held."""
    return random_network(box=(2.4, 2.4, 2.4), seed=11)


@pytest.fixture(scope="module")
def cube4():
    return random_network(box=(4.0, 4.0, 4.0), seed=3)


def held_layer(network, layer):
    return np.any((network.positions < layer) | (network.positions > network.box - layer), axis=1)


def expanded(network, nu, rule="k", held=None, strain=0.01):
    """The network expanded by ``strain`` with the nodes ``held`` (default: non-inner) fixed."""
    material = Material(K=100.0, nu=nu)
    springs = network.springs.with_stiffness(material, rule, volume=network.volume)
    atoms = network.atoms
    if held is not None:
        atoms.set_constraint(FixAtoms(mask=held))
    atoms.calc = MSMCalculator(springs, material=material)
    expand(atoms, strain)
    return atoms


def spring_force_scale(atoms):
    """The typical spring force: mean |S_p| (eV/Å)."""
    S_p, _ = atoms.calc.spring_tensions(atoms)
    return float(np.mean(np.abs(S_p)))


def max_force(atoms):
    """max |F| over the nodes as ASE reports it (constraints applied), from a fresh calculator."""
    calc = atoms.calc
    fresh = atoms.copy()
    fresh.calc = MSMCalculator(calc.springs, D=calc.D)
    return float(np.linalg.norm(fresh.get_forces(), axis=1).max())


def free_jiggled(network, D, seed=0):
    springs = network.springs.replace(stiffness=np.random.default_rng(seed).uniform(1.0, 3.0, len(network.springs)))
    atoms = network.atoms
    atoms.set_constraint()
    atoms.calc = MSMCalculator(springs, D=D)
    expand(atoms, 0.01)
    atoms.positions = jiggle(atoms.positions, 0.01, seed)
    return atoms


def newton(atoms, fmax_rel=1e-10, **kwargs):
    opt = MSMNewton(atoms, logfile=None, **kwargs)
    converged = opt.run(fmax=fmax_rel * spring_force_scale(atoms), steps=20)
    return opt, converged


# --- the Jacobian -----------------------------------------------------------------------

@pytest.mark.parametrize("D", [0.0, 0.3, -0.375])
def test_hessian_matches_finite_differences(small_random, D):
    atoms = free_jiggled(small_random, D)
    H = atoms.calc.get_hessian(atoms, format="dense")
    # matscipy puts the displaced coordinate in the row: its matrix is H transposed
    H_fd = numerical_hessian(atoms, d=1e-6).toarray().T
    assert np.abs(H - H_fd).max() < 1e-6 * np.abs(H).max()
    asymmetry = np.linalg.norm(H - H.T) / np.linalg.norm(H)
    assert asymmetry < 1e-12 if D == 0 else asymmetry > 1e-3


def test_hessian_formats(small_random):
    atoms = free_jiggled(small_random, 0.3)
    H = atoms.calc.get_hessian(atoms)
    assert sp.issparse(H) and H.shape == (3 * len(atoms),) * 2
    assert np.array_equal(H.toarray(), atoms.calc.get_hessian(atoms, format="dense"))
    with pytest.raises(ValueError, match="format='neighbour-list'"):
        atoms.calc.get_hessian(atoms, format="neighbour-list")


@pytest.mark.parametrize("D", [0.0, 0.6])
def test_matrix_free_parts_match_explicit_hessian(small_random, D):
    atoms = free_jiggled(small_random, D, seed=1)
    arrays = SpringArrays(atoms.calc.springs, D)
    _, S_p, L_p, _, _ = compiled_kernel(atoms.positions, arrays)
    lin = Linearisation(atoms.positions, arrays, S_p, L_p)
    H = lin.hessian().toarray()
    v_n3 = np.random.default_rng(2).normal(size=(len(atoms), 3))
    assert np.abs(lin.matvec(v_n3).ravel() - H @ v_n3.ravel()).max() < 1e-12 * np.abs(H).max()
    blocks = np.array([H[3 * n:3 * n + 3, 3 * n:3 * n + 3] for n in range(len(atoms))])
    assert np.abs(lin.block_diagonal() - blocks).max() < 1e-12 * np.abs(H).max()
    # keeping only the springs of some nodes leaves their rows and columns exact
    some = np.zeros(len(atoms), bool)
    some[::4] = True
    part = Linearisation(atoms.positions, arrays, S_p, L_p, some[arrays.a_p] | some[arrays.b_p])
    dof = np.repeat(some, 3)
    assert np.abs(part.hessian().toarray()[np.ix_(dof, dof)] - H[np.ix_(dof, dof)]).max() < 1e-12 * np.abs(H).max()


# --- MSMNewton --------------------------------------------------------------------------

@pytest.mark.parametrize("nu", NU_VALUES)
@pytest.mark.parametrize("rule", ["k", "kL"])
def test_newton_reaches_nonlinear_force_balance(cube4, nu, rule):
    atoms = expanded(cube4, nu, rule)
    scale = spring_force_scale(atoms)
    before = atoms.positions.copy()
    opt, converged = newton(atoms)
    assert converged and opt.nsteps <= 6
    assert max_force(atoms) <= 1e-10 * scale
    assert np.abs(atoms.positions - before).max() > 1e-4  # it did relax


def test_fixed_nodes_never_move(cube4):
    atoms = expanded(cube4, 0.3)
    fixed = ~cube4.inner
    before = atoms.positions.copy()
    newton(atoms)
    assert np.array_equal(atoms.positions[fixed], before[fixed])
    assert np.abs(atoms.positions[~fixed] - before[~fixed]).max() > 1e-4


def test_plane_line_and_cartesian_constraints_hold(cube4):
    atoms = expanded(cube4, 0.3)
    inner = np.flatnonzero(cube4.inner)
    plane, line, cart, both = inner[:15], inner[15:30], inner[30:45], inner[45:50]
    rng = np.random.default_rng(4)
    normal, direction = rng.normal(size=3), rng.normal(size=3)
    normal, direction = normal / np.linalg.norm(normal), direction / np.linalg.norm(direction)
    atoms.set_constraint([FixAtoms(mask=~cube4.inner), FixedPlane(plane, normal), FixedLine(line, direction),
                          FixCartesian(cart, mask=(True, False, True)),
                          FixedPlane(both, (1, 0, 0)), FixedPlane(both, (0, 1, 0))])
    before = atoms.positions.copy()
    opt, converged = newton(atoms)
    assert converged
    step = atoms.positions - before
    assert np.abs(step[plane] @ normal).max() < 1e-14
    assert np.abs(np.cross(step[line], direction)).max() < 1e-14
    assert np.array_equal(atoms.positions[cart][:, [0, 2]], before[cart][:, [0, 2]])
    assert np.abs(step[both][:, :2]).max() < 1e-14
    # balance holds along the allowed directions only: the constraints carry the rest
    raw = atoms.calc.get_forces(atoms)
    allowed = np.einsum("nij,nj->ni", allowed_projectors(atoms), raw)
    scale = spring_force_scale(atoms)
    assert np.linalg.norm(allowed, axis=1).max() <= 1e-10 * scale
    assert np.linalg.norm(raw[plane], axis=1).max() > 1e-3 * scale
    for moved in (plane, line, cart, both):
        assert np.abs(step[moved]).max() > 1e-5


def test_newton_agrees_with_fire(tiny_cube):
    held = held_layer(tiny_cube, 0.4)
    reference = expanded(tiny_cube, 0.3, held=held)
    start = reference.positions.copy()
    newton(reference)
    atoms = expanded(tiny_cube, 0.3, held=held)
    assert FIRE(atoms, logfile=None).run(fmax=1e-8 * spring_force_scale(atoms), steps=3000)
    assert np.abs(atoms.positions - reference.positions).max() < 1e-5 * np.abs(reference.positions - start).max()


def test_newton_is_an_ase_optimizer(tiny_cube, tmp_path):
    from ase.io import read
    atoms = expanded(tiny_cube, 0.25, held=held_layer(tiny_cube, 0.4))
    calls = []
    opt = MSMNewton(atoms, logfile=str(tmp_path / "newton.log"), trajectory=str(tmp_path / "newton.traj"))
    opt.attach(lambda: calls.append(opt.nsteps))
    assert opt.run(fmax=1e-9)
    assert calls == list(range(opt.nsteps + 1)) and opt.nsteps >= 2
    frames = read(tmp_path / "newton.traj", index=":")
    assert len(frames) == opt.nsteps + 1
    assert np.array_equal(frames[-1].positions, atoms.positions)
    assert "MSMNewton" in (tmp_path / "newton.log").read_text()
    assert opt.converged() and opt.linear_iterations > 0


@pytest.mark.parametrize("nu", [0.25, 0.45])
def test_pseudo_transient_steps_reach_equilibrium(tiny_cube, nu):
    """Squeeze only the x faces by 15 %: Newton alone meets an indefinite Jacobian on the way.

    For D = 0 the equilibrium reached is stable (CG refuses negative curvature); for
    D != 0 only the force balance is promised (docs/solvers.md)."""
    atoms = expanded(tiny_cube, nu, strain=0.0)
    faces = (tiny_cube.positions[:, 0] < 0.4) | (tiny_cube.positions[:, 0] > tiny_cube.box[0] - 0.4)
    atoms.set_constraint(FixAtoms(mask=faces))
    atoms.positions[faces, 0] *= 0.85
    scale = spring_force_scale(atoms)
    opt = MSMNewton(atoms, logfile=None)
    shifts = []
    opt.attach(lambda: shifts.append(opt.shift))
    assert opt.run(fmax=1e-10 * scale, steps=200)
    assert max(shifts) > 0 and opt.shift == 0.0  # it left pure Newton and came back
    assert max_force(atoms) <= 1e-10 * scale
    if nu == 0.25:
        free = np.repeat(~faces, 3)
        H = atoms.calc.get_hessian(atoms, format="dense")[np.ix_(free, free)]
        assert np.linalg.eigvalsh(H).min() > 0  # a minimum, not a saddle


def _chain_atoms():
    """A fixed node 0 with a straight free chain 0-1-2 hanging off it, node 2 pulled outwards."""
    atoms = Atoms("X3", positions=[[0, 0, 0], [1, 0, 0], [2.1, 0, 0]])
    atoms.set_constraint(FixAtoms([0]))
    atoms.calc = MSMCalculator(SpringTable([[0, 1], [1, 2]], 1.0, [1.0, 1.0]), D=0.0)
    return atoms


def test_free_chain_is_floppy():
    with pytest.raises(ConvergenceError, match=r"floppy: node 1 may move in 3 direction\(s\) but its 2 spring"):
        MSMNewton(_chain_atoms(), logfile=None).run(fmax=1e-8)


def test_isolated_free_node_is_floppy(tiny_cube):
    held = held_layer(tiny_cube, 0.4)
    springs = tiny_cube.springs.with_stiffness(Material(K=100.0, nu=0.3), "k", volume=tiny_cube.volume)
    n = len(tiny_cube)
    atoms = Atoms(["X"] * (n + 1), positions=np.vstack([tiny_cube.positions, [[1.3, 1.3, 9.0]]]),
                  cell=np.diag(tiny_cube.box))
    atoms.set_constraint(FixAtoms(mask=np.append(held, False)))
    atoms.calc = MSMCalculator(SpringTable(springs.pairs_p2, springs.stiffness_p, springs.rest_length_p, n + 1),
                               D=0.23)
    expand(atoms, 0.01)
    with pytest.raises(ConvergenceError, match=rf"floppy: node {n} may move in 3 direction\(s\) but its 0 spring"):
        MSMNewton(atoms, logfile=None).run(fmax=1e-8)


def test_failed_linear_solve_raises(tiny_cube):
    atoms = expanded(tiny_cube, 0.3, held=held_layer(tiny_cube, 0.4))
    start = atoms.get_positions()
    with pytest.raises(ConvergenceError, match="no step lowers the force norm .* BiCGSTAB reached relative residual 1 "
                                               "after 0 iterations.* left at the start of the run") as error:
        MSMNewton(atoms, logfile=None, max_linear_iterations=0, solver="iterative").run(fmax=1e-8)
    assert isinstance(error.value, RuntimeError) and error.value.reason == "not converged"
    assert error.value.left_at == "start" and np.array_equal(atoms.positions, start)


def test_failed_iterative_solve_falls_back_to_the_direct_one(tiny_cube):
    """The policy (ase_msm.static.policy): the Krylov solve given no iterations fails, the LU answers."""
    atoms = expanded(tiny_cube, 0.3, held=held_layer(tiny_cube, 0.4))
    reference = atoms.copy()
    reference.calc = atoms.calc
    newton = MSMNewton(atoms, logfile=None, max_linear_iterations=0)
    assert newton.run(fmax=1e-8)
    assert newton.solvers["direct"] >= 1 and newton.solvers["iterative"] == 0 and newton.linear_iterations == 0
    MSMNewton(reference, logfile=None).run(fmax=1e-8)
    assert np.allclose(atoms.positions, reference.positions, rtol=0, atol=1e-7)


def test_unsupported_constraint_and_calculator(tiny_cube):
    atoms = expanded(tiny_cube, 0.25)
    atoms.set_constraint(FixBondLength(0, 1))
    with pytest.raises(ValueError, match="supports the constraints FixAtoms, FixCartesian, FixedPlane, FixedLine; got"):
        MSMNewton(atoms, logfile=None)
    from ase.calculators.emt import EMT
    atoms.calc = EMT()
    with pytest.raises(ValueError, match="needs ase.Atoms with an MSMCalculator"):
        MSMNewton(atoms)


# --- ASE's optimizers -------------------------------------------------------------------

ASE_OPTIMIZERS = {  # name: (class, needs the curvature scale, relative fmax it reaches quickly)
    "FIRE": (FIRE, False, 1e-7),
    "BFGS": (BFGS, True, 1e-5),
    "LBFGS": (LBFGS, True, 1e-7),
    "ODE12r": (ODE12r, False, 1e-4),
}
# BFGS diagonalises a dense 3N x 3N matrix every step: two cases keep the file fast
CASES = [(name, nu) for name in ASE_OPTIMIZERS for nu in NU_VALUES if name != "BFGS" or nu in (0.25, 0.3)]


@pytest.mark.parametrize("name, nu", CASES)
def test_ase_optimizers_relax_expanded_cube(tiny_cube, name, nu):
    """D = 0 and the D != 0 cases docs/solvers.md calls safe: all reach the Newton solution."""
    cls, scaled, fmax_rel = ASE_OPTIMIZERS[name]
    held = held_layer(tiny_cube, 0.4)
    reference = expanded(tiny_cube, nu, held=held)
    newton(reference)
    atoms = expanded(tiny_cube, nu, held=held)
    target, curvature = fmax_rel * spring_force_scale(atoms), curvature_scale(atoms)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ODE12r's and BFGS's own deprecation chatter
        opt = cls(atoms, logfile=None, **({"alpha": curvature} if scaled else {}))
        assert opt.run(fmax=target, steps=2000)
    assert max_force(atoms) < target
    # a force residual f leaves a displacement error of about f / stiffness
    assert np.abs(atoms.positions - reference.positions).max() < 300 * target / curvature


def test_curvature_scale_is_the_mean_free_diagonal(tiny_cube):
    held = held_layer(tiny_cube, 0.4)
    atoms = expanded(tiny_cube, 0.3, held=held)
    diagonal = atoms.calc.get_hessian(atoms).diagonal()[np.repeat(~held, 3)]
    assert curvature_scale(atoms) == pytest.approx(diagonal.mean(), rel=1e-12)
