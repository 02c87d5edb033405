import ase.io
import numpy as np
import pytest

from ase_msm import Material, Network, SpringTable


def table(pairs, k=1.0, L=None, n=None):
    pairs = np.asarray(pairs)
    return SpringTable(pairs, k, np.ones(len(pairs)) if L is None else L, n_nodes=n)


@pytest.mark.parametrize("pairs, n, message", [
    ([[0, 1], [1, 4]], 4, r"spring 1 joins nodes \(1, 4\): index out of range"),
    ([[0, 1], [-1, 2]], 4, r"spring 1 .* out of range"),
    ([[0, 1], [2, 2]], 4, "spring 1 joins node 2 to itself"),
    ([[0, 1], [1, 2], [1, 0]], 4, r"springs 0 and 2 both join nodes \(0, 1\)"),
    ([[0, 1], [2, 3], [2, 3]], 4, r"springs 1 and 2 both join"),
])
def test_bad_topology(pairs, n, message):
    with pytest.raises(ValueError, match=message):
        table(pairs, n=n)


@pytest.mark.parametrize("L, message", [([1.0, 0.0], "spring 1 has rest length 0.0"),
                                        ([-1.0, 1.0], "spring 0 has rest length -1.0"),
                                        ([1.0, np.nan], "spring 1 has rest length nan")])
def test_bad_rest_length(L, message):
    with pytest.raises(ValueError, match=message):
        table([[0, 1], [1, 2]], L=np.array(L))


@pytest.mark.parametrize("k, message", [([1.0, np.inf], "spring 1 has stiffness inf"),
                                        ([np.nan, 1.0], "spring 0 has stiffness nan"),
                                        ([1.0, -2.0], "spring 1 has stiffness -2.0")])
def test_bad_stiffness(k, message):
    with pytest.raises(ValueError, match=message):
        table([[0, 1], [1, 2]], k=np.array(k))


def test_shape_errors():
    with pytest.raises(ValueError, match=r"shape \(P, 2\)"):
        SpringTable(np.zeros((3, 3), int), 1.0, np.ones(3))
    with pytest.raises(ValueError, match="integer"):
        SpringTable(np.zeros((1, 2)) + [0.0, 1.0], 1.0, np.ones(1))
    with pytest.raises(ValueError, match=r"rest_length must have shape \(2,\)"):
        SpringTable([[0, 1], [1, 2]], 1.0, np.ones(3))


def test_degree_and_immutability():
    springs = table([[0, 1], [1, 2], [1, 3]], n=5)
    assert springs.degree_n.tolist() == [1, 3, 1, 1, 0]
    with pytest.raises(ValueError):
        springs.stiffness_p[0] = 2.0
    caller = np.array([1.0, 2.0, 3.0])
    springs = table([[0, 1], [1, 2], [1, 3]], k=caller)
    caller[0] = 99.0
    assert springs.stiffness_p[0] == 1.0


@pytest.mark.parametrize("rule", ["k", "kL"])
def test_eq15_rules(rule, small_random):
    mat = Material(K=50.0, nu=0.1)
    springs = small_random.springs.with_stiffness(mat, rule, volume=27.0)
    k, L = springs.stiffness_p, springs.rest_length_p
    assert np.sum(k * L**2) / (9 * 27.0) == pytest.approx(5 / 3 * mat.C, rel=1e-12)
    spread = np.ptp(k) if rule == "k" else np.ptp(k * L)
    assert spread == pytest.approx(0.0, abs=1e-12 * k.max())


def test_eq15_errors(small_random):
    mat = Material(K=50.0, nu=0.1)
    with pytest.raises(ValueError, match="rule='kl'"):
        small_random.springs.with_stiffness(mat, "kl", volume=1.0)
    with pytest.raises(ValueError, match="volume=-1.0"):
        small_random.springs.with_stiffness(mat, "k", volume=-1.0)
    with pytest.raises(ValueError, match="density='all'"):
        small_random.with_stiffness(mat, "k", density="all")


def test_bulk_density_choice(paper_cube):
    """'bulk' sums Eq. 15 over the bulk region; 'body' over the box: bulk k is smaller."""
    mat = Material(K=100.0, nu=0.25)
    bulk = paper_cube.with_stiffness(mat, "k", density="bulk").stiffness_p[0]
    body = paper_cube.with_stiffness(mat, "k", density="body").stiffness_p[0]
    assert 1.02 < body / bulk < 1.3  # the surface layer is thinner in springs


def test_save_load_round_trip(tmp_path, small_random):
    springs = small_random.with_stiffness(Material(K=3.0, nu=0.3), "kL")
    net = Network(small_random.positions, springs, small_random.box, small_random.cutoff)
    path = tmp_path / "net.npz"
    net.save(path)
    back = Network.load(path)
    assert np.array_equal(back.positions, net.positions)
    assert np.array_equal(back.springs.pairs_p2, springs.pairs_p2)
    assert np.array_equal(back.springs.stiffness_p, springs.stiffness_p)
    assert np.array_equal(back.springs.rest_length_p, springs.rest_length_p)
    assert np.array_equal(back.inner, net.inner)
    assert np.array_equal(back.box, net.box) and back.cutoff == net.cutoff
    assert not list(tmp_path.glob("*.part"))


def test_save_never_overwrites_unasked(tmp_path, small_random):
    path = tmp_path / "net.npz"
    path.write_bytes(b"precious")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        small_random.save(path)
    assert path.read_bytes() == b"precious"
    small_random.save(path, overwrite=True)
    assert len(Network.load(path)) == len(small_random)


def test_load_rejects_foreign_and_truncated(tmp_path, small_random):
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, positions=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="not an ase_msm network file"):
        Network.load(foreign)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, format=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ValueError, match="not"):
        Network.load(pickled)
    good = tmp_path / "good.npz"
    small_random.save(good)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ValueError, match="not a readable ase_msm network file"):
        Network.load(truncated)
    traj = tmp_path / "cube.traj"
    ase.io.write(traj, small_random.atoms)
    with pytest.raises(ValueError, match="not an .npz archive .*ase.io.read"):
        Network.load(traj)
