"""The msm-network reader and writer (ase_msm.io.aseio) called directly; ASE's discovery is in test_plugin."""
import numpy as np
import pytest

from ase_msm import Material, MSMCalculator, Network
from ase_msm.io.aseio import read_msm_network, write_msm_network


def test_round_trip_keeps_network_and_dispersion(tmp_path, small_random):
    path = tmp_path / "net.npz"
    small_random.save(path)
    atoms = read_msm_network(str(path))
    assert atoms.info == {"msm_cutoff": small_random.cutoff, "msm_D": 0.0}  # no D stored: plain springs
    atoms.calc.material = Material(K=100.0, nu=0.3)
    atoms.positions *= 1.01
    write_msm_network(str(tmp_path / "moved.npz"), atoms)
    again = read_msm_network(str(tmp_path / "moved.npz"))
    assert again.info["msm_D"] == Material(K=100.0, nu=0.3).D
    assert np.array_equal(again.positions, atoms.positions)
    assert np.array_equal(again.calc.springs.pairs_p2, small_random.springs.pairs_p2)
    assert np.array_equal(again.calc.springs.rest_length_p, small_random.springs.rest_length_p)
    assert np.array_equal(again.get_array("inner"), atoms.get_array("inner"))
    assert len(Network.load(tmp_path / "moved.npz")) == len(small_random)


def test_writer_and_save_refuse_what_they_cannot_store(tmp_path, small_random):
    atoms = small_random.atoms
    with pytest.raises(ValueError, match="needs atoms whose calc is an MSMCalculator"):
        write_msm_network(str(tmp_path / "a.npz"), atoms)
    atoms.calc = MSMCalculator(small_random.springs, D=0.0)
    del atoms.info["msm_cutoff"]
    with pytest.raises(ValueError, match="msm_cutoff"):
        write_msm_network(str(tmp_path / "a.npz"), atoms)
    with pytest.raises(ValueError, match="D=1.5 is outside"):
        small_random.save(tmp_path / "b.npz", D=1.5)
    other = Network(small_random.positions[:-1], type(small_random.springs)(
        [[0, 1]], 1.0, [1.0], n_nodes=len(small_random) - 1), small_random.box, small_random.cutoff)
    with pytest.raises(ValueError, match=f"for the network's {len(small_random)} nodes"):
        small_random.save(tmp_path / "c.npz", springs=other.springs)
    assert not any(tmp_path.iterdir())


def test_ase_writes_a_fresh_networks_atoms_with_its_stiffened_table(tmp_path, small_random):
    import ase.io

    material = Material(K=100.0, nu=0.3)
    stiff = small_random.with_stiffness(material, "kL")
    atoms = small_random.atoms  # carries info["msm_cutoff"]
    assert atoms.info["msm_cutoff"] == small_random.cutoff
    atoms.calc = MSMCalculator(stiff, material=material)
    ase.io.write(tmp_path / "x.npz", atoms)
    again = ase.io.read(tmp_path / "x.npz")
    assert np.array_equal(again.calc.springs.stiffness_p, stiff.stiffness_p)
    assert again.calc.D == material.D
    assert np.array_equal(again.get_forces(), atoms.get_forces())


def test_save_stores_a_given_table_bit_for_bit(tmp_path, small_random):
    stiff = small_random.with_stiffness(Material(K=100.0, nu=0.3), "kL")
    small_random.save(tmp_path / "s.npz", springs=stiff, D=0.1)
    loaded = Network.load(tmp_path / "s.npz")
    for name in ("pairs_p2", "stiffness_p", "rest_length_p"):
        assert np.array_equal(getattr(loaded.springs, name), getattr(stiff, name))
    assert not np.array_equal(loaded.springs.stiffness_p, small_random.springs.stiffness_p)
    assert np.array_equal(loaded.positions, small_random.positions) and loaded.cutoff == small_random.cutoff
