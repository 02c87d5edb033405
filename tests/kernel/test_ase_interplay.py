"""Network.make_atoms(constrained=False) with matscipy's tools; version and type hints."""
import typing

import numpy as np
import pytest
from conftest import jiggle
from matscipy.elasticity import fit_elastic_constants
from matscipy.numerical import numerical_hessian

import ase_msm
from ase_msm import Material, MSMCalculator
from ase_msm.kernel.forces import VOIGT_I, VOIGT_J


def affine_moduli(network, springs):
    """C_ab = (1/V) sum_p k_p L_p^2 (n n)_a (n n)_b (Voigt): the unrelaxed moduli of D = 0 springs at rest."""
    d_p3 = network.positions[springs.pairs_p2[:, 1]] - network.positions[springs.pairs_p2[:, 0]]
    L_p = np.linalg.norm(d_p3, axis=1)
    nn_p6 = (d_p3[:, VOIGT_I] * d_p3[:, VOIGT_J]) / L_p[:, None] ** 2
    return np.einsum("p,pa,pb->ab", springs.stiffness_p * L_p**2, nn_p6, nn_p6) / network.volume


def test_unconstrained_atoms_keep_everything_but_the_constraint(small_random):
    free, held = small_random.make_atoms(constrained=False), small_random.atoms
    assert free.constraints == [] and len(held.constraints) == 1
    assert np.array_equal(free.positions, held.positions) and np.array_equal(free.cell, held.cell)
    assert np.array_equal(free.get_array("inner"), held.get_array("inner"))
    assert np.all(free.get_masses() == 1.0)  # "X": ASE's mass 1 amu (MD time steps in docs/ase.md)


def test_fit_elastic_constants_gives_the_affine_moduli(small_random):
    material = Material(K=100.0, nu=0.25)
    springs = small_random.with_stiffness(material, "k", density="body")
    held = small_random.atoms
    held.calc = MSMCalculator(springs, material=material)
    with pytest.raises(ValueError, match="constraints"):
        fit_elastic_constants(held, symmetry="triclinic", N_steps=3, delta=1e-4, optimizer=None, verbose=False)
    atoms = small_random.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(springs, material=material)
    C, _ = fit_elastic_constants(atoms, symmetry="triclinic", N_steps=3, delta=1e-4, optimizer=None, verbose=False)
    expected = affine_moduli(small_random, springs)
    assert np.abs(C - expected).max() < 1e-6 * np.abs(expected).max()
    assert C[:3, :3].sum() / 9 == pytest.approx(material.K, rel=1e-6)  # Eq. 15 over the body: K = (5/3) C at D = 0


def test_numerical_hessian_needs_the_unconstrained_copy(small_random):
    material = Material(K=100.0, nu=0.35)  # D != 0: matscipy's numerical Hessian is our H transposed
    springs = small_random.with_stiffness(material, "k")
    atoms = small_random.make_atoms(constrained=False)
    atoms.positions = jiggle(atoms.positions, 0.01)
    atoms.calc = MSMCalculator(springs, material=material)
    H = atoms.calc.get_hessian(atoms, "dense")
    scale = np.abs(H).max()
    assert np.abs(numerical_hessian(atoms, d=1e-5).toarray() - H.T).max() < 1e-7 * scale
    held = small_random.atoms
    held.positions = atoms.positions
    held.calc = MSMCalculator(springs, material=material)
    assert np.abs(numerical_hessian(held, d=1e-5).toarray() - H.T).max() > 0.5 * scale  # the constraint zeroes rows


def test_version_matches_the_project():
    tomllib = pytest.importorskip("tomllib")
    from pathlib import Path

    project = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())["project"]
    assert ase_msm.__version__ == project["version"]


@pytest.mark.parametrize("function", [MSMCalculator.__init__, Material.__init__, ase_msm.Network.make_atoms,
                                      ase_msm.results.write_row, ase_msm.results.read_row])
def test_public_api_is_typed(function):
    hints = typing.get_type_hints(function)
    assert hints, function
