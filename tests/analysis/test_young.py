"""Section 6: the block compression measurement of E (Eq. 24) and of nu."""
import numpy as np
import pytest

from ase_msm import Material, random_network
from ase_msm.analysis.loads import uniaxial_atoms
from ase_msm.analysis.measures import lateral_poisson, plane_forces, young_modulus
from ase_msm.scenes import run_scene, scene_from_dict
from ase_msm.static.newton import MSMNewton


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


def test_lateral_poisson_of_an_affine_field():
    """An affine displacement with eps_xx = -0.01, eps_yy = eps_zz = 0.003 gives nu = 0.3 exactly."""
    X = np.random.default_rng(0).uniform(0, [12, 4, 4], size=(300, 3))
    G = np.diag([-0.01, 0.003, 0.003]) + np.array([[0, 1e-3, 0], [0, 0, 0], [2e-3, 0, 0]])
    nu, eps_xx, eps_lat = lateral_poisson(X, X + X @ G.T + 0.1, (12, 4, 4))
    assert (nu, eps_xx, eps_lat) == pytest.approx((0.3, -0.01, 0.003), rel=1e-10)
    with pytest.raises(ValueError, match="middle"):
        lateral_poisson(X, X, (12, 4, 4), middle=1e-6)


def test_force_through_any_plane_is_the_reaction(block):
    """In equilibrium the same axial force passes every cross-section: the reaction of the
    frozen left end."""
    material = Material(K=100.0, nu=0.3)
    atoms = uniaxial_atoms(block, block.with_stiffness(material, "kL"), material, -0.01)
    MSMNewton(atoms, logfile=None).run(fmax=1e-10)
    left = atoms.positions[:, 0] < block.cutoff
    reaction = atoms.get_forces(apply_constraint=False)[left, 0].sum()
    through = [plane_forces(atoms, (x, 2.0, 2.0))[0] for x in (3.0, 5.5, 6.0, 8.7)]
    assert reaction < 0  # compression
    assert np.allclose(through, reaction, rtol=1e-8)


@pytest.mark.parametrize("borders", ["frozen", "fixed_x"])
def test_block_scene_measures_E_and_nu(borders):
    scene = scene_from_dict(dict(outputs=["young", "poisson"], network=dict(box=[12.0, 4.0, 4.0], seed=2),
                                 material=dict(nu=0.25), stiffness=dict(variant="kL const"),
                                 load=dict(kind="uniaxial", strain=-0.01, borders=borders)))
    report = run_scene(scene)
    young, poisson = report["metrics"]["young"], report["metrics"]["poisson"]
    assert report["relaxation"]["converged"]
    assert 0.6 < young["E_ratio"] < 1.05
    if borders == "frozen":  # Eq. 24 removes the clamps' lateral stress (paper: 2-5 %)
        assert young["E"] < young["E_plain"]
    else:  # ends free to move sideways: no lateral force through the mid-planes
        assert young["E"] == pytest.approx(young["E_plain"], rel=1e-6)
    assert abs(poisson["nu"] - 0.25) < 0.08  # a 4 A thin block: mostly surface layer
    assert poisson["eps_axial"] < 0 < poisson["eps_lateral"]
