"""elastic-tune's calibration: Brent on D for the relaxed nu, then one common k scale for K."""
import numpy as np
import pytest

from ase_msm.model.material import Material
from ase_msm.model.springs import SpringTable
from ase_msm.tuning.calibrate import elastic_tune, poisson_ratio


def periodic_springs():
    return SpringTable([[0, 1], [1, 2]], [1.0, 3.0], [1.0, 1.0], shifts=[[1, 0, 0], [0, 0, 0]], periodic=True)


def soft_network(network, springs, D):
    """A stand-in for the relaxed moduli: linear in k, the shear stiffer and the bulk softer than Eq. 11."""
    k = float(np.mean(springs.stiffness_p))
    return 0.8 * k * (5.0 / 3.0) * (1.0 + D - abs(D)), 1.1 * k * (1.0 - abs(D))


@pytest.mark.parametrize("nu", [0.45, 0.25, 0.0, -0.5])
def test_tuned_moduli_are_the_materials(nu):
    material = Material(K=100.0, nu=nu)
    springs = periodic_springs()
    tuned, report = elastic_tune(None, springs, material, moduli=soft_network, xtol=1e-12)
    K, G = soft_network(None, tuned, report.D)
    assert K == pytest.approx(material.K, rel=1e-9) and report.K == pytest.approx(K, rel=1e-12)
    assert poisson_ratio(K, G) == pytest.approx(nu, abs=1e-9)
    assert np.allclose(tuned.stiffness_p / springs.stiffness_p, report.scale)  # one common factor
    assert report.D != pytest.approx(material.D)  # the network needs another D than Eq. 12's


def test_unreachable_nu_and_free_tables_are_refused():
    with pytest.raises(ValueError, match="no D in .* gives the relaxed nu = 0.45"):
        elastic_tune(None, periodic_springs(), Material(K=1.0, nu=0.45), moduli=lambda n, s, D: (1.0, 1.0))
    with pytest.raises(ValueError, match="needs a periodic network"):
        elastic_tune(None, SpringTable([[0, 1]], 1.0, [1.0]), Material(K=1.0, nu=0.3))


@pytest.mark.parametrize("nu", [0.4, -0.5])
def test_a_tuned_periodic_network_delivers_the_material(nu):
    """The real thing: relaxed K and nu of the tuned network are the material's, checked by a
    fresh elastic tensor with the tuned table and D (not by the tuner's own bookkeeping)."""
    from ase_msm import MSMCalculator, random_network
    from ase_msm.analysis.elastic import elastic_tensor
    from ase_msm.tuning import kl_const

    network = random_network(box=(4.0, 4.0, 4.0), seed=3, pbc=True)
    material = Material(K=100.0, nu=nu)
    start = kl_const(network, material)[0]
    atoms = network.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(start, material=material)
    before = elastic_tensor(atoms)
    assert abs(before.K / material.K - 1) > 0.01  # the untuned network misses the material
    tuned, report = elastic_tune(network, start, material)
    atoms.calc = MSMCalculator(tuned, D=report.D)
    after = elastic_tensor(atoms)
    assert after.K == pytest.approx(material.K, rel=1e-6) and after.nu == pytest.approx(nu, abs=1e-5)
    assert len(report.history) <= 12
