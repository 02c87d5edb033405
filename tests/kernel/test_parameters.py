"""MSMCalculator parameters as ASE expects: set() / assignment take effect, todict() rebuilds."""
import numpy as np
import pytest
from ase.calculators.calculator import Calculator
from ase.io.jsonio import decode, encode
from conftest import jiggle

from ase_msm import Material, MSMCalculator, SpringTable


@pytest.fixture
def strained_atoms(small_random):
    material = Material(K=100.0, nu=0.3)
    springs = small_random.with_stiffness(material, "k")
    atoms = small_random.atoms
    atoms.calc = MSMCalculator(springs, material=material)
    atoms.positions = jiggle(atoms.positions, 0.02)
    return atoms, springs, material


def fresh_forces(atoms, **parameters):
    other = atoms.copy()
    other.calc = MSMCalculator(**parameters)
    return other.get_forces()


def test_parameters_hold_the_settings(strained_atoms):
    atoms, springs, material = strained_atoms
    calc = atoms.calc
    assert isinstance(calc, Calculator)
    assert calc.parameters["springs"] is springs  # by reference, not a copy
    assert calc.parameters["material"] is material and calc.parameters["D"] is None
    assert calc.parameters["min_length_ratio"] == MSMCalculator.default_parameters["min_length_ratio"]
    assert calc.D == material.D


def test_assigning_a_table_takes_effect(strained_atoms):
    atoms, springs, material = strained_atoms
    before = atoms.get_forces().copy()
    atoms.calc.springs = springs.replace(stiffness=2.0 * springs.stiffness_p)
    assert atoms.calc.results == {}  # results dropped at once
    np.testing.assert_allclose(atoms.get_forces(), 2.0 * before, rtol=1e-12, atol=1e-12)


def test_set_material_changes_D_and_forces(strained_atoms):
    atoms, springs, _ = strained_atoms
    atoms.get_forces()
    other = Material(K=100.0, nu=0.4)
    changed = atoms.calc.set(material=other)
    assert "material" in changed and atoms.calc.results == {}
    assert atoms.calc.D == other.D
    np.testing.assert_allclose(atoms.get_forces(), fresh_forces(atoms, springs=springs, material=other),
                               rtol=0, atol=1e-12)
    atoms.calc.D = 0.0  # D given directly clears the material
    assert atoms.calc.material is None and atoms.calc.D == 0.0
    np.testing.assert_allclose(atoms.get_forces(), fresh_forces(atoms, springs=springs, D=0.0), rtol=0, atol=1e-12)


def test_volume_and_min_length_ratio_take_effect(strained_atoms):
    atoms, _, _ = strained_atoms
    stress = atoms.get_stress().copy()
    atoms.calc.volume = 2.0 * atoms.get_volume()
    np.testing.assert_allclose(atoms.get_stress(), stress / 2.0, rtol=1e-12)
    atoms.calc.set(min_length_ratio=0.9999)
    with pytest.raises(ValueError, match="below min_length_ratio=0.9999"):
        atoms.get_forces()


def test_set_same_value_keeps_results(strained_atoms):
    atoms, springs, _ = strained_atoms
    atoms.get_forces()
    assert atoms.calc.set(springs=springs) == {}
    assert "forces" in atoms.calc.results


@pytest.mark.parametrize("bad, message", [
    (dict(D=1.0), r"D=1.0 is outside"), (dict(volume=-1.0), r"volume=-1.0 must be"),
    (dict(min_length_ratio=1.0), r"min_length_ratio=1.0 must lie"), (dict(springs=[1, 2]), "springs must be"),
    (dict(material=Material(K=1, nu=0.1), D=0.1), "exactly one"), (dict(material=None), "exactly one"),
])
def test_bad_settings_raise_and_change_nothing(strained_atoms, bad, message):
    atoms, springs, material = strained_atoms
    with pytest.raises(ValueError, match=message):
        atoms.calc.set(**bad)
    assert atoms.calc.springs is springs and atoms.calc.material is material


def test_todict_rebuilds_identical_forces(strained_atoms):
    atoms, springs, material = strained_atoms
    atoms.calc.set(volume=123.0)
    dct = atoms.calc.todict(springs=True)
    assert set(dct) == {"springs", "material", "volume"}  # min_length_ratio is the default
    rebuilt = MSMCalculator(**dct)
    assert isinstance(rebuilt.springs, SpringTable) and rebuilt.material == material
    other = atoms.copy()
    other.calc = rebuilt
    assert np.array_equal(other.get_forces(), atoms.get_forces())
    assert np.array_equal(other.get_stress(), atoms.get_stress())
    other.calc = MSMCalculator(**decode(encode(dct)))  # through ASE's JSON (ase.db, .json files)
    assert np.array_equal(other.get_forces(), atoms.get_forces())


def test_plain_todict_is_small_and_names_the_rest(strained_atoms):
    atoms, springs, material = strained_atoms
    atoms.calc.set(volume=123.0, min_length_ratio=0.01)
    dct = atoms.calc.todict()
    assert dct == {"material": material.todict(), "volume": 123.0, "min_length_ratio": 0.01}
    assert len(encode(dct)) < 200  # what ASE writes into every trajectory frame and ase.db row
    atoms.calc.D = 0.1
    assert atoms.calc.todict() == {"D": 0.1, "volume": 123.0, "min_length_ratio": 0.01}
    rebuilt = MSMCalculator(springs, **atoms.calc.todict())
    assert rebuilt.D == 0.1 and rebuilt.volume == 123.0 and rebuilt.min_length_ratio == 0.01


@pytest.mark.parametrize("make", [
    lambda springs: MSMCalculator(springs, D=0.0, foo=1),
    lambda springs: MSMCalculator(springs, D=0.0).set(fmax=1e-3),
])
def test_unknown_keywords_raise_naming_them(strained_atoms, make):
    _, springs, _ = strained_atoms
    with pytest.raises(TypeError, match=r"no parameter '(foo|fmax)'; the parameters are springs, material, D, "
                                         r"volume, min_length_ratio"):
        make(springs)


def test_ase_base_keywords_still_work(strained_atoms, tmp_path):
    atoms, springs, _ = strained_atoms
    other = atoms.copy()
    calc = MSMCalculator(springs, D=0.0, label="msm", directory=str(tmp_path), atoms=other)
    assert other.calc is calc and calc.directory == str(tmp_path) and calc.label.endswith("msm")
    assert np.isfinite(other.get_potential_energy())


def test_material_K_acts_only_through_the_table(strained_atoms):
    atoms, springs, material = strained_atoms
    before = atoms.get_forces().copy()
    stiffer = Material(K=2 * material.K, nu=material.nu)  # same nu: same D, other K
    assert stiffer.D == material.D
    atoms.calc.set(material=stiffer)
    assert np.array_equal(atoms.get_forces(), before)  # K lives in the spring table only
    assert "only this D is used" in repr(atoms.calc)
    assert f"k {springs.stiffness_p.min():.4g}..{springs.stiffness_p.max():.4g}" in repr(atoms.calc)
    assert "Only the material's D is used" in MSMCalculator.__doc__


def test_reprs_show_the_physics(strained_atoms):
    atoms, springs, material = strained_atoms
    text = repr(atoms.calc)
    assert f"{len(springs)} springs" in text and f"{springs.n_nodes} nodes" in text
    assert f"D={material.D:.6g}" in text
    for name in ("K", "nu", "C", "D", "E"):
        assert f"{name}={getattr(material, name):.6g}" in repr(material)


def test_trajectory_frames_and_db_rows_stay_small(strained_atoms, tmp_path):
    """ASE writes calc.todict() into every Trajectory frame and ase.db row: no spring table there."""
    import ase.io
    from ase.db import connect
    from ase.optimize import FIRE

    atoms, springs, material = strained_atoms
    table_bytes = sum(a.nbytes for a in springs.save_arrays().values())
    FIRE(atoms, trajectory=str(tmp_path / "r.traj"), logfile=None).run(fmax=1e-12, steps=9)
    frames = ase.io.read(tmp_path / "r.traj", ":")
    assert len(frames) == 10
    per_frame = (tmp_path / "r.traj").stat().st_size / len(frames)
    positions_bytes = atoms.positions.nbytes
    assert per_frame < 4 * positions_bytes + 4096 < table_bytes  # positions, forces, stress, momenta
    assert frames[-1].calc.name == "msm" and frames[-1].calc.parameters == atoms.calc.todict()
    assert np.array_equal(frames[-1].get_forces(apply_constraint=False), atoms.get_forces(apply_constraint=False))
    with connect(tmp_path / "r.db") as db:
        row_id = db.write(atoms)
    row = connect(tmp_path / "r.db").get(row_id)
    assert row.calculator == "msm" and row.calculator_parameters == atoms.calc.todict()


def test_the_backend_is_a_calculator_parameter(small_random):
    """MSMCalculator(backend=...) picks the kernel from the registry: the numpy backend gives
    the compiled forces; the name travels in todict() and set() validates it."""
    from ase_msm.kernel.forces import BACKENDS

    springs = small_random.with_stiffness(Material(K=100.0, nu=0.4))
    atoms = small_random.make_atoms(constrained=False)
    atoms.positions = jiggle(atoms.positions * 1.01, 0.01)
    atoms.calc = MSMCalculator(springs, D=0.3)
    compiled = atoms.get_forces(), atoms.get_stress()
    assert atoms.calc.backend == "compiled" and "backend" not in atoms.calc.todict()
    atoms.calc.set(backend="reference")
    assert "forces" not in atoms.calc.results and atoms.calc.arrays.backend == "reference"
    reference = atoms.get_forces(), atoms.get_stress()
    for a, b in zip(compiled, reference):
        assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()
    again = MSMCalculator(**atoms.calc.todict(springs=True))
    assert again.backend == "reference" and again.todict()["backend"] == "reference"
    with pytest.raises(ValueError, match="backend='gpu'; choose one of " + ", ".join(BACKENDS)):
        MSMCalculator(springs, D=0.3, backend="gpu")
