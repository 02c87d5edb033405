"""Physics of the two-pass kernel and the calculator (Section 3, DESIGN section 2)."""
import numpy as np
import pytest
from conftest import MATERIALS, jiggle
from matscipy.numerical import numerical_forces, numerical_hessian, numerical_stress

from ase_msm import Material, MSMCalculator, SpringCollapseError, SpringTable
from ase_msm.base.counters import COUNTS
from ase_msm.kernel import compiled as kernel
from ase_msm.kernel.forces import KernelPass, SpringArrays, compiled_kernel, energy, reference_kernel, spring_virials
from ase_msm.scenes import expand, uniform_expansion_theory

D_VALUES = [0.0, -0.375, -0.49, 0.3, 0.9]


def free_atoms(network, springs, material=None, D=None, strain=0.01, noise=0.01, seed=0):
    atoms = network.atoms
    atoms.set_constraint()
    atoms.calc = MSMCalculator(springs, material=material, D=D)
    expand(atoms, strain)
    atoms.positions = jiggle(atoms.positions, noise, seed)
    return atoms


def uniform_kl2(network, c=2.0):
    """k L0^2 the same for every spring: the forces are conservative for any D."""
    return network.springs.replace(stiffness=c / network.springs.rest_length_p**2)


@pytest.mark.parametrize("D", D_VALUES)
def test_net_force_and_torque_vanish(small_random, D):
    atoms = free_atoms(small_random, small_random.springs.replace(stiffness=3.0), D=D, noise=0.05)
    f = atoms.get_forces()
    scale = np.abs(f).max()
    assert scale > 1e-2
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * scale * len(f)
    torque = np.cross(atoms.positions - atoms.positions.mean(axis=0), f).sum(axis=0)
    assert np.abs(torque).max() < 1e-12 * scale * len(f)


@pytest.mark.parametrize("D", D_VALUES)
def test_compiled_matches_reference(paper_cube, D):
    springs = paper_cube.with_stiffness(Material(K=100.0, nu=0.25), "kL")
    arrays = SpringArrays(springs, D)
    x = jiggle(paper_cube.positions * 1.01, 0.02)
    fast, ref = compiled_kernel(x, arrays, 0.5), reference_kernel(x, arrays, 0.5)
    for name, a, b in zip(["forces", "S", "L", "J"], fast[:4], ref[:4]):
        assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max(), name
    assert fast[4] == ref[4] == 0
    virial_p6 = spring_virials(x, arrays, ref[1], ref[2])
    virial_6 = virial_p6.sum(axis=0)
    for node_virials in (False, True):
        out = KernelPass(x, arrays, 0.5, node_virials)
        assert out.energy == pytest.approx(energy(arrays, ref[2], ref[3]), rel=1e-12)
        assert np.abs(out.virial - virial_6).max() <= 1e-12 * np.abs(virial_6).max()
    rng = np.random.default_rng(1)  # the same springs shuffled, some flipped: the same forces and virial
    order = rng.permutation(len(springs))
    pairs = springs.pairs_p2[order]
    flip = rng.random(len(pairs)) < 0.5
    pairs[flip] = pairs[flip, ::-1]
    shuffled = SpringArrays(SpringTable(pairs, springs.stiffness_p[order], springs.rest_length_p[order],
                                        springs.n_nodes), D)
    other = KernelPass(x, shuffled, 0.5)
    assert np.abs(other.virial - virial_6).max() <= 1e-12 * np.abs(virial_6).max()
    assert np.abs(other.forces - out.forces).max() <= 1e-12 * np.abs(out.forces).max()
    half_p6 = 0.5 * virial_p6
    node_n6 = np.stack([np.bincount(arrays.a_p, half_p6[:, c], arrays.n_nodes)
                        + np.bincount(arrays.b_p, half_p6[:, c], arrays.n_nodes) for c in range(6)], axis=1)
    assert np.abs(out.node_virials - node_n6).max() <= 1e-12 * np.abs(node_n6).max()


def test_each_kernel_is_compiled_once(small_random):
    """Read-only spring arrays with writable or read-only positions: one signature each."""
    x = small_random.positions * 1.01
    frozen = x.copy()
    frozen.setflags(write=False)
    for D in (0.0, 0.3):
        arrays = SpringArrays(small_random.springs, D)
        assert not arrays.k_p.flags.writeable and not arrays.replace(stiffness=arrays.k_p).k_p.flags.writeable
        for node_virials in (False, True):
            forces = [KernelPass(y, arrays, 0.0, node_virials).forces for y in (x, frozen)]
            assert np.array_equal(*forces)
            assert len(kernel.two_pass(D != 0.0, node_virials).signatures) == 1


@pytest.mark.slow  # compiles the parallel kernel (about a minute); the serial one is checked above
@pytest.mark.parametrize("D", [0.0, 0.3])
def test_threaded_matches_serial(paper_cube, D):
    arrays = SpringArrays(paper_cube.with_stiffness(Material(K=100.0, nu=0.25), "kL"), D)
    x = jiggle(paper_cube.positions * 1.01, 0.02)
    serial, threaded = KernelPass(x, arrays, 0.5), KernelPass(x, arrays, 0.5, threaded=True)
    for name in ("forces", "S_p", "L_p", "J_n", "virial"):
        a, b = getattr(threaded, name), getattr(serial, name)
        assert np.abs(a - b).max() <= 1e-12 * max(np.abs(b).max(), 1e-300), name
    assert threaded.energy == pytest.approx(serial.energy, rel=1e-12)
    x[7, 1] = np.nan
    assert KernelPass(x, arrays, 0.5, threaded=True).n_bad


def test_d0_forces_are_energy_gradient(small_random):
    atoms = free_atoms(small_random, small_random.springs.replace(stiffness=5.0), D=0.0)
    f = atoms.get_forces()
    assert np.abs(f - numerical_forces(atoms, d=1e-6)).max() < 1e-7 * np.abs(f).max()


@pytest.mark.parametrize("D", [-0.45, -0.375, 0.3, 0.9])
def test_uniform_kl2_forces_are_energy_gradient(small_random, D):
    atoms = free_atoms(small_random, uniform_kl2(small_random), D=D)
    f = atoms.get_forces()
    assert np.abs(f - numerical_forces(atoms, d=1e-6)).max() < 1e-7 * np.abs(f).max()


def test_lattice_uniform_kl2_forces_are_energy_gradient(lattice):
    atoms = free_atoms(lattice, uniform_kl2(lattice), D=0.5, noise=0.02)
    f = atoms.get_forces()
    assert np.abs(f - numerical_forces(atoms, d=1e-6)).max() < 1e-7 * np.abs(f).max()


def asymmetry(atoms):
    H = numerical_hessian(atoms, d=1e-6).toarray()
    return np.linalg.norm(H - H.T) / np.linalg.norm(H)


def test_dispersive_forces_are_not_conservative(small_random):
    """k constant and D != 0: the force Jacobian is measurably non-symmetric (documented)."""
    springs = small_random.springs.replace(stiffness=3.0)
    assert asymmetry(free_atoms(small_random, springs, D=0.0)) < 1e-6
    assert asymmetry(free_atoms(small_random, uniform_kl2(small_random), D=0.5)) < 1e-6
    assert asymmetry(free_atoms(small_random, springs, D=0.5)) > 1e-2


@pytest.mark.parametrize("D", [0.0, -0.375, 0.6])
def test_virial_is_strain_derivative_of_energy(small_random, D):
    springs = small_random.springs.replace(stiffness=4.0) if D == 0 else uniform_kl2(small_random)
    atoms = free_atoms(small_random, springs, D=D)
    stress = atoms.get_stress()
    assert np.abs(stress - numerical_stress(atoms, d=1e-6)).max() < 1e-6 * np.abs(stress).max()
    assert np.allclose(atoms.get_stresses().sum(axis=0), stress, rtol=0, atol=1e-13 * np.abs(stress).max())


@pytest.mark.parametrize("material", MATERIALS, ids=lambda m: f"nu={m.nu:.2f}")
@pytest.mark.parametrize("rule", ["k", "kL"])
def test_lattice_uniform_expansion_is_exact(lattice, material, rule):
    """sigma = 3 K eps (1 + eps) / (1 + eps)^3, isotropic, for Eq. 15 over the whole body."""
    springs = lattice.with_stiffness(material, rule, density="body")
    atoms = lattice.atoms
    atoms.calc = MSMCalculator(springs, material=material)
    strain = 0.01
    expand(atoms, strain)
    stress = atoms.get_stress()
    expected = uniform_expansion_theory(material, strain)
    assert np.abs(stress[:3] / expected - 1).max() < 1e-10
    assert np.abs(stress[3:]).max() < 1e-10 * expected


def calls_during(action):
    before = COUNTS["kernel_pass"]
    action()
    return COUNTS["kernel_pass"] - before


@pytest.mark.parametrize("D", [0.0, 0.2])
def test_one_pass_gives_energy_forces_and_stress(small_random, D):
    """get_forces, then energy and stress at the same positions: one kernel call; the
    per-node stresses need (and get) one more; the results match fresh calculators."""
    atoms = free_atoms(small_random, small_random.springs, D=D)
    assert calls_during(atoms.get_forces) == 1
    assert "stresses" not in atoms.calc.results
    assert calls_during(lambda: (atoms.get_stress(), atoms.get_potential_energy(), atoms.get_forces())) == 0
    assert calls_during(atoms.get_stresses) == 1
    assert calls_during(lambda: (atoms.get_stress(), atoms.get_stresses())) == 0
    fresh = atoms.copy()
    fresh.calc = MSMCalculator(small_random.springs, D=D)
    assert np.allclose(fresh.get_stress(), atoms.get_stress(), rtol=0, atol=1e-12 * np.abs(fresh.get_stress()).max())
    fresh.calc = MSMCalculator(small_random.springs, D=D)
    assert fresh.get_potential_energy() == pytest.approx(atoms.get_potential_energy(), rel=1e-13)


def test_changes_recompute(small_random):
    """A moved node (even by 1e-12, even in place), a new cell, pbc or numbers, a reset
    with other springs or another collapse ratio: the next call recomputes (pbc = True on
    a free table raises instead of ignoring the boundary)."""
    atoms = free_atoms(small_random, small_random.springs, D=0.3)
    calc = atoms.calc
    f0, s0 = atoms.get_forces(apply_constraint=False), atoms.get_stress()
    atoms.positions[5, 1] += 1e-12
    assert calls_during(atoms.get_forces) == 1
    atoms.positions[5, 1] += 1e-3
    assert np.abs(atoms.get_forces(apply_constraint=False) - f0).max() > 1e-6
    atoms.positions[5, 1] -= 1e-3 + 1e-12
    assert np.array_equal(atoms.get_forces(apply_constraint=False), f0)
    atoms.set_cell(atoms.cell * 2.0)
    assert atoms.get_stress() == pytest.approx(s0 / 8.0, rel=1e-12)
    atoms.set_pbc(True)
    with pytest.raises(ValueError, match=r"atoms.pbc is \[True, True, True\] but the spring table is not periodic"):
        atoms.get_forces()
    for change in (lambda: atoms.set_pbc(False), lambda: atoms.numbers.__setitem__(0, 6)):
        change()
        assert calls_during(atoms.get_forces) == 1
        assert calls_during(atoms.get_forces) == 0
    calc.springs = calc.springs.replace(stiffness=2.0 * calc.springs.stiffness_p)  # the pass is not reused
    assert np.allclose(atoms.get_forces(apply_constraint=False), 2.0 * f0, rtol=1e-12, atol=1e-15)
    calc.min_length_ratio = 0.99
    calc.reset()
    with pytest.raises(SpringCollapseError):
        atoms.get_forces()


def test_energy_is_reported_for_d0(small_random):
    atoms = free_atoms(small_random, small_random.springs.replace(stiffness=2.0), D=0.0, noise=0.0)
    L0 = small_random.springs.rest_length_p
    assert atoms.get_potential_energy() == pytest.approx(0.5 * 2.0 * np.sum((0.01 * L0) ** 2), rel=1e-9)


def test_calculator_rejects_bad_input(small_random):
    springs = small_random.springs
    with pytest.raises(ValueError, match="exactly one of material= or D="):
        MSMCalculator(springs)
    with pytest.raises(ValueError, match="exactly one"):
        MSMCalculator(springs, material=Material(K=1, nu=0.2), D=0.1)
    with pytest.raises(ValueError, match=r"D=1.0 is outside"):
        MSMCalculator(springs, D=1.0)
    with pytest.raises(ValueError, match="volume=-2"):
        MSMCalculator(springs, D=0.0, volume=-2)
    atoms = free_atoms(small_random, springs, D=0.0)
    for bad in (np.nan, np.inf):
        atoms.positions[3, 2] = bad
        with pytest.raises(ValueError, match="node 3 has a non-finite position"):
            atoms.get_forces()
    atoms.positions[3, 2] = 1e200  # finite, but the spring lengths overflow
    with pytest.raises(ValueError, match="non-finite length inf"):
        atoms.get_forces()
    with pytest.raises(ValueError, match="atoms has 5 nodes but the spring table is for"):
        MSMCalculator(springs, D=0.0).get_forces(small_random.atoms[:5])


def test_collapsed_spring_raises(small_random):
    atoms = free_atoms(small_random, small_random.springs, D=0.0, noise=0.0)
    a, b = small_random.springs.pairs_p2[0]
    atoms.positions[b] = atoms.positions[a] + 1e-9
    with pytest.raises(SpringCollapseError, match="spring 0"):
        atoms.get_forces()


def test_float32_positions_are_promoted(small_random):
    atoms = free_atoms(small_random, small_random.springs, D=0.3)
    f64 = atoms.get_forces()
    arrays = SpringArrays(small_random.springs, 0.3)
    f32 = compiled_kernel(atoms.positions.astype(np.float32), arrays)[0]
    assert f32.dtype == np.float64
    assert np.abs(f32 - f64).max() < 1e-4 * np.abs(f64).max()


@pytest.mark.parametrize("D", [0.0, 0.3])
def test_forces_only_pass_fills_tensions_on_demand(small_random, D):
    """springs=False skips S_p and L_p but gives the same forces, energy and virial; reading
    S_p runs exactly one more pass, which gives the tensions of the full pass."""
    arrays = SpringArrays(small_random.springs, D)
    x = jiggle(small_random.positions * 1.01, 0.02)
    full = KernelPass(x, arrays)
    lean = KernelPass(x, arrays, springs=False)
    assert np.array_equal(lean.forces, full.forces) and np.array_equal(lean.virial, full.virial)
    assert lean.energy == full.energy
    assert calls_during(lambda: lean.S_p) == 1
    assert calls_during(lambda: (lean.S_p, lean.L_p)) == 0
    assert np.array_equal(lean.S_p, full.S_p) and np.array_equal(lean.L_p, full.L_p)


def test_calculator_runs_forces_only_until_tensions_are_asked(small_random):
    atoms = free_atoms(small_random, small_random.springs, D=0.3)
    calc = atoms.calc
    assert calls_during(lambda: (atoms.get_forces(), atoms.get_stress())) == 1
    assert not calc.kernel_pass(atoms).has_springs  # the forces-only pass
    assert calls_during(lambda: calc.spring_tensions(atoms)) == 1  # S_p, L_p now
    assert calls_during(lambda: (calc.spring_tensions(atoms), atoms.get_forces())) == 0
    atoms.positions[0, 0] += 1e-3
    assert calls_during(lambda: (calc.spring_tensions(atoms), atoms.get_forces())) == 1  # one pass with both
