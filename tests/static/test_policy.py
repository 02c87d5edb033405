"""The solve policy (ase_msm.static.policy): fallback, solver choice, failures named by a measurement,
and MSMNewton's clean state after a failure (issue 18)."""
import warnings

import numpy as np
import pytest
from ase import Atoms

from ase_msm import (
    ConvergenceError,
    Material,
    MSMCalculator,
    MSMNewton,
    cubic_lattice_network,
    random_network,
)
from ase_msm.analysis.elastic import UnstableTensorWarning, elastic_tensor
from ase_msm.kernel.jacobian import Linearisation
from ase_msm.model.springs import SpringTable
from ase_msm.static import policy
from ase_msm.static.guards import inverted_springs
from ase_msm.static.newton import FoldedSpringsWarning


@pytest.fixture(scope="module")
def cell_net():
    return random_network(box=(3.0, 3.0, 3.0), seed=2, pbc=True)


def _atoms(net, nu=0.3, springs=None):
    material = Material(K=100.0, nu=nu)
    atoms = net.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(net.with_stiffness(material, "kL") if springs is None else springs, material=material)
    return atoms


def _compressed_lattice(factor):
    """A periodic cubic lattice whose springs all want to be ``factor`` times longer: in equilibrium by
    symmetry, pre-stressed, unstable beyond ~1.25."""
    net = cubic_lattice_network((4, 4, 4), pbc=True)
    atoms = net.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(net.springs.replace(rest_length=net.springs.rest_length_p * factor), D=0.0)
    return atoms


def test_solver_names_are_checked():
    assert policy.check_solver("krylov") == "iterative"  # the elastic tensor's former name
    with pytest.raises(ValueError, match=r"solver='lu'; choose one of \('auto', 'iterative', 'direct'\)"):
        policy.check_solver("lu")


@pytest.mark.parametrize("nu", [0.25, 0.45])
def test_direct_and_iterative_tensors_agree_and_say_who_answered(cell_net, nu):
    atoms = _atoms(cell_net, nu)
    direct, iterative = elastic_tensor(atoms, solver="direct"), elastic_tensor(atoms, solver="iterative")
    assert (direct.solver, iterative.solver) == ("direct", "iterative")
    assert np.allclose(direct.relaxed, iterative.relaxed, rtol=0, atol=1e-8 * np.abs(direct.relaxed).max())
    assert direct.stable and direct.todict()["stable"] is True and direct.todict()["solver"] == "direct"


def test_auto_falls_back_to_the_direct_solve_when_the_iterative_one_fails(cell_net, monkeypatch):
    """No Krylov iteration allowed: "iterative" names the failure, "auto" answers by LU."""
    atoms = _atoms(cell_net)
    exact = elastic_tensor(atoms, solver="direct").relaxed
    monkeypatch.setattr("ase_msm.analysis.elastic.DIRECT_MAX_NODES", 0)  # auto starts iterative
    real = policy.solve_newton_system
    monkeypatch.setattr(policy, "solve_newton_system", lambda lin, f, P, b, rtol, maxiter, *a: real(lin, f, P, b, rtol, 0, *a))
    with pytest.raises(policy.NotConvergedError, match="the iterative solve of the Jacobian of the relaxation failed: "
                                                       "BiCGSTAB reached relative residual 1 after 0 iterations") as error:
        elastic_tensor(atoms, solver="iterative")
    assert error.value.reason == "not converged" and isinstance(error.value, ValueError)
    fallback = elastic_tensor(atoms, solver="auto")
    assert fallback.solver == "direct" and np.allclose(fallback.relaxed, exact, rtol=0, atol=1e-10 * np.abs(exact).max())
    monkeypatch.setattr(policy, "DIRECT_MAX_UNKNOWNS", 10)  # too large to factorise: the failure says so
    with pytest.raises(policy.NotConvergedError, match="unknowns exceed the direct solve's limit DIRECT_MAX_UNKNOWNS = 10"):
        elastic_tensor(atoms, solver="auto")


@pytest.mark.parametrize("solver", ["direct", "iterative"])
def test_isolated_and_dangling_nodes_do_not_change_the_tensor(cell_net, solver):
    """An isolated node and one held by a single spring carry no force along their free directions:
    both solvers give the tensor of the network without them (the periodic-network case of issue 18).
    D = 0: the dangling spring then changes no other spring's force (no shared dispersion)."""
    atoms = _atoms(cell_net, 0.25)
    base = elastic_tensor(atoms, solver="direct")
    springs, n = atoms.calc.springs, len(atoms)
    x_n3 = np.vstack([atoms.positions, [[1.5, 1.5, 1.5], atoms.positions[0] + [0.3, 0.2, 0.1]]])
    pairs = np.vstack([springs.pairs_p2, [[0, n + 1]]])
    table = SpringTable(pairs, np.append(springs.stiffness_p, 50.0), np.append(springs.rest_length_p, np.sqrt(0.14)),
                        n_nodes=n + 2, shifts=np.vstack([springs.shift_p3, [[0, 0, 0]]]), periodic=True)
    grown = Atoms("X" * (n + 2), positions=x_n3, cell=atoms.cell, pbc=True)
    grown.calc = MSMCalculator(table, D=atoms.calc.D)
    result = elastic_tensor(grown, solver=solver)
    assert np.allclose(result.relaxed, base.relaxed, rtol=0, atol=1e-8 * np.abs(base.relaxed).max())


def test_a_collective_floppy_mode_is_singular_and_named(cell_net):
    """Two extra nodes joined only to each other: each is held along their spring, but together they slide
    along it (a collective zero mode): SingularError naming both."""
    atoms = _atoms(cell_net)
    springs, n = atoms.calc.springs, len(atoms)
    x_n3 = np.vstack([atoms.positions, [[1.0, 1.0, 1.0], [1.5, 1.0, 1.0]]])
    table = SpringTable(np.vstack([springs.pairs_p2, [[n, n + 1]]]), np.append(springs.stiffness_p, 50.0),
                        np.append(springs.rest_length_p, 0.5), n_nodes=n + 2,
                        shifts=np.vstack([springs.shift_p3, [[0, 0, 0]]]), periodic=True)
    grown = Atoms("X" * (n + 2), positions=x_n3, cell=atoms.cell, pbc=True)
    grown.calc = MSMCalculator(table, D=atoms.calc.D)
    with pytest.raises(policy.SingularError, match=r"is singular .* a floppy mode on the node\(s\) \[") as error:
        elastic_tensor(grown, solver="direct")
    assert error.value.reason == "singular" and sorted(error.value.nodes) == [n, n + 1]


def test_an_ill_conditioned_system_says_so_with_its_condition():
    """Rest lengths 1.5 times the lattice's: the pre-stress nearly cancels a stiffness; LU cannot solve it."""
    atoms = _compressed_lattice(1.5)
    with pytest.raises(policy.IllConditionedError, match=r"ill-conditioned: 1-norm condition estimate") as error:
        elastic_tensor(atoms, solver="direct")
    assert error.value.reason == "ill-conditioned" and error.value.condition > policy.CONDITION_LIMIT


def test_an_unstable_tensor_warns_and_carries_stable_false():
    atoms = _compressed_lattice(1.3)
    with pytest.warns(UnstableTensorWarning, match=r"not positive definite \(smallest eigenvalue of its symmetric part -0.4"):
        result = elastic_tensor(atoms)
    assert not result.stable and result.min_eigenvalue < 0 and result.todict()["stable"] is False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _compressed_lattice(1.1) and elastic_tensor(_compressed_lattice(1.1)).stable


def test_an_unstable_state_is_diagnosed_with_its_mode():
    atoms = _compressed_lattice(1.3)
    S_p, L_p = atoms.calc.spring_tensions(atoms)
    lin = Linearisation(atoms.positions, atoms.calc.arrays, S_p, L_p, cell=atoms.cell.array)
    free = np.arange(1, len(atoms))
    reason, why = policy.diagnose(policy.assembled(lin, free, np.tile(np.eye(3), (len(free), 1, 1))), free)
    assert reason == "unstable" and "mechanically unstable: the symmetric part of the constrained Jacobian has the " \
                                   "eigenvalue -" in why
    stable = _compressed_lattice(1.0)
    S_p, L_p = stable.calc.spring_tensions(stable)
    lin = Linearisation(stable.positions, stable.calc.arrays, S_p, L_p, cell=stable.cell.array)
    assert policy.diagnose(policy.assembled(lin, free, np.tile(np.eye(3), (len(free), 1, 1))), free)[0] == "no decrease"


def _failing_after(newton, step, fold=None):
    """From ``step`` on, no linear solve succeeds (iterative only, no iteration, no retry); ``fold``: a spring
    turned inside out at that moment."""
    def sabotage():
        if newton.nsteps == step:
            newton.solver, newton.max_linear_iterations, newton.max_retries = "iterative", 0, 0
            if fold is not None:
                a = newton.atoms.calc.springs.pairs_p2[fold, 0]
                x = newton.atoms.get_positions()
                x[a] += 1.2 * newton.atoms.calc.springs.vectors(x, newton.atoms.cell.array)[fold]
                newton.atoms.set_positions(x)
    newton.attach(sabotage, interval=1)


def test_a_failed_relaxation_is_left_at_its_best_state(cell_net):
    atoms = _atoms(cell_net, 0.3)
    atoms.set_cell(atoms.cell * 0.97, scale_atoms=True)
    atoms.positions += np.random.default_rng(1).normal(scale=0.03, size=atoms.positions.shape)
    start_norm = np.linalg.norm(atoms.get_forces())
    newton = MSMNewton(atoms, logfile=None)
    norms = []
    newton.attach(lambda: norms.append(np.linalg.norm(atoms.get_forces())), interval=1)
    _failing_after(newton, 2)
    with pytest.raises(ConvergenceError, match=r"the atoms are left at the best state found \(force norm .* at step") as error:
        newton.run(fmax=1e-12, steps=50)
    assert error.value.left_at == "best" and error.value.folded_p.size == 0
    assert np.linalg.norm(atoms.get_forces()) == pytest.approx(min(norms), rel=1e-12)
    assert min(norms) < start_norm


def test_a_failed_relaxation_names_its_folded_springs_and_never_leaves_them(cell_net):
    atoms = _atoms(cell_net, 0.3)
    start = atoms.get_positions()
    newton = MSMNewton(atoms, logfile=None)
    p = int(np.argmin(atoms.calc.springs.rest_length_p))
    atoms.positions += np.random.default_rng(2).normal(scale=0.02, size=atoms.positions.shape)
    start = atoms.get_positions()
    _failing_after(newton, 1, fold=p)
    with pytest.raises(ConvergenceError, match=r"spring\(s\) folded \(turned inside out relative to the run's start\) "
                                               r"there: \[") as error:
        newton.run(fmax=1e-12, steps=50)
    assert p in error.value.folded_p
    cell = atoms.cell.array
    assert not inverted_springs(atoms.calc.springs, start, atoms.positions, cell, cell).any()
    assert error.value.left_at in ("best", "start")
    if error.value.left_at == "start":
        assert np.array_equal(atoms.positions, start)


def test_an_unconverged_run_with_folded_springs_warns(cell_net):
    """Out of steps is ASE's False (the atoms stay, so the run can go on), but not silently folded."""
    atoms = _atoms(cell_net, 0.3)
    atoms.positions += np.random.default_rng(3).normal(scale=0.02, size=atoms.positions.shape)
    newton = MSMNewton(atoms, logfile=None)
    p = int(np.argmin(atoms.calc.springs.rest_length_p))

    def fold():
        if newton.nsteps == 1:
            x = atoms.get_positions()
            x[atoms.calc.springs.pairs_p2[p, 0]] += 1.2 * atoms.calc.springs.vectors(x, atoms.cell.array)[p]
            atoms.set_positions(x)
    newton.attach(fold, interval=1)
    with pytest.warns(FoldedSpringsWarning, match=r"stopped unconverged after 2 steps with \d+ spring\(s\) folded"):
        assert not newton.run(fmax=1e-12, steps=2)
    assert p in newton.folded_p
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet = _atoms(cell_net, 0.3)
        quiet.positions += np.random.default_rng(3).normal(scale=0.02, size=quiet.positions.shape)
        assert not MSMNewton(quiet, logfile=None).run(fmax=1e-12, steps=1)  # unconverged, unfolded: no warning


def test_D_near_its_upper_limit_is_answered_by_the_direct_solve(cell_net):
    """Issue 18's first case: at D = 0.9999 BiCGSTAB stalls (regular but ill-conditioned); "auto" falls back
    to the LU, whose tensor is stable with K -> 0 as (1 - D) (the relaxed K vanishes at the kernel's limit)."""
    material = Material(K=100.0, nu=0.3)
    springs = cell_net.with_stiffness(material, "kL")
    K = {}
    for D in (0.9999, 0.99999):
        atoms = cell_net.make_atoms(constrained=False)
        atoms.calc = MSMCalculator(springs, D=D)
        # BiCGSTAB's own stop or the policy's residual check (which one depends on the rounding: numba, numpy)
        with pytest.raises(policy.NotConvergedError, match=r"relative residual [-+.e\d]+ after \d+ iterations"):
            elastic_tensor(atoms, solver="iterative")
        result = elastic_tensor(atoms, solver="auto")
        assert result.solver == "direct" and result.stable
        K[D] = result.K
    assert K[0.99999] / K[0.9999] == pytest.approx(0.1, rel=0.05)
