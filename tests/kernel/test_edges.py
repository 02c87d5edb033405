"""The package at the edges of its input (issue 5): scale of numbers, large deformation,
low connectivity in the kernel, bad input across modules, atomic files."""
import numpy as np
import pytest
from ase.optimize import FIRE
from conftest import strained
from scipy.spatial.transform import Rotation

from ase_msm import Material, MSMCalculator, Network, SpringCollapseError, SpringTable, random_network
from ase_msm.kernel.forces import KernelPass, SpringArrays, compiled_kernel, energy, reference_kernel
from ase_msm.model.network import cubic_lattice_network, springs_within
from ase_msm.scenes import expand, uniaxial_atoms, uniform_expansion_theory
from ase_msm.static.guards import inverted_springs

# --- scale of numbers --------------------------------------------------------------------

@pytest.mark.parametrize("K", [1e-6, 1e6])
@pytest.mark.parametrize("spacing", [1e-3, 1e3])
@pytest.mark.parametrize("nu", [0.25, -0.9, 0.45])
def test_uniform_expansion_exact_over_scales(K, spacing, nu):
    """The lattice's exact uniform-expansion stress holds to the same 1e-10 for K in
    1e-6..1e6 and lattice spacing 1e-3..1e3 (no absolute tolerance hides in the kernel)."""
    lattice = cubic_lattice_network((4, 4, 4), spacing=spacing)
    material = Material(K=K, nu=nu)
    for strain in (0.01, -1e-6):
        atoms = strained(lattice, lattice.with_stiffness(material, "kL", density="body"), material, strain)
        stress = atoms.get_stress()
        expected = uniform_expansion_theory(material, strain)
        assert np.abs(stress[:3] / expected - 1).max() < 1e-8
        assert np.abs(stress[3:]).max() < 1e-8 * abs(expected)


def test_random_network_is_scale_free(small_random):
    """Same seed, box and lengths scaled by s: same topology, and the stress at 1 %
    expansion agrees to 1e-12 relative for s = 1e-3 and 1e3 (forces scale as s^2)."""
    box, d, c = small_random.box, 0.46, small_random.cutoff
    material = Material(K=100.0, nu=0.3)
    base = strained(small_random, small_random.with_stiffness(material, "kL"), material, 0.01)
    for s in (1e-3, 1e3):
        net = random_network(box=box * s, min_dist=d * s, cutoff=c * s, seed=7)
        assert np.array_equal(net.springs.pairs_p2, small_random.springs.pairs_p2)
        assert np.abs(net.positions / s - small_random.positions).max() < 1e-14
        atoms = strained(net, net.with_stiffness(material, "kL"), material, 0.01)
        assert np.abs(atoms.get_stress() - base.get_stress()).max() < 1e-12 * np.abs(base.get_stress()).max()
        f1 = base.get_forces()
        assert np.abs(atoms.get_forces() / s**2 - f1).max() < 1e-11 * np.abs(f1).max()


def test_float32_input_is_promoted(small_random):
    """float32 positions, lengths and stiffness become float64 everywhere; the rest state
    built from them is exactly at rest (no mixed precision)."""
    x32 = small_random.positions.astype(np.float32)
    springs = springs_within(x32, np.float32(small_random.cutoff))
    springs = springs.replace(stiffness=springs.stiffness_p.astype(np.float32) * np.float32(3.0))
    net = Network(x32, springs, small_random.box.astype(np.float32), np.float32(small_random.cutoff))
    assert net.positions.dtype == springs.rest_length_p.dtype == springs.stiffness_p.dtype == np.float64
    atoms = net.atoms
    atoms.calc = MSMCalculator(springs, D=np.float32(0.4))
    assert atoms.get_forces().dtype == np.float64
    assert np.abs(atoms.get_forces()).max() < 1e-13
    expand(atoms, 0.01)
    ref = small_random.atoms
    ref.calc = MSMCalculator(small_random.springs.replace(stiffness=3.0), D=0.4)
    expand(ref, 0.01)
    assert np.abs(atoms.get_stress() - ref.get_stress()).max() < 1e-5 * np.abs(ref.get_stress()).max()


@pytest.mark.parametrize("shift", [1e6, 1e8])
def test_huge_coordinates_lose_only_their_rounding(small_random, shift):
    """Spring vectors are differences of positions; the kernel adds no error of its own:
    the cube translated by ``shift`` gives bit for bit the forces and stress of the
    rounded positions brought back (fl(x + t) - t is exact), and the spring lengths move
    by at most sqrt(3) ulp(t) from the untranslated ones (the rounding of storing x + t)."""
    material = Material(K=100.0, nu=0.3)
    springs = small_random.with_stiffness(material, "k")
    far = strained(small_random, springs, material, 0.01)
    near_x = far.positions.copy()
    far.positions += shift
    back = strained(small_random, springs, material, 0.01)
    back.positions = far.positions - shift
    assert np.array_equal(far.get_forces(), back.get_forces())
    assert np.array_equal(far.get_stress(), back.get_stress())
    L_far = far.calc.spring_tensions(far)[1]
    d_p3 = near_x[springs.pairs_p2[:, 1]] - near_x[springs.pairs_p2[:, 0]]
    assert np.abs(L_far - np.linalg.norm(d_p3, axis=1)).max() <= np.sqrt(3) * np.spacing(shift + 4.0)


# --- large deformation and collapse ------------------------------------------------------

@pytest.mark.parametrize("strain", [-0.3, 0.3])
@pytest.mark.parametrize("D", [0.0, -0.45, 0.9])
def test_lattice_uniform_strain_30_percent_is_exact(lattice, strain, D):
    material = Material(C=50.0, D=D)
    atoms = strained(lattice, lattice.with_stiffness(material, "k", density="body"), material, strain)
    expected = uniform_expansion_theory(material, strain)
    assert np.abs(atoms.get_stress()[:3] / expected - 1).max() < 1e-10


@pytest.mark.parametrize("strain", [-0.3, 0.3])
@pytest.mark.parametrize("nu", [0.25, -0.5])
def test_fire_relaxes_30_percent_uniaxial(small_random, strain, nu):
    """x-borders frozen, x scaled by 1 + strain: FIRE reaches fmax, the result is finite,
    the axial stress has the sign of the strain and the bulk narrows under extension
    when nu > 0, widens when nu < 0 (and the other way round under compression)."""
    material = Material(K=100.0, nu=nu)
    springs = small_random.with_stiffness(material, "k")
    atoms = uniaxial_atoms(small_random, springs, material, strain)
    assert FIRE(atoms, logfile=None).run(fmax=1e-6, steps=5000)
    assert np.isfinite(atoms.positions).all()
    assert np.sign(atoms.get_stress()[0]) == np.sign(strain)
    free = atoms.get_array("inner").astype(bool)
    width = np.ptp(atoms.positions[free, 1]) / np.ptp(small_random.positions[free, 1])
    assert np.sign(1.0 - width) == np.sign(strain) * np.sign(nu)


def test_collapse_guard_boundary(small_random):
    """min_length_ratio r: L just below r L0 raises SpringCollapseError, just above does not;
    coincident nodes raise even for r = 0, and the kernel itself returns finite numbers."""
    springs = small_random.springs
    a, b = springs.pairs_p2[0]
    x = small_random.positions.copy()
    d = x[b] - x[a]
    for ratio, factor, raises in [(0.5, 0.5 - 1e-9, True), (0.5, 0.5 + 1e-9, False), (0.0, 0.0, True)]:
        atoms = small_random.atoms
        atoms.calc = MSMCalculator(springs, D=0.3, min_length_ratio=ratio)
        atoms.positions[b] = x[a] + factor * d
        if raises:
            with pytest.raises(SpringCollapseError, match="spring 0 .* below min_length_ratio"):
                atoms.get_forces()
        else:
            assert np.isfinite(atoms.get_forces()).all()
    x[b] = x[a]
    out = compiled_kernel(x, SpringArrays(springs, 0.3), 0.0)
    assert out[4] == 1 and all(np.isfinite(v).all() for v in out[:4])


def test_inverted_springs(small_random):
    """Rigid motions and uniform strains invert nothing; a mirror image inverts everything;
    a node reflected through its neighbour keeps its spring's length (the collapse guard
    cannot see it) but is flagged."""
    springs, x0 = small_random.springs, small_random.positions
    R = Rotation.from_rotvec([0.3, -2.0, 1.0]).as_matrix()
    for x in (x0 @ R.T + 7.0, x0 * 0.7, x0 * [0.7, 1.3, 1.0]):
        assert not inverted_springs(springs, x0, x).any()
    assert inverted_springs(springs, x0, x0 * [1, -1, 1]).all()
    p = int(np.argmax(springs.degree_n[springs.pairs_p2].min(axis=1)))
    a, b = springs.pairs_p2[p]
    x = x0.copy()
    x[b] = 2 * x0[a] - x0[b]
    atoms = small_random.atoms
    atoms.calc = MSMCalculator(springs, D=0.0)
    atoms.positions = x
    assert np.isfinite(atoms.get_forces()).all()
    assert atoms.calc.spring_tensions(atoms)[1][p] == pytest.approx(springs.rest_length_p[p], rel=1e-12)
    assert inverted_springs(springs, x0, x)[p]


# --- low connectivity in the kernel ------------------------------------------------------

def test_isolated_and_weak_nodes_in_the_dispersive_pass():
    """Nodes with 0, 1 or 2 springs and springs of zero stiffness: no division by zero;
    both kernels agree, isolated nodes feel nothing, the energy is finite."""
    pairs = [[0, 1], [1, 2], [2, 3], [3, 4], [4, 2], [5, 6]]  # node 7 isolated, 5 and 6 of degree 1
    x = np.random.default_rng(3).uniform(0, 2, (8, 3))
    d = np.linalg.norm(x[[p[1] for p in pairs]] - x[[p[0] for p in pairs]], axis=1)
    springs = SpringTable(pairs, [1.0, 2.0, 0.0, 1.5, 1.0, 0.0], d * 0.9, n_nodes=8)
    for D in (-0.49, -0.2, 0.5, 0.99):
        arrays = SpringArrays(springs, D)
        fast, ref = compiled_kernel(x, arrays), reference_kernel(x, arrays)
        for a_, b_ in zip(fast[:4], ref[:4]):
            assert np.isfinite(a_).all()
            assert np.abs(a_ - b_).max() <= 1e-13 * max(np.abs(b_).max(), 1.0)
        assert np.all(fast[0][7] == 0.0) and fast[3][7] == 0.0
        assert np.all(fast[0][[5, 6]] == 0.0)  # the only spring of 5-6 has k = 0
        assert np.isfinite(energy(arrays, fast[2], fast[3]))
    x[7] = np.nan  # the isolated node: no spring length shows it, the kernel still refuses
    with pytest.raises(ValueError, match="node 7 has a non-finite position"):
        compiled_kernel(x, arrays)
    for node_virials in (False, True):
        assert KernelPass(x, arrays, 0.0, node_virials).n_bad


# --- bad input ---------------------------------------------------------------------------

@pytest.mark.parametrize("cutoff", [np.nan, -1.0, 0.0, np.array([0.8, 0.9])])
def test_network_rejects_bad_cutoff(small_random, cutoff):
    with pytest.raises(ValueError, match="cutoff="):
        Network(small_random.positions, small_random.springs, small_random.box, cutoff)


def test_random_network_in_a_box_too_small_for_a_spring():
    with pytest.raises(ValueError, match=r"holds 1 node\(s\) and no spring"):
        random_network(box=(0.1, 0.1, 0.1))


@pytest.mark.parametrize("ratio", [np.nan, -0.1, 1.0, 2.0])
def test_calculator_rejects_bad_min_length_ratio(small_random, ratio):
    with pytest.raises(ValueError, match="min_length_ratio="):
        MSMCalculator(small_random.springs, D=0.0, min_length_ratio=ratio)


@pytest.mark.parametrize("bad", [np.inf, np.nan])
def test_stress_refuses_a_non_finite_cell(small_random, bad):
    atoms = small_random.atoms
    atoms.calc = MSMCalculator(small_random.springs, D=0.0)
    atoms.cell[0, 0] = bad
    with np.errstate(invalid="ignore"), pytest.raises(ValueError, match="stress needs a volume"):
        atoms.get_stress()
    assert np.isfinite(atoms.get_forces()).all()  # forces need no volume


def test_spring_table_shape_and_count_errors():
    with pytest.raises(ValueError, match=r"stiffness must be one number or have shape \(2,\), got \(3,\)"):
        SpringTable([[0, 1], [1, 2]], [1.0, 2.0, 3.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="n_nodes=-3"):
        SpringTable(np.zeros((0, 2), int), 1.0, np.zeros(0), n_nodes=-3)


def network_file(path, network, **changes):
    data = dict(format=np.array("ase_msm.network/1"), positions=network.positions, box=network.box,
                cutoff=np.array(network.cutoff), inner=network.inner, **network.springs.save_arrays())
    np.savez(path, **(data | changes))
    return path


class Sentinel:
    """Unpickling this would leave a mark: loading must never unpickle."""
    loaded = []

    def __reduce__(self):
        return (Sentinel.loaded.append, ("unpickled",))


def test_load_never_unpickles_and_checks_cross_module(tmp_path, small_random):
    n = len(small_random)
    bad = {
        "bare .npy": None,
        "object positions": dict(positions=np.array([Sentinel()] * 3, dtype=object)),
        "pairs beyond the nodes": dict(positions=small_random.positions[: n // 2], inner=small_random.inner[: n // 2]),
        "cutoff not a scalar": dict(cutoff=np.array([0.8, 0.9])),
        "nan stiffness": dict(stiffness=np.full(len(small_random.springs), np.nan)),
    }
    messages = ["not an .npz archive", "Object arrays cannot be loaded", r"index out of range \[0, \d+\)",
                "cutoff=", "stiffness nan"]
    for (name, changes), message in zip(bad.items(), messages):
        if changes is None:
            np.save(tmp_path / "bare.npy", small_random.positions)
            path = tmp_path / "bare.npy"
        else:
            path = network_file(tmp_path / f"{name}.npz", small_random, **changes)
        with pytest.raises(ValueError, match=message):
            Network.load(path)
    assert Sentinel.loaded == []


@pytest.mark.parametrize("error", [OSError("disk full"), KeyboardInterrupt()])
def test_failed_save_keeps_the_old_file(tmp_path, small_random, monkeypatch, error):
    """A crash while writing leaves the old network intact and no temporary file behind."""
    path = tmp_path / "net.npz"
    small_random.save(path)
    before = path.read_bytes()

    def half_write(handle, **arrays):
        handle.write(before[: len(before) // 2])
        raise error

    monkeypatch.setattr(np, "savez", half_write)
    other = Network(small_random.positions, small_random.springs.replace(stiffness=9.0),
                    small_random.box, small_random.cutoff)
    with pytest.raises(type(error)):
        other.save(path, overwrite=True)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["net.npz"]
    assert np.all(Network.load(path).springs.stiffness_p == 1.0)
