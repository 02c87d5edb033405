"""The geometry seam: spring vectors with cell shifts, periodic tables, kernel backends."""
import numpy as np
import pytest
from ase import Atoms
from conftest import periodic_table

from ase_msm.base.counters import COUNTS
from ase_msm.kernel.calculator import MSMCalculator
from ase_msm.kernel.forces import KernelPass, SpringArrays, compiled_kernel, energy, reference_kernel, spring_virials
from ase_msm.kernel.jacobian import Linearisation
from ase_msm.model.geometry import spring_vectors
from ase_msm.model.springs import SpringTable


@pytest.fixture(scope="module")
def cloud():
    rng = np.random.default_rng(7)
    box = np.array([4.0, 4.5, 5.0])
    x_n3 = rng.random((150, 3)) * box
    springs = periodic_table(x_n3, box, 1.4)
    springs = springs.replace(stiffness=rng.uniform(0.5, 2.0, len(springs)))
    return x_n3, box, springs


def test_spring_vectors_use_the_shifts(cloud):
    x_n3, box, springs = cloud
    d_p3 = springs.vectors(x_n3, np.diag(box))
    assert np.allclose(np.linalg.norm(d_p3, axis=1), springs.rest_length_p, rtol=1e-14)
    assert np.any(springs.shift_p3 != 0)  # some springs cross the boundary
    assert np.array_equal(spring_vectors(x_n3, springs.pairs_p2), x_n3[springs.pairs_p2[:, 1]] - x_n3[springs.pairs_p2[:, 0]])
    with pytest.raises(ValueError, match="periodic spring table needs the cell"):
        springs.vectors(x_n3)


def test_table_validates_and_round_trips_shifts(cloud):
    x_n3, box, springs = cloud
    again = SpringTable.fromdict(springs.todict())
    assert again.periodic and np.array_equal(again.shift_p3, springs.shift_p3)
    assert "periodic" in repr(springs) and springs.replace(stiffness=2.0).periodic
    pairs, L0 = np.array([[0, 1], [1, 0]]), np.ones(2)
    # the same two nodes through different images are two springs; through the same one, a duplicate
    SpringTable(pairs, 1.0, L0, shifts=[[1, 0, 0], [1, 0, 0]], periodic=True)
    with pytest.raises(ValueError, match=r"springs 0 and 1 both join nodes \(0, 1\) through the cell shift \(1, 0, 0\)"):
        SpringTable(pairs, 1.0, L0, shifts=[[1, 0, 0], [-1, 0, 0]], periodic=True)
    with pytest.raises(ValueError, match="periodic=False"):
        SpringTable([[0, 1]], 1.0, [1.0], shifts=[[0, 0, 1]])
    with pytest.raises(ValueError, match=r"shifts must have shape \(1, 3\)"):
        SpringTable([[0, 1]], 1.0, [1.0], shifts=[[0, 1]], periodic=True)
    with pytest.raises(ValueError, match="integer cell shifts"):
        SpringTable([[0, 1]], 1.0, [1.0], shifts=[[0.5, 0, 0]], periodic=True)
    with pytest.raises(ValueError, match=r"spring 0 has the cell shift \(200, 0, 0\)"):
        SpringTable([[0, 1]], 1.0, [1.0], shifts=[[200, 0, 0]], periodic=True)


@pytest.mark.parametrize("D", [0.0, 0.3, -0.4])
def test_backends_agree_on_a_periodic_cell(cloud, D):
    x_n3, box, springs = cloud
    rng = np.random.default_rng(1)
    x = x_n3 + 0.05 * rng.standard_normal(x_n3.shape)
    cell = np.diag(box) @ (np.eye(3) + 0.01 * rng.standard_normal((3, 3)))  # a sheared cell
    arrays = SpringArrays(springs, D)
    for node_virials in (False, True):
        fast = KernelPass(x, arrays, node_virials=node_virials, cell=cell)
        slow = KernelPass(x, arrays.with_backend("reference"), node_virials=node_virials, cell=cell)
        for name in ("forces", "S_p", "L_p", "J_n", "virial", "node_virials"):
            if getattr(fast, name) is not None:
                assert np.allclose(getattr(fast, name), getattr(slow, name), rtol=1e-11, atol=1e-12), name
        assert fast.energy == pytest.approx(slow.energy, rel=1e-12)
    assert np.allclose(fast.forces.sum(axis=0), 0.0, atol=1e-11)  # net force, across the boundary too
    virial = spring_virials(x, arrays, fast.S_p, fast.L_p, cell).sum(axis=0)
    assert np.allclose(fast.virial, virial, rtol=1e-12, atol=1e-12)  # the spring sum, not -sum x (x) f
    assert not np.allclose(virial, -np.einsum("ni,nj->ij", x, fast.forces)[[0, 1, 2, 1, 0, 0], [0, 1, 2, 2, 2, 1]])


def test_wrapping_a_node_changes_nothing(cloud):
    """Moving a node by a lattice vector and its springs' shifts by the opposite gives the same body."""
    x_n3, box, springs = cloud
    cell = np.diag(box)
    x = x_n3.copy()
    node, lattice = 3, np.array([1, -2, 0])
    x[node] += lattice @ cell
    shift = springs.shift_p3.astype(np.int64)
    shift[springs.pairs_p2[:, 1] == node] -= lattice
    shift[springs.pairs_p2[:, 0] == node] += lattice
    moved = SpringTable(springs.pairs_p2, springs.stiffness_p, springs.rest_length_p, shifts=shift, periodic=True)
    for D in (0.0, 0.3):
        a = KernelPass(x_n3, SpringArrays(springs, D), cell=cell)
        b = KernelPass(x, SpringArrays(moved, D), cell=cell)
        assert np.allclose(a.forces, b.forces, rtol=1e-12, atol=1e-13)
        assert np.allclose(a.virial, b.virial, rtol=1e-12, atol=1e-13)
        shifted = KernelPass(x_n3 + [0.3, -7.0, 2.5], SpringArrays(springs, D), cell=cell)  # a rigid translation
        assert np.allclose(a.forces, shifted.forces, rtol=1e-10, atol=1e-12)


def test_periodic_stress_is_the_energy_derivative(cloud):
    """D = 0: stress_ij = (1/V) dE/d eps_ij under an affine strain of cell and nodes (the virial theorem)."""
    x_n3, box, springs = cloud
    rng = np.random.default_rng(3)
    x = x_n3 + 0.05 * rng.standard_normal(x_n3.shape)
    cell = np.diag(box)
    arrays = SpringArrays(springs, 0.0)
    virial = KernelPass(x, arrays, cell=cell).virial
    h = 1e-6
    for c, (i, j) in enumerate(zip([0, 1, 2, 1, 0, 0], [0, 1, 2, 2, 2, 1])):
        e = np.zeros((3, 3))
        e[i, j] = e[j, i] = 0.5 if i != j else 1.0
        energies = [energy(arrays, *compiled_kernel(x @ (np.eye(3) + s * h * e), arrays,
                                                    cell=cell @ (np.eye(3) + s * h * e))[2:4]) for s in (1, -1)]
        assert virial[c] == pytest.approx((energies[0] - energies[1]) / (2 * h), rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("D", [0.0, 0.3])
def test_periodic_jacobian_matches_finite_differences(cloud, D):
    x_n3, box, springs = cloud
    cell = np.diag(box)
    arrays = SpringArrays(springs, D)
    _, S_p, L_p, _, _ = compiled_kernel(x_n3, arrays, cell=cell)
    v_n3 = np.random.default_rng(5).standard_normal(x_n3.shape)
    h = 1e-6
    df = (compiled_kernel(x_n3 + h * v_n3, arrays, cell=cell)[0] - compiled_kernel(x_n3 - h * v_n3, arrays, cell=cell)[0]) / (2 * h)
    lin = Linearisation(x_n3, arrays, S_p, L_p, cell=cell)
    assert np.allclose(lin.matvec(v_n3), -df, rtol=1e-6, atol=1e-7)
    assert np.allclose(lin.hessian() @ v_n3.ravel(), -df.ravel(), rtol=1e-6, atol=1e-7)


def test_calculator_takes_the_cell_and_checks_pbc(cloud):
    x_n3, box, springs = cloud
    atoms = Atoms(["X"] * len(x_n3), positions=x_n3, cell=box, pbc=True)
    atoms.calc = MSMCalculator(springs, D=0.2)
    f = atoms.get_forces()
    assert np.allclose(f, compiled_kernel(x_n3, SpringArrays(springs, 0.2), cell=np.diag(box))[0])
    assert np.allclose(atoms.get_stress(voigt=True) * atoms.get_volume(), KernelPass(x_n3, atoms.calc.arrays,
                                                                                     cell=np.diag(box)).virial)
    atoms.pbc = [True, True, False]
    with pytest.raises(ValueError, match=r"the spring table is periodic but atoms.pbc is \[True, True, False\]"):
        atoms.get_forces()


def test_backend_is_chosen_by_the_arrays(cloud):
    x_n3, box, springs = cloud
    calls = COUNTS["kernel_pass"]
    ref = reference_kernel(x_n3, SpringArrays(springs, 0.3), cell=np.diag(box))
    assert COUNTS["kernel_pass"] == calls + 1  # the numpy backend runs through KernelPass too
    assert SpringArrays(springs, 0.3, backend="reference").backend == "reference"
    assert np.allclose(compiled_kernel(x_n3, SpringArrays(springs, 0.3, backend="reference"), cell=np.diag(box))[0], ref[0])
    with pytest.raises(ValueError, match="backend='gpu'; choose one of"):
        SpringArrays(springs, 0.3, backend="gpu")


def test_midpoints_of_periodic_springs_lie_in_the_cell(cloud):
    x_n3, box, springs = cloud
    mid_p3 = springs.midpoints(x_n3, np.diag(box))
    assert np.all((mid_p3 >= 0) & (mid_p3 < box))
    # the midpoint is that of the spring's own image, half its length from both ends (modulo the cell)
    d_p3 = springs.vectors(x_n3, np.diag(box))
    for end, sign in ((springs.pairs_p2[:, 0], 0.5), (springs.pairs_p2[:, 1], -0.5)):
        gap = (mid_p3 - x_n3[end] - sign * d_p3) / box
        assert np.allclose(gap, np.round(gap), atol=1e-12)
    free = SpringTable(springs.pairs_p2, 1.0, springs.rest_length_p)
    assert np.allclose(free.midpoints(x_n3), 0.5 * (x_n3[springs.pairs_p2[:, 0]] + x_n3[springs.pairs_p2[:, 1]]))
