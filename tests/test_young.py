"""Section 6: the block compression measurement of E (Eq. 24)."""
import numpy as np
import pytest

from ase_msm import Material, random_network
from ase_msm.scenes import uniaxial_atoms
from ase_msm.solve import MSMNewton
from ase_msm.young import block_compression, plane_forces, young_modulus


@pytest.fixture(scope="module")
def block():
    return random_network(box=(12.0, 4.0, 4.0), seed=2)


def test_eq24_recovers_hooke():
    """For a homogeneous isotropic stress state, Eq. 24 is Hooke's law solved for E."""
    E, nu, eps = 120.0, 0.3, -0.002
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    box = np.array([10.0, 3.0, 2.0])
    eps_lat = 0.001  # any lateral strain
    sigma = np.array([(lam + 2 * mu) * eps + 2 * lam * eps_lat] + [lam * eps + 2 * (lam + mu) * eps_lat] * 2)
    forces = sigma * np.array([box[1] * box[2], box[0] * box[2], box[0] * box[1]])
    assert young_modulus(forces, box, eps, nu) == pytest.approx(E, rel=1e-12)


def test_force_through_any_plane_is_the_reaction(block):
    """In equilibrium the same axial force passes every cross-section: the reaction of the
    frozen left end."""
    material = Material(K=100.0, nu=0.3)
    atoms = uniaxial_atoms(block, block.with_stiffness(material, "kL"), material, -0.01)
    MSMNewton(atoms, logfile=None).run(fmax=1e-10)
    left = atoms.positions[:, 0] < block.cutoff
    # the springs' force on the left clamp is what the rest of the block exerts on the part
    # left of any plane (its free nodes are in balance)
    reaction = atoms.get_forces(apply_constraint=False)[left, 0].sum()
    through = [plane_forces(atoms, (x, 2.0, 2.0))[0] for x in (3.0, 5.5, 6.0, 8.7)]
    assert reaction < 0  # compression
    assert np.allclose(through, reaction, rtol=1e-8)


def test_block_compression_report(block):
    report = block_compression(block, Material(K=100.0, nu=0.25), rule="kL")
    assert report["converged"]
    assert 0.6 < report["ratio"] < 1.05
    assert report["E"] < report["E_plain"]  # Eq. 24 removes the clamps' lateral stress (paper: 2-5 %)
