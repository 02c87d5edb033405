"""ase_msm.io.results: one ase.db row per state, rebuilt bit for bit; transactional writes."""
import subprocess
import sys

import numpy as np
import pytest
from ase.db import connect

from ase_msm import Material, MSMCalculator, random_network, results
from ase_msm.scenes import expand
from ase_msm.tuning import TuningReport


@pytest.fixture(scope="module")
def state():
    network = random_network(box=(4.0, 4.0, 4.0), seed=3)
    material = Material(K=100.0, nu=0.3)
    springs = network.with_stiffness(material, "kL")
    atoms = network.atoms
    atoms.calc = MSMCalculator(springs, material=material)
    expand(atoms, 0.01)
    atoms.positions += np.random.default_rng(0).normal(scale=1e-3, size=atoms.positions.shape)
    return network, springs, material, atoms


def test_round_trip_is_bit_for_bit(tmp_path, state):
    network, springs, material, atoms = state
    tuning = TuningReport("kL-tune", s_kl=[0.1, 0.001], iterations=7, stop_reason="target")
    metrics = dict(steps=3, converged=True, fmax=1e-9, times=dict(relax=0.25), profile=np.linspace(0, 1, 5),
                   tuning=tuning, atoms=atoms)
    row_id = results.write_row(tmp_path / "r.db", network, springs, atoms, scene="cube", variant="kL-tune",
                               seed=3, metrics=metrics)
    net2, springs2, atoms2 = results.read_row(tmp_path / "r.db", row_id)
    assert np.array_equal(atoms2.positions, atoms.positions)
    assert np.array_equal(net2.positions, network.positions) and np.array_equal(net2.inner, network.inner)
    assert np.array_equal(net2.box, network.box) and net2.cutoff == network.cutoff
    for name in ("pairs_p2", "stiffness_p", "rest_length_p"):
        assert np.array_equal(getattr(springs2, name), getattr(springs, name))
    assert atoms2.calc.material == material
    assert np.array_equal(atoms2.get_forces(), atoms.get_forces())
    assert np.array_equal(atoms2.get_stress(), atoms.get_stress())
    assert np.array_equal(atoms2.constraints[0].index, atoms.constraints[0].index)
    row = connect(tmp_path / "r.db").get(row_id)
    assert np.array_equal(row.forces, atoms.get_forces(apply_constraint=False))  # stored without constraints
    assert (row.scene, row.variant, row.seed, row.steps, row.times_relax) == ("cube", "kL-tune", 3, 3, 0.25)
    assert row.metric_fmax == 1e-9  # 'fmax' is reserved by ase.db
    assert np.array_equal(row.data.arrays["profile"], metrics["profile"])
    assert (row.tuning_iterations, row.tuning_stop_reason) == (7, "target")
    assert np.array_equal(row.data.arrays["tuning_s_kl"], tuning.s_kl) and "atoms" not in row.data.arrays
    assert row.material_K == pytest.approx(100.0) and row.D == material.D
    assert row.calculator == "msm" and row.calculator_parameters["material"]["D"] == material.D


def test_D_only_row_and_selection(tmp_path, state):
    network, springs, _, atoms = state
    db = tmp_path / "r.db"
    results.write_row(db, network, springs, atoms, D=0.1, variant="a")
    atoms = atoms.copy()
    atoms.calc = MSMCalculator(springs, D=-0.2, volume=50.0)
    results.write_row(db, network, springs, atoms, D=-0.2, variant="b")
    _, _, atoms_b = results.read_row(db, "variant=b")
    assert atoms_b.calc.material is None and atoms_b.calc.D == -0.2 and atoms_b.calc.volume == 50.0
    assert np.array_equal(atoms_b.get_stress(), atoms.get_stress())
    with pytest.raises(ValueError, match=r"^selection 'D<1' matches more than one row of "):
        results.read_row(db, "D<1")
    with pytest.raises(ValueError, match=r"^selection None variant='c' matches no row of "):
        results.read_row(db, variant="c")
    with pytest.raises(ValueError, match=r"^selection 'variant=c,seed=1' matches no row of ") as error:
        results.read_row(db, "variant=c,seed=1")
    assert "  " not in str(error.value)


def test_variant_names_with_a_space_select_as_documented(tmp_path, state):
    network, springs, material, atoms = state
    db = tmp_path / "r.db"
    for variant in ("k const", "kL const"):
        results.write_row(db, network, springs, atoms, material=material, variant=variant, seed=1)
    for selection, query in (("variant=k const,seed=1", {}), (None, dict(variant="k const", seed=1))):
        _, _, found = results.read_row(db, selection, **query)
        assert np.array_equal(found.positions, atoms.positions)
    assert [row.variant for row in connect(db).select("variant=k const")] == ["k const"]
    listing = subprocess.run([sys.executable, "-m", "ase", "db", str(db), "variant=k const", "-c", "id,variant"],
                             capture_output=True, text=True, check=True).stdout
    assert "k const" in listing and "kL const" not in listing and "Rows: 1" in listing


def test_interrupted_run_keeps_finished_rows(tmp_path, state):
    network, springs, material, atoms = state
    db = tmp_path / "r.db"

    def run():
        for seed in range(5):
            if seed == 2:
                raise KeyboardInterrupt
            results.write_row(db, network, springs, atoms, material=material, seed=seed)

    with pytest.raises(KeyboardInterrupt):
        run()
    assert [row.seed for row in connect(db).select()] == [0, 1]
    _, _, again = results.read_row(db, seed=1)
    assert np.array_equal(again.get_forces(), atoms.get_forces())


def test_ase_db_cli_lists_runs(tmp_path, state):
    network, springs, material, atoms = state
    db = tmp_path / "r.db"
    for variant in ("k", "kL-tune", "kL-tune"):
        results.write_row(db, network, springs, atoms, variant=variant, scene="cube")
    out = subprocess.run([sys.executable, "-m", "ase", "db", str(db), "variant=kL-tune", "-c", "id,variant,scene,calculator"],
                         capture_output=True, text=True, check=True).stdout
    assert "Rows: 2" in out and out.count("kL-tune") == 2 and out.count("msm") == 2


def test_write_row_needs_the_dispersion(tmp_path, state):
    network, springs, _, atoms = state
    bare = atoms.copy()
    with pytest.raises(ValueError, match="material= or D="):
        results.write_row(tmp_path / "r.db", network, springs, bare)
