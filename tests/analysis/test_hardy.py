"""Hardy stress and local strain (Section 4, Eq. 16): lens volumes, bond values, fits."""
import numpy as np
import pytest
from ase.calculators.emt import EMT
from conftest import jiggle
from scipy.spatial.transform import Rotation

from ase_msm import Material, MSMCalculator, cubic_lattice_network
from ase_msm.analysis.hardy import (
    HardyProbes,
    bond_matrix,
    default_radius,
    hardy_stresses,
    lens_volume,
    node_probes,
    von_mises,
)
from ase_msm.scenes import expand, uniform_expansion_theory

SPHERE = 4.0 / 3.0 * np.pi


def cap_disc_area(R, r, d):
    """pi a^2, a the radius of the circle where the two sphere surfaces meet."""
    h = (d * d + R * R - r * r) / (2 * d)
    return np.pi * (R * R - h * h)


# --- lens volume -----------------------------------------------------------------

@pytest.mark.parametrize("R, r, d", [(1.0, 0.3, 1.1), (1.0, 0.8, 0.5), (0.4, 1.2, 1.0), (0.7, 0.7, 0.2)])
def test_lens_volume_matches_monte_carlo(R, r, d):
    rng = np.random.default_rng(0)
    n = 400_000
    small, big, shift = (r, R, d) if r <= R else (R, r, d)
    u = rng.normal(size=(n, 3))
    points = small * u / np.linalg.norm(u, axis=1)[:, None] * rng.random(n)[:, None] ** (1 / 3)
    points[:, 0] += shift  # the small sphere sits at (d, 0, 0), the big one at the origin
    fraction = np.mean(np.linalg.norm(points, axis=1) < big)
    sigma = np.sqrt(fraction * (1 - fraction) / n)
    assert 0.05 < fraction < 0.95
    assert abs(lens_volume(R, r, d) / (SPHERE * small**3) - fraction) < 5 * sigma


def test_lens_volume_limits():
    R, r = 1.3, 0.4
    assert lens_volume(R, r, R + r) == 0.0                      # touching from outside
    assert lens_volume(R, r, 5.0) == 0.0                        # disjoint
    assert lens_volume(R, r, 0.0) == pytest.approx(SPHERE * r**3, rel=1e-15)  # concentric
    assert lens_volume(R, r, R - r) == pytest.approx(SPHERE * r**3, rel=1e-15)  # touching from inside
    assert lens_volume(R, R, 0.0) == pytest.approx(SPHERE * R**3, rel=1e-15)  # R = r, d = 0
    eps = 1e-9  # continuous at both ends of the partial range
    assert lens_volume(R, r, R - r + eps) == pytest.approx(SPHERE * r**3, rel=1e-7)
    assert lens_volume(R, r, R + r - eps) < 1e-15
    assert lens_volume(R, R, 1e-300) == pytest.approx(SPHERE * R**3, rel=1e-12)  # R = r, d -> 0
    d = np.linspace(0.0, 3.0, 301)
    v = lens_volume(R, r, d)
    assert np.all(np.isfinite(v)) and np.all(np.diff(v) <= 1e-15)
    assert np.array_equal(v, lens_volume(r, R, d))              # symmetric in the radii


def test_lens_volume_derivative_is_minus_disc_area():
    """d V / d d = -pi a^2 (the flux of a constant field through the moving cap)."""
    R, r = np.array([1.0, 1.0, 0.5, 0.9]), np.array([0.3, 0.8, 1.1, 0.9])
    d = np.array([1.1, 0.5, 1.0, 0.4])
    h = 1e-6
    slope = (lens_volume(R, r, d + h) - lens_volume(R, r, d - h)) / (2 * h)
    assert np.allclose(slope, -cap_disc_area(R, r, d), rtol=1e-8)


def test_lens_volume_broadcasts():
    v = lens_volume(1.0, np.array([0.2, 0.5])[:, None], np.linspace(0, 2, 5)[None, :])
    assert v.shape == (2, 5)
    assert v[0, 0] == pytest.approx(SPHERE * 0.2**3)


@pytest.mark.parametrize("R, r, d", [(-1.0, 1.0, 0.5), (1.0, np.nan, 0.5), (1.0, 1.0, -0.1), (np.inf, 1.0, 0.0)])
def test_lens_volume_rejects_bad_input(R, r, d):
    with pytest.raises(ValueError, match="finite and >= 0"):
        lens_volume(R, r, d)


# --- bond values -----------------------------------------------------------------

def brute_force_bonds(probes_m3, x_n3, pairs_p2, radius):
    mid = 0.5 * (x_n3[pairs_p2[:, 0]] + x_n3[pairs_p2[:, 1]])
    r = 0.5 * np.linalg.norm(x_n3[pairs_p2[:, 1]] - x_n3[pairs_p2[:, 0]], axis=1)
    d = np.linalg.norm(probes_m3[:, None, :] - mid[None, :, :], axis=2)
    return lens_volume(radius, r[None, :], d) / (SPHERE * r**3)


def test_bond_matrix_matches_brute_force(small_random):
    x, pairs = small_random.positions, small_random.springs.pairs_p2
    probes = np.random.default_rng(1).uniform(-0.5, 3.5, size=(40, 3))
    bonds = bond_matrix(probes, x, pairs, 0.8)
    dense = brute_force_bonds(probes, x, pairs, 0.8)
    assert bonds.shape == dense.shape and bonds.has_sorted_indices
    assert np.all(bonds.data > 0) and np.all(bonds.data <= 1 + 1e-15)
    assert bonds.nnz == np.count_nonzero(dense)
    assert np.abs(bonds.toarray() - dense).max() < 1e-15


def test_probe_holding_every_spring_gives_unit_bonds(small_random):
    bonds = bond_matrix([[1.5, 1.5, 1.5]], small_random.positions, small_random.springs.pairs_p2, 5.0)
    assert bonds.nnz == len(small_random.springs)
    assert np.abs(bonds.data - 1).max() < 1e-15


def test_bond_values_integrate_to_probe_volume():
    """sum over probe centres of B_p times the cell volume -> V_probe, for every spring.

    The integral of |probe(x) intersect sphere_p| over x is V_probe V_sphere.  On a grid of
    spacing h the sum differs only by aliasing at wave number 2 pi / h (tiny here).
    """
    x = np.array([[0.1, 0.2, -0.1], [0.5, 0.6, 0.2], [0.0, 0.0, 0.0], [0.05, 0.0, 0.4]])
    pairs = np.array([[0, 1], [2, 3]])
    radius, h = 0.9, 0.05
    axis = np.arange(-1.6, 1.9, h) + 0.013
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    total_p = np.asarray(bond_matrix(grid, x, pairs, radius).sum(axis=0)).ravel() * h**3
    assert np.allclose(total_p, SPHERE * radius**3, rtol=1e-5)


def test_bond_density_of_dense_network(paper_cube):
    """A probe at a random deep point holds V_probe times the bulk spring density on average."""
    lo, hi = paper_cube.bulk_region()
    radius = 1.0
    points = np.random.default_rng(2).uniform(lo + radius, hi - radius, size=(200, 3))
    bonds = bond_matrix(points, paper_cube.positions, paper_cube.springs.pairs_p2, radius)
    density = np.count_nonzero(paper_cube.bulk_springs()) / np.prod(hi - lo)
    held = np.asarray(bonds.sum(axis=1)).ravel()
    assert np.mean(held) == pytest.approx(SPHERE * radius**3 * density, rel=0.03)


@pytest.mark.parametrize("radius", [0.0, -1.0, np.nan, np.inf])
def test_bad_radius_is_rejected(small_random, radius):
    with pytest.raises(ValueError, match="radius"):
        bond_matrix([[1.0, 1.0, 1.0]], small_random.positions, small_random.springs.pairs_p2, radius)
    with pytest.raises(ValueError, match="radius"):
        node_probes(small_random, radius=radius)


def test_bad_shapes_are_rejected(small_random):
    x, pairs = small_random.positions, small_random.springs.pairs_p2
    with pytest.raises(ValueError, match="probes must have shape"):
        bond_matrix([1.0, 1.0, 1.0], x, pairs, 1.0)
    with pytest.raises(ValueError, match="positions must have shape"):
        bond_matrix([[1.0, 1.0, 1.0]], x[:, :2], pairs, 1.0)
    with pytest.raises(ValueError, match="pairs must have shape"):
        bond_matrix([[1.0, 1.0, 1.0]], x, pairs[:, :1], 1.0)
    with pytest.raises(ValueError, match="out of range"):
        bond_matrix([[1.0, 1.0, 1.0]], x[:10], pairs, 1.0)
    with pytest.raises(ValueError, match="probe 0 has a non-finite position"):
        bond_matrix([[np.nan, 1.0, 1.0]], x, pairs, 1.0)
    with pytest.raises(ValueError, match="same position"):
        bond_matrix([[1.0, 1.0, 1.0]], np.zeros((2, 3)), [[0, 1]], 1.0)
    probes = node_probes(small_random)
    with pytest.raises(ValueError, match="shape"):
        probes.strain(x[:-1])


# --- local strain ----------------------------------------------------------------

def test_strain_of_symmetric_stretch_is_exact(small_random):
    probes = node_probes(small_random)
    E = np.array([[0.01, 0.002, -0.003], [0.002, -0.004, 0.001], [-0.003, 0.001, 0.02]])
    x = small_random.positions @ (np.eye(3) + E).T + [0.3, -0.2, 0.1]
    voigt = E[[0, 1, 2, 1, 0, 0], [0, 1, 2, 2, 2, 1]]
    assert np.abs(probes.strain(x) - voigt).max() < 1e-12
    green = E + 0.5 * E @ E
    assert np.abs(probes.strain(x, "green") - green[[0, 1, 2, 1, 0, 0], [0, 1, 2, 2, 2, 1]]).max() < 1e-12


def test_strain_of_general_gradient(small_random):
    """F is recovered exactly; the small strain keeps the rotation to second order only."""
    probes = node_probes(small_random)
    H = np.random.default_rng(3).normal(scale=1e-3, size=(3, 3))
    x = small_random.positions @ (np.eye(3) + H).T
    assert np.abs(probes.deformation_gradient(x) - (np.eye(3) + H)).max() < 1e-12
    sym = 0.5 * (H + H.T)
    assert np.abs(probes.strain(x) - sym[[0, 1, 2, 1, 0, 0], [0, 1, 2, 2, 2, 1]]).max() < 1e-12
    theta = 0.05  # a rotation: the Green-Lagrange strain vanishes, the small strain is O(theta^2)
    Q = Rotation.from_rotvec([0.0, 0.0, theta]).as_matrix()
    x = small_random.positions @ Q.T
    assert np.abs(probes.strain(x, "green")).max() < 1e-12
    small = probes.strain(x)
    assert np.allclose(small[:, :2], np.cos(theta) - 1, rtol=0, atol=1e-12)
    assert np.abs(small[:, 2:]).max() < 1e-12


def test_strain_measure_is_checked(small_random):
    with pytest.raises(ValueError, match="measure"):
        node_probes(small_random).strain(small_random.positions, "log")


def test_probe_without_three_directions_is_rejected():
    chain = np.stack([np.arange(6) * 0.5, np.zeros(6), np.zeros(6)], axis=1)
    pairs = np.stack([np.arange(5), np.arange(1, 6)], axis=1)
    with pytest.raises(ValueError, match="probe 0 .* do not span three directions"):
        HardyProbes([[1.0, 0.0, 0.0]], chain, pairs, 1.0)
    with pytest.raises(ValueError, match="probe 1 .* 0 springs"):
        HardyProbes([[1.0, 0.0, 0.0], [9.0, 9.0, 9.0]], np.vstack([chain, [[1, 1, 0], [1, 0, 1]]]),
                    np.vstack([pairs, [[2, 6], [2, 7]]]), 1.0)


# --- Hardy stress ----------------------------------------------------------------

SPACING = 0.5


@pytest.fixture(scope="module")
def big_lattice():
    """12^3 simple cubic lattice: the central 4^3 nodes see only full-degree nodes' springs."""
    return cubic_lattice_network((12, 12, 12), spacing=SPACING)


def lattice_springs(network, material, rule):
    """Eq. 15 over exactly 3^3 periods of the lattice: the bulk has the material's K.

    A half-open cube of whole periods holds exactly 9 spring midpoints per period,
    the infinite-lattice density (density='body' or 'bulk' miscounts the surface).
    """
    pairs = network.springs.pairs_p2
    mid = 0.5 * (network.positions[pairs[:, 0]] + network.positions[pairs[:, 1]])
    lo, size = 2.0, 3 * SPACING
    select = np.all((mid >= lo) & (mid < lo + size), axis=1)
    return network.springs.with_stiffness(material, rule, size**3, select)


def expanded_lattice(network, material, rule, strain):
    atoms = network.atoms
    atoms.calc = MSMCalculator(lattice_springs(network, material, rule), material=material)
    expand(atoms, strain)
    return atoms


def deep_nodes(network):
    return np.all((network.positions > 2.2) & (network.positions < 3.8), axis=1)


@pytest.mark.parametrize("nu", [0.25, 0.1, 0.4])
@pytest.mark.parametrize("rule", ["k", "kL"])
def test_hardy_stress_of_uniform_expansion(big_lattice, nu, rule):
    """sigma = 3 K eps / (1 + eps)^2 at deep probes (scenes.uniform_expansion_theory).

    At single nodes the lattice sum of the bond function aliases at the reciprocal
    vectors 2 pi / a: about 1e-3 relative for R = 1.5 <L> (tolerance 5e-3).  Probes
    averaged over an 8^3 sub-grid of one period cancel the aliasing below 8 * 2 pi / a,
    which leaves ~1e-6.  Cubic symmetry makes the node values exactly isotropic.
    """
    material, strain = Material(K=100.0, nu=nu), 0.02
    atoms = expanded_lattice(big_lattice, material, rule, strain)
    theory = uniform_expansion_theory(material, strain)
    x = big_lattice.positions
    stress = HardyProbes(x[deep_nodes(big_lattice)], x, big_lattice.springs.pairs_p2).stress(atoms)
    assert np.abs(stress[:, :3] / theory - 1).max() < 5e-3
    assert np.abs(stress[:, :3] - stress[:, :1]).max() < 1e-12 * theory
    assert np.abs(stress[:, 3:]).max() < 1e-12 * theory
    sub = (np.arange(8) + 0.5) / 8 * SPACING
    cell = 2.75 + np.stack(np.meshgrid(sub, sub, sub, indexing="ij"), axis=-1).reshape(-1, 3)
    mean = HardyProbes(cell, x, big_lattice.springs.pairs_p2).stress(atoms).mean(axis=0)
    assert np.abs(mean[:3] / theory - 1).max() < 1e-5
    assert np.abs(mean[3:]).max() < 1e-12 * theory


def test_hardy_stress_agrees_with_node_virial_share(big_lattice):
    """Deep in the lattice the per-node virial share over the node's cell is the same stress."""
    material, strain = Material(K=100.0, nu=0.3), 0.01
    atoms = expanded_lattice(big_lattice, material, "kL", strain)
    deep = deep_nodes(big_lattice)
    share = atoms.get_stresses()[deep] * atoms.get_volume() / (SPACING * (1 + strain)) ** 3
    hardy = hardy_stresses(atoms)[deep]
    assert np.abs(share - uniform_expansion_theory(material, strain) * np.array([1, 1, 1, 0, 0, 0])).max() < 1e-10
    assert np.abs(hardy / share[:, :1] - np.array([1, 1, 1, 0, 0, 0])).max() < 5e-3


def test_eulerian_and_lagrangian_probes_agree_for_uniform_scaling(big_lattice):
    """hardy_stresses (bonds in the present geometry) equals reference probes scaled along."""
    material, strain = Material(K=100.0, nu=0.3), 0.01
    atoms = expanded_lattice(big_lattice, material, "k", strain)
    probes = node_probes(big_lattice)
    present = hardy_stresses(atoms, radius=probes.radius * (1 + strain))
    assert np.abs(present - probes.stress(atoms)).max() < 1e-11 * np.abs(present).max()
    assert probes.radius == default_radius(big_lattice.springs.rest_length_p)


def test_probe_holding_everything_gives_the_total_virial(small_random):
    """B = 1 for all springs: the Hardy stress is the whole virial over J V_probe."""
    springs = small_random.springs.replace(stiffness=4.0)
    atoms = small_random.atoms
    atoms.calc = MSMCalculator(springs, D=0.3)
    atoms.positions = jiggle(atoms.positions * 1.01, 0.02)
    probes = HardyProbes([[1.5, 1.5, 1.5]], small_random.positions, springs.pairs_p2, 6.0)
    J = np.linalg.det(probes.deformation_gradient(atoms.positions))[0]
    total = atoms.get_stress() * atoms.get_volume()
    assert np.allclose(probes.stress(atoms)[0] * J * probes.volume, total, rtol=1e-12, atol=1e-12 * np.abs(total).max())


def test_stress_needs_the_matching_msm_calculator(small_random):
    probes = node_probes(small_random, inner_only=True)
    assert len(probes) == np.count_nonzero(small_random.inner)
    atoms = small_random.atoms
    atoms.calc = EMT()
    with pytest.raises(ValueError, match="MSMCalculator"):
        probes.stress(atoms)
    with pytest.raises(ValueError, match="MSMCalculator"):
        hardy_stresses(atoms)
    other = small_random.springs
    keep = np.arange(len(other)) != 3
    atoms.calc = MSMCalculator(type(other)(other.pairs_p2[keep], 1.0, other.rest_length_p[keep], other.n_nodes), D=0.0)
    with pytest.raises(ValueError, match="not the springs"):
        probes.stress(atoms)


# --- von Mises -------------------------------------------------------------------

def test_von_mises():
    assert von_mises([2.0, 2.0, 2.0, 0.0, 0.0, 0.0]) == pytest.approx(0.0, abs=1e-15)
    assert von_mises([-3.0, 0, 0, 0, 0, 0]) == pytest.approx(3.0)
    assert von_mises([0, 0, 0, 0, 0, 1.5]) == pytest.approx(np.sqrt(3) * 1.5)
    rng = np.random.default_rng(5)
    s = rng.normal(size=(3, 3))
    s = s + s.T
    Q = Rotation.random(random_state=6).as_matrix()
    index = ([0, 1, 2, 1, 0, 0], [0, 1, 2, 2, 2, 1])
    assert von_mises(s[index]) == pytest.approx(von_mises((Q @ s @ Q.T)[index]), rel=1e-12)
    assert von_mises(np.zeros((4, 2, 6))).shape == (4, 2)
    with pytest.raises(ValueError, match="Voigt"):
        von_mises(np.zeros((3, 3)))
