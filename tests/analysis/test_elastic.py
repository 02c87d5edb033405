"""The elastic tensor of periodic networks: analytic lattice, matscipy, finite strain differences."""
import numpy as np
import pytest
from ase import Atoms
from ase.calculators.emt import EMT
from ase.constraints import FixAtoms
from ase.optimize import FIRE
from conftest import exits_with_usage_error, periodic_table

from ase_msm.analysis.elastic import elastic_tensor, moduli, strain_differences
from ase_msm.kernel.calculator import MSMCalculator
from ase_msm.model.material import Material
from ase_msm.model.springs import SpringTable
from ase_msm.static.newton import MSMNewton


def periodic_atoms(x_n3, box, springs, D):
    atoms = Atoms(["X"] * len(x_n3), positions=x_n3, cell=box, pbc=True)
    atoms.calc = MSMCalculator(springs, D=D)
    return atoms


def cubic_lattice(a, k1, k2, n=3):
    """A periodic simple cubic lattice, nearest (k1) and next-nearest (k2) neighbour springs."""
    x_n3 = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3) * a
    box = np.full(3, n * a)
    springs = periodic_table(x_n3, box, 1.45 * a)
    return x_n3, box, springs.replace(stiffness=np.where(springs.rest_length_p < 1.2 * a, k1, k2))


def lattice_tensor(a, k1, k2, D):
    """Derived in docs/elastic.md: C11 = (1-|D|)(k1 + 2 k2)/a + X, C12 = (1-|D|) k2/a + X,
    C44 = (1-|D|) k2/a, with the dispersive X = D (k1 + 4 k2) / (3a)."""
    direct, X = 1.0 - abs(D), D * (k1 + 4 * k2) / (3 * a)
    C = np.zeros((6, 6))
    C[:3, :3] = direct * k2 / a + X
    C[range(3), range(3)] = direct * (k1 + 2 * k2) / a + X
    C[range(3, 6), range(3, 6)] = direct * k2 / a
    return C


@pytest.fixture(scope="module")
def network():
    """A small random periodic network (RSA with minimum-image distances), random stiffness."""
    rng = np.random.default_rng(1)
    box = np.array([2.6, 2.8, 3.0])
    x_n3 = np.empty((0, 3))
    for point in rng.random((4000, 3)) * box:
        d = x_n3 - point
        d -= np.round(d / box) * box
        if not len(x_n3) or np.min(np.einsum("nc,nc->n", d, d)) >= 0.46**2:
            x_n3 = np.vstack([x_n3, point])
    springs = periodic_table(x_n3, box, 0.885)
    return x_n3, box, springs.replace(stiffness=rng.uniform(0.5, 2.0, len(springs)))


@pytest.mark.parametrize("D", [0.0, 0.3, -0.3])
def test_cubic_lattice_matches_its_analytic_tensor(D):
    a, k1, k2 = 1.3, 2.0, 0.7
    x_n3, box, springs = cubic_lattice(a, k1, k2)
    result = elastic_tensor(periodic_atoms(x_n3, box, springs, D))
    C = lattice_tensor(a, k1, k2, D)
    assert np.allclose(result.affine, C, rtol=0, atol=1e-10 * C.max())
    assert np.allclose(result.relaxed, C, rtol=0, atol=1e-10 * C.max())  # every node is a centre of inversion
    assert result.zener == pytest.approx(2 * k2 / (k1 + k2))  # 2 C44 / (C11 - C12)


@pytest.mark.parametrize("D", [0.0, 0.4, -0.3])
def test_cubic_lattice_with_one_k_is_the_material(D):
    """k1 = k2 = k: isotropic, with Eqs 9-13 for C = k / a (Eq. 15 of the lattice)."""
    a, k = 0.8, 1.7
    x_n3, box, springs = cubic_lattice(a, k, k)
    result = elastic_tensor(periodic_atoms(x_n3, box, springs, D))
    material = Material(C=k / a, D=D)
    assert result.C[0, 1] == pytest.approx(material.lam, rel=1e-12)
    assert result.C[3, 3] == pytest.approx(material.mu, rel=1e-12)
    for name in ("K", "G", "E", "nu"):
        assert getattr(result, name) == pytest.approx(getattr(material, "mu" if name == "G" else name), rel=1e-12)
    assert result.zener == pytest.approx(1.0, rel=1e-12)
    assert abs(result.universal_anisotropy) < 1e-12


def test_relaxed_tensor_matches_matscipy_at_D0(network):
    from matscipy.elasticity import fit_elastic_constants

    atoms = periodic_atoms(*network, 0.0)
    result = elastic_tensor(atoms)
    C, C_err = fit_elastic_constants(atoms, symmetry="triclinic", optimizer=FIRE, fmax=1e-7, delta=1e-3,
                                     verbose=False)
    assert np.all(np.abs(C - result.relaxed) <= C_err + 1e-6 * np.abs(C).max())
    assert np.abs(result.affine - result.relaxed).max() > 100 * np.abs(C - result.relaxed).max()  # relaxation matters


@pytest.mark.parametrize("D", [0.3, -0.3])
@pytest.mark.parametrize("stressed", [False, True])
def test_tensor_matches_strain_differences(network, D, stressed):
    """D != 0 (non-conservative forces); ``stressed``: rest lengths 3 % long and scattered, nodes
    relaxed in the fixed cell, so the reference carries a stress and the Birch terms count."""
    x_n3, box, springs = network
    if stressed:
        noise = np.random.default_rng(3).standard_normal(len(springs))
        springs = springs.replace(rest_length=springs.rest_length_p * (1.03 + 0.03 * noise))
    atoms = periodic_atoms(x_n3, box, springs, D)
    if stressed:
        MSMNewton(atoms, logfile=None).run(fmax=1e-11)
    result = elastic_tensor(atoms)
    scale = np.abs(result.affine).max()
    assert np.abs(strain_differences(atoms, relax=False) - result.affine).max() < 1e-6 * scale
    assert np.abs(strain_differences(atoms, relax=True) - result.relaxed).max() < 1e-6 * scale
    if stressed:  # the volume term -sigma tr(eps) is far above the agreement
        assert np.abs(result.stress).max() > 1e-2 * scale


def test_symmetry_of_the_tensor(network):
    """Symmetric where the forces derive from an energy (D = 0, or k L0^2 uniform); not otherwise."""
    x_n3, box, springs = network
    for D, table, symmetric in ((0.0, springs, True), (0.3, springs, False),
                                (0.3, springs.replace(stiffness=0.3 / springs.rest_length_p**2), True)):
        result = elastic_tensor(periodic_atoms(x_n3, box, table, D), solver="direct")  # exact, no Krylov residual
        for C in (result.affine, result.relaxed):
            asymmetry = np.abs(C - C.T).max() / np.abs(C).max()
            assert (asymmetry < 1e-12) if symmetric else (asymmetry > 1e-3), (D, asymmetry)


def test_krylov_solver_agrees_with_the_direct_one(network):
    atoms = periodic_atoms(*network, 0.3)
    direct = elastic_tensor(atoms, solver="direct")
    krylov = elastic_tensor(atoms, solver="krylov")
    assert np.allclose(krylov.relaxed, direct.relaxed, rtol=0, atol=1e-9 * np.abs(direct.relaxed).max())
    assert np.array_equal(krylov.affine, direct.affine)
    assert elastic_tensor(atoms, relaxed=False).relaxed is None


@pytest.mark.parametrize("solver", ["direct", "krylov"])
def test_a_node_without_springs_is_held_out(network, solver):
    """A node without springs carries no force: it is held out of the solve and every solver gives the
    tensor of the network without it (before issue 18 the two solvers refused it as floppy)."""
    x_n3, box, springs = network
    loose = SpringTable(springs.pairs_p2, springs.stiffness_p, springs.rest_length_p, n_nodes=len(x_n3) + 1,
                        shifts=springs.shift_p3, periodic=True)
    atoms = periodic_atoms(np.vstack([x_n3, box / 2]), box, loose, 0.2)
    base = elastic_tensor(periodic_atoms(x_n3, box, springs, 0.2), solver="direct").relaxed
    assert np.allclose(elastic_tensor(atoms, solver=solver).relaxed, base, rtol=0, atol=1e-8 * np.abs(base).max())


def test_moduli_of_an_isotropic_tensor():
    lam, mu = 1.3, 0.6
    C = np.zeros((6, 6))
    C[:3, :3] = lam
    C[range(6), range(6)] += [2 * mu] * 3 + [mu] * 3
    m = moduli(C)
    K = lam + 2 * mu / 3
    assert m["K"] == pytest.approx(K) and m["K_reuss"] == pytest.approx(K)
    assert m["G"] == pytest.approx(mu) and m["G_reuss"] == pytest.approx(mu)
    assert m["nu"] == pytest.approx(lam / (2 * (lam + mu)))
    assert m["E"] == pytest.approx(mu * (3 * lam + 2 * mu) / (lam + mu))
    with pytest.raises(ValueError, match=r"finite 6 x 6 matrix, got shape \(3, 3\)"):
        moduli(np.eye(3))
    with pytest.raises(ValueError, match="the stiffness is singular"):
        moduli(np.zeros((6, 6)))


def test_clear_errors(network):
    x_n3, box, springs = network
    atoms = periodic_atoms(x_n3, box, springs, 0.0)
    bare = atoms.copy()
    with pytest.raises(ValueError, match="atoms.calc is NoneType; elastic_tensor needs an MSMCalculator"):
        elastic_tensor(bare)
    bare.calc = EMT()
    with pytest.raises(ValueError, match="atoms.calc is EMT"):
        elastic_tensor(bare)
    free = Atoms(["X"] * 2, positions=[[0, 0, 0], [1, 0, 0]], cell=[3, 3, 3])
    free.calc = MSMCalculator(SpringTable([[0, 1]], 1.0, [1.0]), D=0.0)
    with pytest.raises(ValueError, match="needs a periodic network"):
        elastic_tensor(free)
    atoms.pbc = [True, True, False]
    with pytest.raises(ValueError, match=r"atoms.pbc is \[True, True, False\]"):
        elastic_tensor(atoms)
    atoms.pbc = True
    atoms.set_constraint(FixAtoms([0]))
    with pytest.raises(ValueError, match="moves every node; remove the constraints"):
        elastic_tensor(atoms)
    atoms.set_constraint(FixAtoms([]))  # holds nothing: fine
    elastic_tensor(atoms)
    with pytest.raises(ValueError, match="solver='lu'; choose one of"):
        elastic_tensor(atoms, solver="lu")
    atoms.positions[5] += 0.05  # out of equilibrium: the affine tensor only
    with pytest.raises(ValueError, match="the relaxed tensor needs the reference in equilibrium"):
        elastic_tensor(atoms)
    assert elastic_tensor(atoms, relaxed=False).relaxed is None
    atoms.calc.volume = 10.0
    with pytest.raises(ValueError, match="calc.volume=10 is fixed"):
        elastic_tensor(atoms, relaxed=False)



@pytest.mark.parametrize("D", [0.0, 0.3])
def test_spring_response_is_the_linearised_kernel(network, D):
    """dd_p = v_b - v_a gives -H v; the virial change is the finite difference of the kernel's."""
    from ase_msm.kernel.forces import KernelPass
    from ase_msm.kernel.jacobian import Linearisation

    x_n3, box, springs = network
    x_n3 = x_n3 + 0.03 * np.random.default_rng(5).standard_normal(x_n3.shape)  # tensions: geometric terms too
    atoms = periodic_atoms(x_n3, box, springs, D)
    last, cell = atoms.calc.kernel_pass(atoms), np.diag(box)
    lin = Linearisation(x_n3, atoms.calc.arrays, last.S_p, last.L_p, cell=cell)
    v_n3 = np.random.default_rng(4).standard_normal(x_n3.shape)
    df_n3, dS_p, dvirial_6 = lin.spring_response(v_n3[lin.b_p] - v_n3[lin.a_p])
    assert np.allclose(df_n3, -lin.matvec(v_n3), rtol=1e-13, atol=1e-13)
    h = 1e-6
    plus, minus = (KernelPass(x_n3 + s * h * v_n3, atoms.calc.arrays, cell=cell) for s in (1, -1))
    assert np.allclose(dvirial_6, (plus.virial - minus.virial) / (2 * h), rtol=1e-6, atol=1e-8)
    assert np.allclose(dS_p, (plus.S_p - minus.S_p) / (2 * h), rtol=1e-6, atol=1e-8)
    with pytest.raises(ValueError, match=r"spring vector changes have shape \(3, 3\)"):
        lin.spring_response(np.zeros((3, 3)))


def test_cli_refuses_a_free_network_and_bad_dispersion(capsys, tmp_path):

    from ase_msm import random_network

    path = str(tmp_path / "free.npz")
    random_network(box=(2.0, 2.0, 2.0), seed=1).save(path)
    exits_with_usage_error(capsys, ["elastic", path], "needs a periodic network")
    exits_with_usage_error(capsys, ["elastic", path, "--D", "1.5"], "D=1.5 is outside the open interval (-0.5, 1.0)")
    exits_with_usage_error(capsys, ["elastic", path, "--D", "0.1", "--nu", "0.3"], "not allowed with argument")
    exits_with_usage_error(capsys, ["elastic", str(tmp_path)], "is not a file")


def test_sheared_cell_matches_strain_differences(network):
    """A triclinic cell: the springs' cell-shift parts strain with the cell."""
    x_n3, box, springs = network
    F = np.eye(3) + 0.08 * np.array([[0, 1, 0.5], [0, 0, -0.7], [0, 0, 0]])
    atoms = periodic_atoms(x_n3 @ F.T, np.diag(box) @ F.T, springs, 0.3)
    MSMNewton(atoms, logfile=None).run(fmax=1e-11)  # the sheared springs, relaxed in the sheared cell
    result = elastic_tensor(atoms)
    scale = np.abs(result.affine).max()
    assert np.abs(strain_differences(atoms, relax=True) - result.relaxed).max() < 1e-6 * scale
    assert np.abs(strain_differences(atoms, relax=False) - result.affine).max() < 1e-6 * scale
    assert np.abs(result.stress).max() > 1e-3 * scale  # a stressed reference


def test_cli_prints_and_writes_the_tensor(periodic_file, capsys, tmp_path):
    """``ase-msm elastic`` on a periodic network file: the tensor, moduli and JSON are the library's."""
    import json

    from ase_msm import cli

    path, net, springs = periodic_file
    target = tmp_path / "c.json"
    assert cli.main(["elastic", path, "--nu", "0.4", "--json", str(target)]) == 0
    out = capsys.readouterr().out
    atoms = net.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(springs, D=Material(K=1.0, nu=0.4).D)
    expected = elastic_tensor(atoms)
    data = json.loads(target.read_text())
    assert np.allclose(data["relaxed"], expected.relaxed, rtol=1e-12, atol=1e-12)
    assert data["relaxed_moduli"]["K"] == pytest.approx(expected.K, rel=1e-12)
    assert f"{expected.K:10.5g}" in out and "relaxed d sigma / d e" in out and "D = 0.642857" in out
    assert cli.main(["elastic", path, "--affine", "--D", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "affine d sigma / d e" in out and "relaxed" not in out and "D = 0.1," in out
    assert cli.main(["elastic", path, "--quiet", "--json", str(tmp_path / "d.json")]) == 0  # the file's D
    assert capsys.readouterr().out == "" and json.loads((tmp_path / "d.json").read_text())["D"] == 0.2

    exits_with_usage_error(capsys, ["elastic", path, "--json", str(target)], "exists; pass --overwrite")


def test_scene_output_elastic_needs_a_periodic_network_file(tmp_path):
    from ase_msm import random_network
    from ase_msm.scenes import SceneError, run_scene, scene_from_dict
    from ase_msm.scenes.plan import effects

    with pytest.raises(SceneError, match="network.pbc = false: output elastic needs a periodic network"):
        scene_from_dict(dict(outputs=["elastic"]))
    with pytest.raises(SceneError, match=r"network.pbc = true: outputs \['bulk_stress'\] load the body at its borders"):
        scene_from_dict(dict(outputs=["elastic", "bulk_stress"], network=dict(pbc=True)))
    path = str(tmp_path / "free.npz")
    random_network(box=(4.0, 4.0, 4.0), seed=1).save(path)
    scene = scene_from_dict(dict(outputs=["elastic", "kl_score"], network=dict(kind="file", path=path)))
    assert effects(scene) == ["network", "stiffness", "kl_score", "elastic"]  # no load, no relaxation
    with pytest.raises(SceneError, match="outputs elastic: elastic_tensor needs a periodic network"):
        run_scene(scene)


@pytest.fixture(scope="module")
def periodic_file(tmp_path_factory):
    """random_network(pbc=True), Eq. 15 over the cell, saved with D = 0.2."""
    from ase_msm import random_network

    net = random_network(box=(2.8, 2.8, 2.8), seed=2, pbc=True)
    springs = net.with_stiffness(Material(K=50.0, nu=0.25), "kL")
    path = str(tmp_path_factory.mktemp("periodic") / "net.npz")
    net.save(path, D=0.2, springs=springs)
    return path, net, springs


def test_scene_output_elastic_on_a_periodic_network(periodic_file):
    from ase_msm.scenes import SceneError, run_scene, scene_from_dict

    path, net, springs = periodic_file
    scene = scene_from_dict(dict(outputs=["elastic"], network=dict(kind="file", path=path),
                                 material=dict(K=50.0, nu=0.3)))
    report = run_scene(scene)
    assert report["effects"] == ["network", "stiffness", "elastic"]
    material = Material(K=50.0, nu=0.3)
    atoms = net.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(net.with_stiffness(material, "k"), material=material)
    expected = elastic_tensor(atoms)
    metrics = report["metrics"]["elastic"]
    assert metrics["K"] == pytest.approx(expected.K, rel=1e-12)
    assert metrics["K_ratio"] == pytest.approx(expected.K / 50.0, rel=1e-12)
    assert 0.5 < metrics["K_ratio"] < 1.0 and metrics["K_affine"] == pytest.approx(50.0, rel=0.01)  # Eq. 15: affine
    built = run_scene(scene_from_dict(dict(outputs=["elastic"], material=dict(K=50.0, nu=0.3),
                                           network=dict(box=[2.8, 2.8, 2.8], seed=2, pbc=True))))
    assert built["metrics"]["elastic"]["K"] == metrics["K"]  # network.pbc = true builds the same periodic network
    with pytest.raises(SceneError, match="is a periodic network: outputs \\['bulk_stress'\\] load the body"):
        run_scene(scene_from_dict(dict(outputs=["bulk_stress"], network=dict(kind="file", path=path))))
    with pytest.raises(SceneError, match="network.pbc = true: applies to random and lattice networks"):
        scene_from_dict(dict(outputs=["elastic"], network=dict(kind="file", path=path, pbc=True)))
    with pytest.raises(SceneError, match=r"\[network\] random: cutoff=3.0 must be below half the periodic box"):
        run_scene(scene_from_dict(dict(outputs=["elastic"], network=dict(box=[5.0, 5.0, 5.0], cutoff=3.0, pbc=True))))


def wrapped_tensors(periodic_file, evaluate_between):
    path, net, springs = periodic_file
    atoms = net.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(springs, D=0.2)
    before = elastic_tensor(atoms, solver="direct")
    atoms.positions += [1.3, -0.4, 2.2]  # a rigid translation, then wrapped into the cell
    if evaluate_between:
        atoms.get_forces()
    atoms.wrap()
    return before.relaxed, elastic_tensor(atoms, solver="direct").relaxed


def test_translating_and_wrapping_changes_nothing(periodic_file):
    """The tensor is unchanged by a translation and atoms.wrap() (springs through the nearest images)."""
    before, after = wrapped_tensors(periodic_file, evaluate_between=True)
    assert np.allclose(after, before, rtol=0, atol=1e-11 * np.abs(before).max())


def test_translating_and_wrapping_in_one_step_changes_nothing(periodic_file):
    before, after = wrapped_tensors(periodic_file, evaluate_between=False)
    assert np.allclose(after, before, rtol=0, atol=1e-11 * np.abs(before).max())


def test_library_lattice_has_the_analytic_tensor():
    from ase_msm import cubic_lattice_network

    lattice = cubic_lattice_network((4, 4, 4), spacing=1.2, pbc=True)
    atoms = lattice.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(lattice.springs.replace(stiffness=np.where(lattice.springs.rest_length_p < 1.3, 2.0, 0.7)),
                               D=0.3)
    assert np.allclose(elastic_tensor(atoms).relaxed, lattice_tensor(1.2, 2.0, 0.7, 0.3), rtol=0, atol=1e-10)


def test_an_unstable_stiffness_is_flagged():
    """Born: a stiffness that is not positive definite (a tuned table can give a negative relaxed
    K) says so in the moduli and the report."""
    from ase_msm.analysis.elastic import ElasticTensor, moduli
    from ase_msm.cli.tables import elastic_report

    stable = lattice_tensor(1.0, 2.0, 0.7, 0.0)
    unstable = stable - 2.0 * np.abs(stable).max() * np.outer([1, 1, 1, 0, 0, 0], [1, 1, 1, 0, 0, 0]) / 3
    assert moduli(stable)["min_eigenvalue"] > 0 and moduli(unstable)["min_eigenvalue"] < 0
    assert moduli(unstable)["K"] < 0
    report = elastic_report(ElasticTensor(affine=stable, relaxed=unstable, stress=np.zeros(6), volume=1.0, D=0.0))
    assert "UNSTABLE: the relaxed stiffness" in report and "the affine" not in report.split("UNSTABLE")[1]


def test_cli_solver_choice_and_unstable_line(capsys, tmp_path):
    """``--solver`` picks the relaxation's solve (the report names who answered); an unstable tensor prints
    its UNSTABLE line (and no Python warning on top); a bad choice is a usage error."""
    from ase_msm import cubic_lattice_network
    from ase_msm.cli import main

    net = cubic_lattice_network((4, 4, 4), pbc=True)
    path, squeezed = str(tmp_path / "lattice.npz"), str(tmp_path / "squeezed.npz")
    net.save(path)
    net.save(squeezed, springs=net.springs.replace(rest_length=net.springs.rest_length_p * 1.3))
    for solver in ("direct", "iterative"):
        assert main(["elastic", path, "--solver", solver]) == 0
        out = capsys.readouterr().out
        assert f"solver {solver}" in out and "UNSTABLE" not in out
    assert main(["elastic", squeezed]) == 0
    captured = capsys.readouterr()
    assert "UNSTABLE: the relaxed stiffness is not positive definite" in captured.out
    assert "UnstableTensorWarning" not in captured.err
    exits_with_usage_error(capsys, ["elastic", path, "--solver", "lu"], "invalid choice: 'lu'")
