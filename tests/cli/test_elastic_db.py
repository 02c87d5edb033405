"""``ase-msm elastic --db FILE``: one ase.db row per run, the moduli as key-value pairs, the state rebuilt."""
import numpy as np
import pytest
from ase.db import connect

from ase_msm import Material, MSMCalculator, cli, elastic_tensor, moduli, random_network
from ase_msm.io import results


@pytest.fixture(scope="module")
def periodic_file(tmp_path_factory):
    """(path, network, springs): a periodic 3^3 network, k const by Eq. 15 over the cell, stored with D = 0.2."""
    net = random_network(box=(3.0,) * 3, seed=3, pbc=True)
    springs, path = net.with_stiffness(Material(K=80.0, nu=0.3), "k"), tmp_path_factory.mktemp("db") / "net.npz"
    net.save(str(path), D=0.2, springs=springs)
    return str(path), net, springs


def test_elastic_writes_one_row_per_run_with_the_moduli(periodic_file, tmp_path, capsys):
    path, net, springs = periodic_file
    db = str(tmp_path / "r.db")
    assert cli.main(["elastic", path, "--nu", "0.4", "--db", db]) == 0
    assert f"of {db}" in capsys.readouterr().out
    atoms = net.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(springs, D=Material(K=1.0, nu=0.4).D)
    expected = elastic_tensor(atoms)
    row = connect(db).get(scene="elastic")
    assert row.D == pytest.approx(atoms.calc.D, rel=1e-15)
    assert row.relaxed_moduli_K == pytest.approx(expected.K, rel=1e-12)
    assert row.relaxed_moduli_nu == pytest.approx(expected.nu, rel=1e-12)
    assert np.allclose(row.data["arrays"]["relaxed"], expected.relaxed, rtol=1e-12, atol=1e-12)
    assert np.allclose(row.data["arrays"]["affine"], expected.affine, rtol=1e-12, atol=1e-12)
    network, table, state = results.read_row(db, scene="elastic")  # the state rebuilds bit for bit
    assert np.array_equal(network.positions, net.positions) and np.array_equal(table.stiffness_p, springs.stiffness_p)
    assert state.calc.D == atoms.calc.D

    assert cli.main(["elastic", path, "--affine", "--quiet", "--db", db]) == 0  # the file's D; no relaxed tensor
    assert capsys.readouterr().out == ""
    rows = list(connect(db).select(scene="elastic", sort="id"))
    assert len(rows) == 2  # a database collects rows
    assert rows[1].D == 0.2 and "relaxed_moduli_K" not in rows[1].key_value_pairs
    atoms.calc = MSMCalculator(springs, D=0.2)
    assert rows[1].affine_moduli_K == pytest.approx(moduli(elastic_tensor(atoms, relaxed=False).affine)["K"], rel=1e-12)
