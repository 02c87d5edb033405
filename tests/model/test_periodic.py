"""Periodic networks: RSA and the pair search in a periodic box, periodic networks with an MSMCalculator."""
import ase.io
import numpy as np
import pytest
from ase.constraints import FixAtoms
from ase.filters import FrechetCellFilter
from ase.optimize import FIRE, LBFGS
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from ase_msm import Material, MSMCalculator, Network, cubic_lattice_network, random_network, results
from ase_msm.analysis.hardy import hardy_stresses, node_probes
from ase_msm.model.geometry import nearest_shifts, spring_vectors
from ase_msm.model.network import spatial_order
from ase_msm.model.pairs import periodic_pairs_within
from ase_msm.model.rsa import GROWTH, PAPER_ATTEMPTS, random_points
from ase_msm.model.springs import SpringTable
from ase_msm.static.guards import inverted_springs, local_deformation
from ase_msm.tuning import probe_nodes

BOX = np.array([2.6, 2.1, 1.9])  # small, not a cube


def _min_image(d_n3, box):
    return d_n3 - box * np.rint(d_n3 / box)


def _far_enough(points, x, min_dist, box, pbc):
    if not points:
        return True
    d = np.asarray(points) - x
    d = _min_image(d, box) if pbc else d
    return bool(np.all(np.einsum("ij,ij->i", d, d) >= min_dist**2))


def _reference_rejection_rule(box, min_dist, seed, max_rejections, pbc):
    """The paper's rule by brute force on numpy's legacy stream (numba's generator is the same MT19937)."""
    rng, points, rejected = np.random.RandomState(seed), [], 0
    while rejected < max_rejections:
        x = rng.random_sample(3) * box
        if _far_enough(points, x, min_dist, box, pbc):
            points.append(x)
            rejected = 0
        else:
            rejected += 1
    return np.array(points)


def _reference_swept(box, min_dist, seed, attempts, pbc):
    """The RSA-time rule by brute force: the same sweeps over the same cell grid, same stream."""
    rng, points = np.random.RandomState(seed), []
    cell = min_dist / np.sqrt(3.0)
    shape = np.maximum(np.ceil(box / cell).astype(int), 1)
    cell_3 = box / shape if pbc else np.full(3, cell)
    sphere = np.pi / 6 * min_dist**3
    rate, t = 1.0, 0.0
    while t < attempts:
        dt = min((GROWTH * len(points) + 64.0) / rate * sphere / np.prod(box), attempts - t)
        t += dt
        before, tried = len(points), 0
        for i in range(shape[0]):
            for j in range(shape[1]):
                for _ in range(rng.poisson(dt / sphere * cell_3[0] * cell_3[1] * box[2])):
                    x = np.array([(i + rng.random_sample()) * cell_3[0], (j + rng.random_sample()) * cell_3[1],
                                  rng.random_sample() * box[2]])
                    if np.any(x >= box):
                        continue
                    tried += 1
                    if _far_enough(points, x, min_dist, box, pbc):
                        points.append(x)
        rate = max(len(points) - before, 0.5) / max(tried, 1)
    return np.array(points)


def _rows(x_n3):
    return x_n3[np.lexsort(x_n3.T[::-1])]


@pytest.mark.parametrize("pbc", [False, True])
def test_rsa_rules_equal_brute_force(pbc):
    """Both stopping rules, free and periodic, give exactly the points of a brute-force RSA on the
    same random stream: the periodic option leaves the free path's candidates and decisions as they were."""
    x = random_points(BOX, 0.46, seed=5, max_rejections=200, pbc=pbc)
    assert np.array_equal(x, _reference_rejection_rule(BOX, 0.46, 5, 200, pbc))
    swept = random_points(BOX, 0.46, seed=5, attempts=30.0, pbc=pbc)
    assert np.array_equal(_rows(swept), _rows(_reference_swept(BOX, 0.46, 5, 30.0, pbc)))
    assert len(x) > 40 and len(swept) > 40


@pytest.mark.parametrize("rule", [{}, {"attempts": 40.0}])
def test_periodic_rsa_contract(rule):
    x = random_points(BOX, 0.46, seed=2, pbc=True, **rule)
    assert np.all((x >= 0) & (x < BOX))
    d = _min_image(x[:, None] - x[None], BOX)
    r = np.linalg.norm(d, axis=-1) + np.eye(len(x))
    assert r.min() >= 0.46
    assert np.array_equal(x, random_points(BOX, 0.46, seed=2, pbc=True, **rule))
    free = random_points(BOX, 0.46, seed=2, **rule)
    straight = np.linalg.norm(free[:, None] - free[None], axis=-1)
    assert (_min_image(free[:, None] - free[None], BOX) ** 2).sum(-1)[straight > 0.46].min() < 0.46**2  # free ignores images
    with pytest.raises(ValueError, match=r"periodic box \(2.6, 2.1, 0.9\) must exceed 2 \* min_dist = 0.92"):
        random_points((2.6, 2.1, 0.9), 0.46, pbc=True, **rule)


def test_periodic_pairs_equal_brute_force_minimum_image():
    x = random_points(BOX * 1.5, 0.46, seed=4, pbc=True)
    box = BOX * 1.5
    pairs, d, shift = periodic_pairs_within(x, 0.885, box)
    r = np.linalg.norm(_min_image(x[None] - x[:, None], box), axis=-1)
    i, j = np.nonzero(np.triu(r < 0.885, 1))
    assert np.array_equal(pairs, np.c_[i, j])  # every pair once, a < b, sorted by (a, b)
    assert shift.dtype == np.int8 and set(np.unique(shift)) == {-1, 0, 1}
    assert np.allclose(np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]] + shift * box, axis=1), d, rtol=0, atol=1e-14)
    assert np.allclose(d, r[i, j], rtol=0, atol=1e-14)
    # a box of 2 cells per axis (each neighbour cell once) and of many
    for scale in (1.0, 3.0):
        y = random_points(BOX * scale, 0.46, seed=1, pbc=True)
        r = np.linalg.norm(_min_image(y[None] - y[:, None], BOX * scale), axis=-1)
        assert len(periodic_pairs_within(y, 0.885, BOX * scale)[0]) == np.triu(r < 0.885, 1).sum()


def test_periodic_pairs_refuse_bad_input():
    x = random_points(BOX, 0.46, seed=1, pbc=True)
    with pytest.raises(ValueError, match=r"cutoff=0.95 must be below half the periodic box \(2.6, 2.1, 1.9\)"):
        periodic_pairs_within(x, 0.95, BOX)
    with pytest.raises(ValueError, match=r"node 3 at .* lies outside the periodic box"):
        periodic_pairs_within(np.where(np.arange(len(x))[:, None] == 3, x + BOX, x), 0.885, BOX)
    with pytest.raises(ValueError, match=r"box=\(2.6, -1.0, 1.9\) must be three finite positive lengths"):
        periodic_pairs_within(x, 0.885, (2.6, -1.0, 1.9))


# --- periodic networks (the spring table's shifts, MSMCalculator on periodic atoms) ---

PBOX = (3.6, 3.2, 3.0)


@pytest.fixture(scope="module")
def periodic_net():
    return random_network(box=PBOX, seed=3, attempts=PAPER_ATTEMPTS, pbc=True)


def _stiff(net, nu=0.25, rule="k"):
    material = Material(K=100.0, nu=nu)
    return material, net.with_stiffness(material, rule)


def _periodic_atoms(net, nu=0.25, rule="k", jiggle=0.0, seed=0):
    material, springs = _stiff(net, nu, rule)
    atoms = net.atoms
    atoms.calc = MSMCalculator(springs, material=material)
    if jiggle:
        atoms.positions += np.random.default_rng(seed).normal(scale=jiggle, size=atoms.positions.shape)
    return atoms


def test_free_network_is_built_as_before():
    """pbc=False (the default) builds the free network of the brute-force RSA: same points in the
    same spatial order, the cKDTree's pairs, no shifts, non-periodic atoms with FixAtoms."""
    net = random_network(box=BOX, seed=5, max_rejections=200)
    assert np.array_equal(net.positions, spatial_order(_reference_rejection_rule(BOX, 0.46, 5, 200, False), 0.885))
    assert {tuple(p) for p in net.springs.pairs_p2} == cKDTree(net.positions).query_pairs(0.885)
    assert not net.periodic and net.springs.shift_p3 is None and not net.inner.all()
    atoms = net.atoms
    assert not atoms.pbc.any() and isinstance(atoms.constraints[0], FixAtoms)


def test_every_node_of_a_periodic_network_has_a_full_neighbourhood():
    """Springs per node over all nodes of a periodic box match those of a free cube's inner nodes."""
    periodic = random_network(box=(6.0,) * 3, seed=1, attempts=PAPER_ATTEMPTS, pbc=True)
    free = random_network(box=(6.0,) * 3, seed=1, attempts=PAPER_ATTEMPTS)
    deg_p, deg_f = periodic.springs.degree_n, free.springs.degree_n[free.inner]
    assert periodic.inner.all() and periodic.springs_per_inner_node == deg_p.mean()
    assert abs(deg_p.mean() - deg_f.mean()) < 0.4 and 0.8 < deg_p.std() / deg_f.std() < 1.25
    assert deg_p.min() >= deg_f.min() - 1 > free.springs.degree_n[~free.inner].min()  # no surface nodes
    assert abs(len(periodic) / 6.0**3 / (free.inner.sum() / (6.0 - 2 * 0.885) ** 3) - 1) < 0.03  # the bulk density


def test_periodic_network_springs_are_the_minimum_image_pairs(periodic_net):
    x, box = periodic_net.positions, np.asarray(PBOX)
    r = np.linalg.norm(_min_image(x[None] - x[:, None], box), axis=-1)
    i, j = np.nonzero(np.triu(r < 0.885, 1))
    springs = periodic_net.springs
    assert springs.periodic and np.array_equal(springs.pairs_p2, np.c_[i, j])
    d_p3 = spring_vectors(x, springs.pairs_p2, springs.shift_p3, np.diag(box))
    assert np.allclose(np.linalg.norm(d_p3, axis=1), springs.rest_length_p, rtol=0, atol=1e-14)
    atoms = periodic_net.atoms
    assert atoms.pbc.all() and np.array_equal(atoms.cell.array, np.diag(box)) and not atoms.constraints
    assert probe_nodes(periodic_net, 1.3).all()  # probes see across the boundary: no border to keep off
    lo, hi = periodic_net.bulk_region()
    assert np.array_equal(lo, np.zeros(3)) and np.array_equal(hi, box) and periodic_net.bulk_springs().all()
    with pytest.raises(ValueError, match=r"cutoff=1.6 must be below half the periodic box \(3.6, 3.2, 3.0\)"):
        random_network(box=PBOX, cutoff=1.6, pbc=True)


def test_periodic_cubic_lattice_has_18_springs_per_node():
    lattice = cubic_lattice_network((4, 5, 6), spacing=0.5, pbc=True)
    assert np.all(lattice.springs.degree_n == 18) and lattice.inner.all() and len(lattice.springs) == 9 * 120
    assert sorted(set(np.round(lattice.springs.rest_length_p, 12))) == [0.5, round(0.5 * np.sqrt(2), 12)]
    with pytest.raises(ValueError, match=r"shape=\(4, 3, 6\): a periodic lattice needs at least 4 nodes"):
        cubic_lattice_network((4, 3, 6), pbc=True)


@pytest.mark.parametrize("rule", ["k", "kL"])
def test_eq15_fills_the_periodic_box(periodic_net, rule):
    """No surface: density 'bulk' = 'body' = all springs over the box, and the affine trace of the
    stress at uniform strain eps is exactly 9 K eps / (1 + eps)^2 (Eq. 15, D = 0)."""
    material, springs = _stiff(periodic_net, 0.25, rule)
    assert np.array_equal(springs.stiffness_p, periodic_net.with_stiffness(material, rule, density="body").stiffness_p)
    atoms = periodic_net.atoms
    atoms.calc = MSMCalculator(springs, material=material)
    eps = 0.01
    atoms.set_cell(atoms.cell * (1 + eps), scale_atoms=True)
    assert np.isclose(atoms.get_stress()[:3].sum(), 9 * material.K * eps / (1 + eps) ** 2, rtol=1e-12)


@pytest.mark.parametrize("nu", [0.25, 0.4, -0.5])
def test_periodic_forces_sum_to_zero_and_ignore_images(periodic_net, nu):
    """Zero net force (not torque: a periodic body has none conserved); the same forces and stress
    after shifting every node by any vector, wrapping into the cell, and moving one node by a
    lattice vector."""
    atoms = _periodic_atoms(periodic_net, nu, "kL", jiggle=0.03)
    atoms.set_cell(atoms.cell.array @ np.array([[1.01, 0.004, 0], [0, 0.995, 0.003], [0, 0, 1.002]]), scale_atoms=True)
    f0, s0 = atoms.get_forces(), atoms.get_stress()
    scale = np.abs(f0).max()
    assert scale > 1 and np.abs(f0.sum(axis=0)).max() < 1e-12 * scale * len(atoms)
    moved = [atoms.copy() for _ in range(3)]
    moved[0].positions += [0.37, -1.91, 2.6]
    moved[1].positions += [0.37, -1.91, 2.6]
    moved[1].wrap()
    moved[2].positions[5] += atoms.cell[0] - 2 * atoms.cell[2]
    assert not np.allclose(moved[1].positions, moved[0].positions)  # the wrap moved nodes
    for other in moved:
        other.calc = MSMCalculator(atoms.calc.springs, material=atoms.calc.material)
        assert np.allclose(other.get_forces(), f0, rtol=0, atol=1e-12 * scale)
        assert np.allclose(other.get_stress(), s0, rtol=0, atol=1e-12 * np.abs(s0).max())
    assert atoms.calc.arrays.shift_p3 is atoms.calc.springs.shift_p3  # in its images: the table as built
    atoms.positions[5] += atoms.cell[1]  # the same calculator: only node 5's springs are re-imaged
    atoms.wrap()
    assert np.allclose(atoms.get_forces(), f0, rtol=0, atol=1e-12 * scale)
    assert np.array_equal(atoms.calc.arrays.shift_p3, nearest_shifts(atoms.positions, atoms.calc.springs.pairs_p2,
                                                                      atoms.cell.array))
    assert not np.array_equal(moved[2].calc.arrays.shift_p3, atoms.calc.springs.shift_p3)  # re-imaged


def test_hardy_stress_and_strain_ignore_wrapping(periodic_net):
    atoms = _periodic_atoms(periodic_net, 0.4, "kL", jiggle=0.03, seed=2)
    probes = node_probes(periodic_net)
    sigma, eps = probes.stress(atoms), probes.strain(atoms.positions, cell=atoms.cell.array)
    wrapped = atoms.copy()
    wrapped.positions += [1.3, 0.0, -0.7]
    wrapped.wrap()
    wrapped.calc = MSMCalculator(atoms.calc.springs, material=atoms.calc.material)
    assert np.allclose(probes.stress(wrapped), sigma, rtol=0, atol=1e-12 * np.abs(sigma).max())
    assert np.allclose(probes.strain(wrapped.positions, cell=wrapped.cell.array), eps, rtol=0, atol=1e-12)
    assert np.allclose(hardy_stresses(wrapped), hardy_stresses(atoms), rtol=0, atol=1e-10 * np.abs(sigma).max())


def test_guards_ignore_wrapping(periodic_net):
    atoms = _periodic_atoms(periodic_net, 0.25, jiggle=0.01, seed=4)
    x, cell = periodic_net.positions, periodic_net.cell
    p = int(np.argmin(periodic_net.springs.rest_length_p))  # node a jumps over node b: spring p turns inside out
    atoms.positions[periodic_net.springs.pairs_p2[p, 0]] += 1.2 * periodic_net.springs.vectors(x, cell)[p]
    flipped = inverted_springs(periodic_net.springs, x, atoms.positions, cell, cell)
    F_n33, _ = local_deformation(periodic_net.springs, x, atoms.positions, cell, cell)
    atoms.positions += [0.0, 2.5, 0.0]
    atoms.wrap()
    assert flipped.any() and np.array_equal(inverted_springs(periodic_net.springs, x, atoms.positions, cell, cell), flipped)
    assert np.allclose(local_deformation(periodic_net.springs, x, atoms.positions, cell, cell)[0], F_n33, atol=1e-12)


def test_a_spring_across_half_the_cell_raises(periodic_net):
    """The image is decided in scaled coordinates: a spring whose nodes sit half a cell apart has two
    equally near images, and the re-imaging says so (naming the spring)."""
    atoms = _periodic_atoms(periodic_net)
    atoms.get_forces()
    a, b = (int(i) for i in periodic_net.springs.pairs_p2[0])
    atoms.positions[a] = atoms.positions[b] + [0.5 * PBOX[0], 0.0, 0.0]  # jumps: its springs get re-imaged
    with pytest.raises(ValueError, match=rf"spring 0 \(nodes \({a}, {b}\)\) lies half a cell across: its scaled "
                                         r"separation is \[-0.5, 0.0, 0.0\] cells, .* its periodic image is ambiguous"):
        atoms.get_forces()


def test_a_node_thrown_far_takes_the_nearest_scaled_image(periodic_net):
    """Not half a cell across: the image is unique, and the forces are those of the nearest images."""
    atoms = _periodic_atoms(periodic_net)
    node = int(np.argmax(atoms.positions[:, 0]))
    atoms.positions[node, 0] += 0.4 * PBOX[0]
    fresh = atoms.copy()
    fresh.calc = MSMCalculator(atoms.calc.springs, D=atoms.calc.D)
    atoms.positions[node, 0] -= 0.4 * PBOX[0]
    atoms.get_forces()  # imaged here, then the node jumps: only its springs are imaged again
    atoms.positions[node, 0] += 0.4 * PBOX[0]
    assert np.all(np.isfinite(atoms.get_forces()))
    assert np.allclose(atoms.get_forces(), fresh.get_forces(), rtol=0, atol=1e-12)


def _two_pass_virial(atoms, springs, D):
    """-(1/V) sum_p S_p L_p u u from the formulas of ase_msm.kernel.forces, in numpy, as a Voigt 6-vector."""
    d_p3 = spring_vectors(atoms.positions, springs.pairs_p2, springs.shift_p3, atoms.cell.array)
    L_p = np.linalg.norm(d_p3, axis=1)
    a_p, b_p, L0_p = springs.pairs_p2[:, 0], springs.pairs_p2[:, 1], springs.rest_length_p
    F_p = -springs.stiffness_p * (L_p - L0_p)
    n, b_n = len(atoms), springs.degree_n
    J_n = np.bincount(a_p, 0.5 * D * F_p * L0_p, n) + np.bincount(b_p, 0.5 * D * F_p * L0_p, n)
    S_p = (1 - abs(D)) * F_p + (J_n[a_p] / b_n[a_p] + J_n[b_p] / b_n[b_p]) / L0_p
    sigma = -np.einsum("p,pi,pj->ij", S_p / L_p, d_p3, d_p3) / atoms.get_volume()
    return sigma[[0, 1, 2, 1, 0, 0], [0, 1, 2, 2, 2, 1]]


@pytest.mark.parametrize("nu", [0.25, 0.4, -0.5])
def test_periodic_stress_is_the_spring_virial_over_the_cell(periodic_net, nu):
    atoms = _periodic_atoms(periodic_net, nu, "kL", jiggle=0.02, seed=1)
    atoms.set_cell(atoms.cell * [1.01, 0.99, 1.02], scale_atoms=True)
    expected = _two_pass_virial(atoms, atoms.calc.springs, atoms.calc.D)
    assert np.allclose(atoms.get_stress(), expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_pbc_must_match_the_spring_table(periodic_net, small_random):
    free = small_random.atoms
    free.calc = MSMCalculator(small_random.springs, D=0.0)
    free.pbc = True
    with pytest.raises(ValueError, match="pbc"):
        free.get_forces()
    periodic = _periodic_atoms(periodic_net)
    periodic.pbc = False
    with pytest.raises(ValueError, match="pbc"):
        periodic.get_forces()


@pytest.mark.parametrize("nu, optimizer", [(0.25, LBFGS), (0.4, FIRE), (-0.5, FIRE)])
def test_periodic_network_relaxes_under_frechet_cell_filter(periodic_net, nu, optimizer):
    """From a 1 % strained and sheared cell back to zero stress and the built cell (lengths and
    angles: the filter may leave a rigid rotation).  D != 0 with FIRE, which needs only forces.
    One BLAS thread: the filter's 3 x 3 expm/logm calls crawl under a busy OpenBLAS pool."""
    atoms = _periodic_atoms(periodic_net, nu, "k")
    atoms.set_cell(atoms.cell.array @ np.array([[1.01, 0.005, 0], [0, 1.01, 0], [0, 0, 1.01]]), scale_atoms=True)
    start = np.abs(atoms.get_stress()).max()
    assert start > 1.0
    with threadpool_limits(1):
        assert optimizer(FrechetCellFilter(atoms, exp_cell_factor=1.0), logfile=None).run(fmax=1e-5, steps=1000)
    assert np.abs(atoms.get_stress()).max() < 1e-5 * start
    assert np.allclose(atoms.cell.cellpar(), [*PBOX, 90, 90, 90], rtol=0, atol=1e-4)


def test_periodic_network_file_round_trips(periodic_net, tmp_path):
    material, springs = _stiff(periodic_net, 0.4, "kL")
    path = tmp_path / "periodic.npz"
    periodic_net.save(path, D=material.D, springs=springs)
    back = Network.load(path)
    assert back.periodic and np.array_equal(back.positions, periodic_net.positions) and back.inner.all()
    for name in ("pairs_p2", "stiffness_p", "rest_length_p", "shift_p3"):
        assert np.array_equal(getattr(back.springs, name), getattr(springs, name))
    atoms = ase.io.read(path)
    assert atoms.pbc.all() and np.array_equal(atoms.cell.array, np.diag(PBOX)) and not atoms.constraints
    reference = _periodic_atoms(periodic_net, 0.4, "kL")
    atoms.positions += 0.01 * np.sin(np.arange(atoms.positions.size)).reshape(-1, 3)
    reference.positions = atoms.positions
    assert np.array_equal(atoms.get_forces(), reference.get_forces())
    ase.io.write(tmp_path / "again.npz", atoms, format="msm-network")
    again = Network.load(tmp_path / "again.npz")
    assert np.array_equal(again.springs.shift_p3, springs.shift_p3) and again.periodic
    atoms.positions += [0.0, 0.0, 2.9]  # nodes leave the cell; the file keeps them consistent after the wrap
    atoms.wrap()
    ase.io.write(tmp_path / "wrapped.npz", atoms, format="msm-network")
    wrapped = Network.load(tmp_path / "wrapped.npz")
    assert not np.array_equal(wrapped.springs.shift_p3, springs.shift_p3)
    assert np.allclose(wrapped.springs.vectors(wrapped.positions, wrapped.cell),
                       springs.vectors(reference.positions, reference.cell), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="springs.periodic=False but the network has periodic=True"):
        periodic_net.save(tmp_path / "mixed.npz", springs=SpringTable(springs.pairs_p2, 1.0, springs.rest_length_p,
                                                                       n_nodes=len(periodic_net)))
    sheared = atoms.copy()
    sheared.calc = atoms.calc
    sheared.set_cell(atoms.cell.array + [[0, 0.1, 0], [0, 0, 0], [0, 0, 0]])
    with pytest.raises(ValueError, match="orthorhombic box; the cell has off-diagonal entries up to 0.1 Å"):
        ase.io.write(tmp_path / "sheared.npz", sheared, format="msm-network")
    sheared.set_cell(atoms.cell.array + [[0, 3e-8, 0], [0, 0, -2e-8], [0, 0, 0]])  # what FrechetCellFilter leaves
    ase.io.write(tmp_path / "nearly.npz", sheared, format="msm-network")
    nearly = Network.load(tmp_path / "nearly.npz")
    assert np.array_equal(nearly.box, np.diag(atoms.cell.array)) and np.array_equal(nearly.springs.shift_p3,
                                                                                     wrapped.springs.shift_p3)


def test_periodic_ase_db_row_round_trips(periodic_net, tmp_path):
    material, springs = _stiff(periodic_net, 0.4, "kL")
    atoms = _periodic_atoms(periodic_net, 0.4, "kL", jiggle=0.02)
    atoms.wrap()
    row_id = results.write_row(tmp_path / "p.db", periodic_net, springs, atoms, material=material)
    net2, springs2, atoms2 = results.read_row(tmp_path / "p.db", row_id)
    assert net2.periodic and atoms2.pbc.all() and np.array_equal(springs2.shift_p3, springs.shift_p3)
    assert np.array_equal(atoms2.get_forces(), atoms.get_forces())


def test_file_without_shifts_is_a_free_network(small_random, tmp_path):
    """An older network file (no shifts, no periodic flag) loads as a free network."""
    path = tmp_path / "free.npz"
    small_random.save(path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k not in ("shifts", "periodic")}
    np.savez(tmp_path / "old.npz", **arrays)
    old = Network.load(tmp_path / "old.npz")
    assert not old.periodic and np.array_equal(old.springs.pairs_p2, small_random.springs.pairs_p2)
    assert not ase.io.read(tmp_path / "old.npz").pbc.any()


def _lattice_stress(lattice, k1, k2, F):
    """Stress of the periodic lattice (nn stiffness k1, nnn k2, D = 0) under the deformation gradient F."""
    springs = lattice.springs.replace(stiffness=np.where(lattice.springs.rest_length_p < 1.2 * SPACING, k1, k2))
    atoms = lattice.atoms
    atoms.calc = MSMCalculator(springs, D=0.0)
    atoms.set_cell(atoms.cell.array @ F.T, scale_atoms=True)
    return atoms.get_stress()


SPACING = 0.7


def test_periodic_cubic_lattice_stress_is_analytic():
    """nn springs k1 (length a), nnn springs k2 (a sqrt 2), D = 0, per node volume a^3:
    sigma = (1/a^3) sum_p k_p dL_p L_p u u.  Uniform scaling by 1 + eps stretches every spring by
    eps L0, so sigma_xx = eps (k1 + 4 k2) / (a (1 + eps)^2) exactly (3 nn springs per node give
    k1 a^2, the 4 nnn ones off the yz plane 4 k2 2a^2 / 2).  Small strain: C11 = (k1 + 2 k2) / a,
    C12 = C44 = k2 / a (Cauchy), K = (k1 + 4 k2) / (3 a); checked by central differences."""
    lattice = cubic_lattice_network((4, 4, 5), spacing=SPACING, pbc=True)
    k1, k2, a = 2.0, 0.6, SPACING
    for eps in (1e-3, 0.02, -0.01):
        s = _lattice_stress(lattice, k1, k2, np.eye(3) * (1 + eps))
        assert np.allclose(s, eps * (k1 + 4 * k2) / (a * (1 + eps) ** 2) * np.array([1, 1, 1, 0, 0, 0]),
                           rtol=1e-12, atol=1e-12)
    h = 1e-6
    def derivative(i, j):
        E = np.zeros((3, 3))
        E[i, j] = E[j, i] = h
        return (_lattice_stress(lattice, k1, k2, np.eye(3) + E) - _lattice_stress(lattice, k1, k2, np.eye(3) - E)) / (2 * h)
    assert np.allclose(derivative(0, 0), [(k1 + 2 * k2) / a, k2 / a, k2 / a, 0, 0, 0], rtol=1e-8, atol=1e-8)
    assert np.allclose(derivative(1, 2) / 2, [0, 0, 0, k2 / a, 0, 0], rtol=1e-8, atol=1e-8)


@pytest.mark.filterwarnings("ignore:logm result may be inaccurate")  # FrechetCellFilter's, harmless
@pytest.mark.parametrize("shear", [0.01, 0.05])
def test_a_box_just_above_twice_the_cutoff_relaxes_and_reloads(shear, tmp_path):
    """Box 1.8, cutoff 0.885: jiggled 0.01 Å a spring is longer than half the box (0.9), which the
    Cartesian rule refused; in scaled coordinates its image is unique (and shear-invariant), so a fresh
    calculator keeps the table's shifts, FrechetCellFilter relaxes the state and a reread one agrees."""
    net = random_network(box=(1.8, 1.8, 1.8), seed=1, pbc=True)
    material = Material(K=100.0, nu=0.3)
    atoms = net.atoms
    atoms.calc = MSMCalculator(net.with_stiffness(material, "kL"), material=material)
    atoms.positions += np.random.default_rng(1).normal(scale=0.01, size=atoms.positions.shape)
    cell = atoms.cell.array.copy()
    cell[1, 0] += shear * cell[0, 0]
    atoms.set_cell(cell, scale_atoms=True)
    pairs, shifts = net.springs.pairs_p2, net.springs.shift_p3
    assert np.linalg.norm(spring_vectors(atoms.positions, pairs, shifts, cell), axis=1).max() > 0.9  # the edge is hit
    assert np.array_equal(nearest_shifts(atoms.positions, pairs, cell), shifts)
    cell_filter = FrechetCellFilter(atoms)
    start = np.abs(cell_filter.get_forces()).max()
    FIRE(cell_filter, logfile=None).run(fmax=1e-4, steps=150)  # to 1e-4: 100 (1 %) - 860 (5 %) steps, 1.6-18 s
    assert np.abs(cell_filter.get_forces()).max() < 0.1 * start
    ase.io.write(tmp_path / "relaxed.traj", atoms)
    reread = ase.io.read(tmp_path / "relaxed.traj")
    reread.calc = MSMCalculator(atoms.calc.springs, material=material)
    assert np.allclose(reread.get_forces(), atoms.get_forces(), rtol=0, atol=1e-12)
    assert np.allclose(reread.get_stress(), atoms.get_stress(), rtol=0, atol=1e-12)


def test_a_corrupted_cell_shift_is_refused_on_load(periodic_net, tmp_path):
    periodic_net.save(tmp_path / "net.npz")
    assert np.array_equal(Network.load(tmp_path / "net.npz").springs.shift_p3, periodic_net.springs.shift_p3)
    with np.load(tmp_path / "net.npz") as data:
        arrays = {key: data[key] for key in data.files}
    arrays["shifts"] = arrays["shifts"].copy()
    p = int(np.flatnonzero(np.any(arrays["shifts"] != 0, axis=1))[0])
    arrays["shifts"][p] = 0
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ValueError, match=rf"bad.npz: spring {p} \(nodes .*\) has the cell shift \(0, 0, 0\) but its nodes' "
                                         r"nearest image is through .* the cell shifts do not match the positions"):
        Network.load(tmp_path / "bad.npz")
