"""A tuned table carries the D it was tuned for (issue 18): recorded, kept through files and rows, and
a calculator with another D refuses it unless told otherwise."""
import pytest

from ase_msm import Material, MSMCalculator, Network, SpringTable, random_network, results
from ase_msm.io.aseio import read_msm_network
from ase_msm.tuning import ikl_tune, kl_const, kl_tune
from ase_msm.tuning.calibrate import elastic_tune


@pytest.fixture(scope="module")
def cube():
    return random_network(box=(4.0, 4.0, 4.0), seed=1)


@pytest.fixture(scope="module")
def tuned(cube):
    material = Material(K=100.0, nu=0.35)
    table, _ = kl_tune(cube, kl_const(cube, material)[0], material, max_iter=5)
    return material, table


def test_tunings_record_their_D(cube, tuned):
    material, table = tuned
    assert table.tuned_D == pytest.approx(material.D) and "tuned for D = " in repr(table)
    assert kl_const(cube, material)[0].tuned_D is None  # kL const holds for any D
    assert kl_tune(cube, table.replace(), D=-0.2, max_iter=1)[0].tuned_D == -0.2
    assert ikl_tune(cube, table.replace(), material, max_iter=1)[0].tuned_D == pytest.approx(material.D)
    assert table.replace(stiffness=table.stiffness_p * 2).tuned_D is None  # new stiffness: not the tuned one


def test_a_calculator_with_another_D_refuses_a_tuned_table(tuned):
    material, table = tuned
    other = Material(K=100.0, nu=0.25)
    with pytest.raises(ValueError, match=rf"tuned for D = {material.D:.10g} but the calculator is given D = 0 "
                                         r"\(material=Material.*\); use D=.*, or allow_other_D=True"):
        MSMCalculator(table, material=other)
    with pytest.raises(ValueError, match=r"tuned for D = .* given D = 0.1 \(D=0.1\)"):
        MSMCalculator(table, D=0.1)
    calc = MSMCalculator(table, material=material)
    with pytest.raises(ValueError, match="tuned for D"):
        calc.set(material=other)
    assert calc.D == pytest.approx(material.D) and calc.material is material  # the refused set changed nothing
    assert MSMCalculator(table, material=other, allow_other_D=True).D == 0.0
    rebuilt = MSMCalculator(**MSMCalculator(table, D=0.1, allow_other_D=True).todict(springs=True))
    assert rebuilt.parameters["allow_other_D"] and rebuilt.springs.tuned_D == table.tuned_D


def test_the_recorded_D_survives_files_dicts_and_rows(cube, tuned, tmp_path):
    material, table = tuned
    assert SpringTable.fromdict(table.todict()).tuned_D == table.tuned_D
    cube.save(tmp_path / "t.npz", springs=table)
    assert Network.load(tmp_path / "t.npz").springs.tuned_D == table.tuned_D
    atoms = read_msm_network(str(tmp_path / "t.npz"))  # no D stored: the table's
    assert atoms.calc.D == table.tuned_D and atoms.info["msm_D"] == table.tuned_D
    state = cube.atoms
    state.calc = MSMCalculator(table, material=material)
    row = results.write_row(tmp_path / "r.db", cube, table, state, material=material)
    assert results.read_row(tmp_path / "r.db", row)[1].tuned_D == table.tuned_D
    with pytest.raises(ValueError, match="tuned_D=1.5 is outside"):
        SpringTable([[0, 1]], 1.0, [1.0], tuned_D=1.5)


def test_elastic_tune_records_its_D_and_measures_the_unreachable_range():
    table = random_network(box=(3.0, 3.0, 3.0), seed=2, pbc=True).springs

    def soft(network, springs, D):  # relaxed nu rises with D and saturates below 0.45
        K, nu = 1.0, 0.2 + 0.2 * (D + 0.5) / 1.5
        return K, 3 * K * (1 - 2 * nu) / (2 * (1 + nu))

    tuned, report = elastic_tune(None, table, Material(K=1.0, nu=0.3), moduli=soft, xtol=1e-12)
    assert tuned.tuned_D == report.D
    from ase_msm.static.policy import UnreachableError
    with pytest.raises(UnreachableError, match=r"gives the relaxed nu = 0.45: over D = -0.4999 .. 0.9999 the network "
                                               r"gives nu = 0.2000.* .. 0.3999") as error:
        elastic_tune(None, table, Material(K=1.0, nu=0.45), moduli=soft)
    lo, hi = error.value.reachable
    assert error.value.reason == "unreachable" and lo == pytest.approx(0.2, abs=1e-3) and hi == pytest.approx(0.4, abs=1e-3)
