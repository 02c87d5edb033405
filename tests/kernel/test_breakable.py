"""Removed springs: the compacted arrays against a fresh table without them (the broken-spring rule)."""
import numpy as np
import pytest

from ase_msm.kernel.breakable import ActiveSprings, BreakingCalculator
from ase_msm.kernel.forces import KernelPass, SpringArrays
from ase_msm.model.material import Material
from ase_msm.model.network import random_network
from ase_msm.model.springs import SpringTable


@pytest.fixture(scope="module")
def block():
    net = random_network(box=(3.0, 3.0, 3.0), seed=4)
    springs = net.with_stiffness(Material(K=100.0, nu=0.1), rule="kL")  # k L0^2 not uniform per node
    x_n3 = net.positions + np.random.default_rng(1).normal(0, 0.02, net.positions.shape)
    return net, springs, x_n3


def _reduced(springs, keep_p):
    return SpringTable(springs.pairs_p2[keep_p], springs.stiffness_p[keep_p], springs.rest_length_p[keep_p],
                       n_nodes=springs.n_nodes)


@pytest.mark.parametrize("D", [0.0, 0.4, -0.3])
@pytest.mark.parametrize("backend", ["compiled", "reference"])
def test_removed_springs_match_the_reduced_table(block, D, backend):
    _net, springs, x_n3 = block
    arrays = ActiveSprings(springs, D, backend)
    rng = np.random.default_rng(2)
    removed = rng.choice(len(springs), size=len(springs) // 3, replace=False)
    for chunk in np.array_split(removed, 5):  # several removals, one at a time inside
        arrays.remove(chunk)
    keep_p = np.ones(len(springs), bool)
    keep_p[removed] = False
    fresh = SpringArrays(_reduced(springs, keep_p), D, backend)
    np.testing.assert_array_equal(np.sort(arrays.active_table), np.flatnonzero(keep_p))
    np.testing.assert_array_equal(1.0 / np.maximum(arrays.degree_n, 1e-300) * (arrays.degree_n > 0),
                                  fresh.inv_degree_n)  # b_n counts the survivors
    np.testing.assert_allclose(arrays.kl2_sum_n, fresh.kl2_sum_n, rtol=1e-12, atol=1e-12 * fresh.kl2_sum_n.max())
    mine, theirs = KernelPass(x_n3, arrays), KernelPass(x_n3, fresh)
    np.testing.assert_allclose(mine.forces, theirs.forces, rtol=1e-12, atol=1e-11)
    np.testing.assert_allclose(mine.energy, theirs.energy, rtol=1e-12)
    np.testing.assert_allclose(mine.virial, theirs.virial, rtol=1e-12, atol=1e-11)
    order = np.argsort(arrays.active_table)  # slot order -> table order of the survivors
    np.testing.assert_allclose(mine.S_p[order], theirs.S_p, rtol=1e-12, atol=1e-12)
    assert np.array_equal(arrays.in_table_order(mine.L_p)[keep_p], mine.L_p[order])


def test_removal_is_checked_and_the_calculator_follows(block):
    net, springs, x_n3 = block
    atoms = net.make_atoms(constrained=False)
    atoms.positions = x_n3
    atoms.calc = BreakingCalculator(springs, D=0.3)
    f_before = atoms.get_forces().copy()
    atoms.calc.remove_springs([0, 5])
    f_after = atoms.get_forces()
    assert not np.allclose(f_before, f_after)  # the results were dropped: the survivors act now
    keep_p = np.ones(len(springs), bool)
    keep_p[[0, 5]] = False
    atoms2 = atoms.copy()
    atoms2.calc = BreakingCalculator(_reduced(springs, keep_p), D=0.3)
    np.testing.assert_allclose(f_after, atoms2.get_forces(), rtol=1e-12, atol=1e-11)
    with pytest.raises(ValueError, match="spring 5 is not an active"):
        atoms.calc.remove_springs([5])
    with pytest.raises(ValueError, match="cannot change after springs were removed"):
        atoms.calc.set(D=0.1)
    with pytest.raises(ValueError, match="free .non-periodic. tables only"):
        ActiveSprings(random_network(box=(4.0, 4.0, 4.0), pbc=True).springs, 0.0)


def test_a_collapse_after_removals_names_the_table_spring(block):
    """Removing spring 0 moves the last spring into slot 0: a collapse of that spring is named
    by its table index and nodes, not by its slot."""
    from ase_msm.kernel.calculator import SpringCollapseError

    net, springs, _ = block
    atoms = net.make_atoms(constrained=False)
    atoms.calc = BreakingCalculator(springs, D=0.0, min_length_ratio=0.01)
    atoms.calc.remove_springs([0])
    last = len(springs) - 1
    assert atoms.calc.arrays.table_index(0) == last
    a, b = springs.pairs_p2[last]
    atoms.positions[b] = atoms.positions[a] + 1e-3 * (atoms.positions[b] - atoms.positions[a])
    with pytest.raises(SpringCollapseError, match=rf"spring {last} \(nodes \({a}, {b}\)\) has collapsed"):
        atoms.get_forces()


@pytest.mark.parametrize("D", [0.0, 0.4])
def test_new_rest_lengths_match_a_fresh_table_with_them(block, D):
    """Shrinkage after removals: the compacted arrays with new rest lengths give the forces of a fresh
    reduced table built with those rest lengths (sum k L0^2 summed again over the survivors)."""
    net, springs, x_n3 = block
    arrays = ActiveSprings(springs, D)
    removed = np.random.default_rng(3).choice(len(springs), size=len(springs) // 4, replace=False)
    arrays.remove(removed)
    L0_t = springs.rest_length_p * np.random.default_rng(4).uniform(0.97, 1.0, len(springs))
    arrays.set_rest_lengths(L0_t)
    keep_p = np.ones(len(springs), bool)
    keep_p[removed] = False
    fresh = SpringArrays(SpringTable(springs.pairs_p2[keep_p], springs.stiffness_p[keep_p], L0_t[keep_p],
                                     n_nodes=springs.n_nodes), D)
    np.testing.assert_allclose(arrays.kl2_sum_n, fresh.kl2_sum_n, rtol=1e-12)
    np.testing.assert_allclose(KernelPass(x_n3, arrays).forces, KernelPass(x_n3, fresh).forces, rtol=1e-12, atol=1e-11)
    with pytest.raises(ValueError, match="finite positive"):
        arrays.set_rest_lengths(np.where(np.arange(len(springs)) == 5, -1.0, L0_t))
    atoms = net.make_atoms(constrained=False)
    atoms.calc = calc = BreakingCalculator(springs, D=D)
    atoms.get_forces()
    calc.set_rest_lengths(L0_t)
    assert calc.results == {}  # the results were dropped
