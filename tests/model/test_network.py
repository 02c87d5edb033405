import numpy as np
import pytest
from scipy.spatial import cKDTree

from ase_msm import Network, cubic_lattice_network, random_network


def test_paper_cube_counts(paper_cube):
    """Section 4: about 6,700-7,000 nodes, 55,000 springs, 18 springs per inner node."""
    assert 6700 <= len(paper_cube) <= 7100
    assert 52_000 <= len(paper_cube.springs) <= 57_000
    assert 17.0 <= paper_cube.springs_per_inner_node <= 18.5


def test_random_network_contract(small_random):
    x = small_random.positions
    tree = cKDTree(x)
    assert tree.query(x, k=2)[0][:, 1].min() >= 0.46
    expected = {tuple(p) for p in tree.query_pairs(0.885)}
    got = {tuple(p) for p in small_random.springs.pairs_p2}
    assert got == expected
    d = np.linalg.norm(x[small_random.springs.pairs_p2[:, 0]] - x[small_random.springs.pairs_p2[:, 1]], axis=1)
    assert np.allclose(d, small_random.springs.rest_length_p, rtol=0, atol=1e-14)
    assert np.all((x >= 0) & (x <= 3.0))


def test_inner_mask(small_random):
    x, c = small_random.positions, small_random.cutoff
    inside = np.all((x >= c) & (x <= 3.0 - c), axis=1)
    assert np.array_equal(small_random.inner, inside)
    atoms = small_random.atoms
    assert set(atoms.constraints[0].index) == set(np.flatnonzero(~inside))
    assert not atoms.pbc.any() and np.allclose(atoms.cell.lengths(), 3.0)


def test_same_seed_same_network():
    a = random_network(box=(4, 4, 4), seed=3)
    b = random_network(box=(4, 4, 4), seed=3)
    c = random_network(box=(4, 4, 4), seed=4)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.springs.pairs_p2, b.springs.pairs_p2)
    assert not (len(a) == len(c) and np.array_equal(a.positions, c.positions))


def test_no_density_seams():
    """Node density is uniform along x (no moving-window seams): slabs agree to noise."""
    net = random_network(box=(12, 4, 4), seed=2)
    counts, _ = np.histogram(net.positions[:, 0], bins=12, range=(0, 12))
    inner = counts[1:-1]
    assert np.ptp(inner) < 6 * np.sqrt(inner.mean())


def test_lattice_has_18_springs_per_inner_node(lattice):
    assert lattice.springs_per_inner_node == 18.0
    assert set(np.round(lattice.springs.rest_length_p / 0.5, 12)) == {1.0, round(np.sqrt(2), 12)}
    assert lattice.inner.sum() == 4**3 - 0  # nodes at least 1.5 spacings from every face


def test_a_rotated_lattice_fills_its_box_with_springs_along_its_turned_axes():
    """22.5 degrees about z: the nodes lie in the box at the lattice's density, every spring is a
    nearest or next-nearest one along the turned axes (none along the box's x), 18 per inner node."""
    from ase_msm.analysis.fracture.cracks import LATTICE_DIRECTIONS
    from ase_msm.model.network import rotated_lattice_directions

    straight = cubic_lattice_network((20, 10, 4), spacing=0.5)
    turned = cubic_lattice_network((20, 10, 4), spacing=0.5, angle=22.5)
    assert np.all((turned.positions >= 0) & (turned.positions < turned.box)) and np.allclose(turned.box, straight.box)
    assert abs(len(turned) - len(straight)) < 0.05 * len(straight) and turned.springs_per_inner_node == 18.0
    d = turned.positions[turned.springs.pairs_p2[:, 1]] - turned.positions[turned.springs.pairs_p2[:, 0]]
    d /= np.linalg.norm(d, axis=1)[:, None]
    np.testing.assert_allclose(np.abs(d @ rotated_lattice_directions(LATTICE_DIRECTIONS, 22.5).T).max(axis=1), 1.0)
    assert np.abs(d @ LATTICE_DIRECTIONS.T).max(axis=1).min() < 0.93  # not the box's axes (cos 22.5 = 0.924)
    assert set(np.round(turned.springs.rest_length_p / 0.5, 12)) == {1.0, round(np.sqrt(2), 12)}
    with pytest.raises(ValueError, match="angle=22.5: a rotated lattice does not tile its box"):
        cubic_lattice_network((4, 4, 4), angle=22.5, pbc=True)


@pytest.mark.parametrize("kwargs, message", [
    (dict(min_dist=0.9, cutoff=0.885), "cutoff=0.885 must be larger than min_dist=0.9"),
    (dict(box=(0, 1, 1)), "box="), (dict(box=(1, np.nan, 1)), "box="),
    (dict(min_dist=-0.1), "min_dist=-0.1"), (dict(max_rejections=0), "max_rejections=0"),
])
def test_bad_network_input(kwargs, message):
    args = dict(box=(2, 2, 2), min_dist=0.46, cutoff=0.885) | kwargs
    with pytest.raises(ValueError, match=message):
        random_network(**args)


def test_bad_lattice_and_network_input(small_random):
    with pytest.raises(ValueError, match="shape="):
        cubic_lattice_network((0, 2, 2))
    with pytest.raises(ValueError, match="spacing="):
        cubic_lattice_network((2, 2, 2), spacing=0)
    with pytest.raises(ValueError, match="spring table is for"):
        Network(small_random.positions[:-1], small_random.springs, small_random.box, small_random.cutoff)
    bad = small_random.positions.copy()
    bad[5, 1] = np.inf
    with pytest.raises(ValueError, match="node 5"):
        Network(bad, small_random.springs, small_random.box, small_random.cutoff)
