"""Hard cases for the static solver (issue 5, items 1-3): near the unstable limits of nu,
at low connectivity and under large deformation MSMNewton either converges to its
tolerance, with finite results, or raises ConvergenceError saying why.  Never NaN,
never a silent result with a large residual.  The measured ranges: docs/stability.md."""
import numpy as np
import pytest
from conftest import scaled, strained

from ase_msm import Material, MSMCalculator, Network, SpringCollapseError, SpringTable, random_network
from ase_msm.scenes import uniaxial_atoms
from ase_msm.static.guards import condition_estimate, zero_modes
from ase_msm.static.newton import ConvergenceError, MSMNewton

RTOL = 1e-9


@pytest.fixture(scope="module")
def cube4():
    return random_network(box=(4.0, 4.0, 4.0), seed=1)


def free_force(atoms):
    fixed = np.zeros(len(atoms), bool)
    for constraint in atoms.constraints:
        fixed[constraint.index] = True
    return np.abs(atoms.get_forces()[~fixed]).max()


def newton(atoms, steps=60):
    """MSMNewton to RTOL of the starting force: True, False (out of steps) or the error.

    Whatever the outcome, the atoms are left finite, and a reported success is a real one."""
    f0 = free_force(atoms)
    try:
        converged = bool(MSMNewton(atoms, logfile=None).run(fmax=RTOL * f0, steps=steps))
    except ConvergenceError as error:
        assert str(error)
        converged = error
    assert np.isfinite(atoms.positions).all() and np.isfinite(atoms.get_forces()).all()
    if converged is True:
        assert free_force(atoms) <= RTOL * f0
    return converged


def scene(network, nu, name):
    material = Material.from_E_nu(100.0, nu)
    springs = network.with_stiffness(material, "k")
    if name == "compress":
        return uniaxial_atoms(network, springs, material, -0.1)
    return strained(network, springs, material, 0.01)


@pytest.mark.parametrize("nu", [0.49, 0.499, 0.4999, -0.99, -0.999])
@pytest.mark.parametrize("name", ["compress", "expand"])
def test_near_the_unstable_limits(cube4, nu, name):
    """Figure 3 (x compressed 10 %, x-borders frozen) and the 1 % expansion at E = 100
    converge to 1e-9 of the starting force, with newton's checks.  The 10 % compression
    towards nu = 0.5 starts where the Jacobian is indefinite (the compressed springs'
    geometric softening beats the vanishing direct stiffness): MSMNewton's
    pseudo-transient steps get there (about 250 steps at nu = 0.4999; docs/stability.md)."""
    assert newton(scene(cube4, nu, name), steps=1000) is True


@pytest.mark.parametrize("name", ["compress", "expand"])
def test_limit_nu_to_minus_one_is_approached_smoothly(cube4, name):
    """D -> -0.5 at fixed E: the relaxed positions converge linearly in 1 + 2D (each
    decade of 1 + nu shrinks their change about tenfold), despite forces growing like 1/(1 + nu)."""
    positions = []
    for nu in (-0.9, -0.99, -0.999):
        atoms = scene(cube4, nu, name)
        assert newton(atoms) is True
        positions.append(atoms.positions.copy())
    first, second = (np.abs(b - a).max() for a, b in zip(positions, positions[1:]))
    assert second < 0.2 * first


def test_limit_nu_to_half_is_approached_smoothly(cube4):
    """D -> 1 at fixed E, 1 % expansion: the relaxed bulk stress over 3 K eps settles as nu -> 0.5."""
    lo, hi = cube4.bulk_region()
    volume = np.prod(hi - lo) * 1.01**3
    ratio = []
    for nu in (0.49, 0.499, 0.4999):
        atoms = scene(cube4, nu, "expand")
        assert newton(atoms) is True
        material = atoms.calc.material
        ratio.append(np.mean(atoms.calc.region_stress(atoms, cube4.bulk_springs(), volume)[:3]) / (0.03 * material.K))
    assert abs(ratio[2] - ratio[1]) < 0.5 * abs(ratio[1] - ratio[0])


# --- low connectivity --------------------------------------------------------------------

def thinned(network, keep_p):
    springs = network.springs
    table = SpringTable(springs.pairs_p2[keep_p], 1.0, springs.rest_length_p[keep_p], n_nodes=springs.n_nodes)
    return Network(network.positions, table, network.box, network.cutoff)


@pytest.mark.parametrize("degree", [0, 1, 2])
def test_weakly_held_node_is_reported(cube4, degree):
    """A free node held by 0, 1 or 2 springs is floppy: ConvergenceError names it."""
    n = int(np.flatnonzero(cube4.inner)[5])
    pairs = cube4.springs.pairs_p2
    mine = np.flatnonzero((pairs == n).any(axis=1))
    keep = np.ones(len(pairs), bool)
    keep[mine[degree:]] = False
    network = thinned(cube4, keep)
    material = Material(K=100.0, nu=0.3)
    atoms = strained(network, network.with_stiffness(material, "k"), material, 0.01)
    x0 = atoms.positions.copy()
    with pytest.raises(ConvergenceError, match=rf"floppy: node {n} .* {degree} spring"):
        MSMNewton(atoms, logfile=None).run(fmax=1e-9, steps=20)
    assert np.array_equal(atoms.positions, x0)  # nothing moved, nothing lost


@pytest.mark.parametrize("cutoff", [0.65, 0.62])
def test_near_isostatic_network_converges(cutoff):
    """<S> about 7 and 6.4 (isostatic: 6): the 1 % expansion still converges (tension
    stiffens the near-floppy modes); the condition grows, the residual does not."""
    network = random_network(box=(4.0, 4.0, 4.0), cutoff=cutoff, seed=1)
    assert 6.0 < network.springs_per_inner_node < 7.5
    for nu in (0.25, 0.4):
        material = Material(K=100.0, nu=nu)
        assert newton(strained(network, network.with_stiffness(material, "k"), material, 0.01)) is True


@pytest.fixture(scope="module")
def pruned(cube4):
    """cube4 with random springs removed while every node keeps >= 3: <S> < 6, isostatic
    counting says collectively floppy although no node is loose on its own."""
    rng = np.random.default_rng(0)
    degree = cube4.springs.degree_n.copy()
    keep = np.ones(len(cube4.springs), bool)
    for p in rng.permutation(len(keep)):
        a, b = cube4.springs.pairs_p2[p]
        if degree[a] > 3 and degree[b] > 3 and 2 * keep.sum() > 4.5 * len(cube4):
            keep[p] = False
            degree[[a, b]] -= 1
    network = thinned(cube4, keep)
    assert network.springs_per_inner_node < 6 and network.springs.degree_n.min() >= 3
    return network


def test_zero_modes_are_counted(small_random, pruned):
    """Rigid modes only where nothing is fixed (6); none in a well-connected body with
    fixed borders; collective floppy modes in the pruned body at rest, which a 1 %
    expansion lifts (tension stiffens them); the condition estimate shows the same."""
    for D in (0.0, 0.4):
        atoms = small_random.atoms
        atoms.calc = MSMCalculator(small_random.springs, D=D)
        assert zero_modes(atoms) == 0 and condition_estimate(atoms) < 1e3
        atoms.set_constraint()
        assert zero_modes(atoms) == 6 and condition_estimate(atoms) > 1e12
    material = Material(K=100.0, nu=0.25)
    springs = pruned.with_stiffness(material, "k")
    rest = strained(pruned, springs, material, 0.0)
    assert zero_modes(rest) > 0 and condition_estimate(rest) > 1e12
    assert zero_modes(strained(pruned, springs, material, 0.01)) == 0


def test_collective_floppy_modes_are_not_solved_into_garbage(pruned):
    """At rest nothing moves; strained, Newton converges or stops or raises, and what it
    leaves is finite and no worse than the start."""
    material = Material(K=100.0, nu=0.25)
    springs = pruned.with_stiffness(material, "k")
    rest = strained(pruned, springs, material, 0.0)
    assert MSMNewton(rest, logfile=None).run(fmax=1e-12, steps=5)
    assert np.array_equal(rest.positions, pruned.positions)
    for strain in (0.01, -0.01):
        atoms = strained(pruned, springs, material, strain)
        f0 = free_force(atoms)
        newton(atoms, steps=30)
        assert free_force(atoms) <= f0


# --- large deformation -------------------------------------------------------------------

@pytest.mark.parametrize("strain", [-0.3, -0.2, 0.2, 0.3])
@pytest.mark.parametrize("nu", [0.25, -0.5])
def test_large_uniaxial_strain(cube4, strain, nu):
    """Figure 3's set-up at +-20 and 30 %: MSMNewton converges from the affine start; no
    spring collapses (at -30 % a few springs invert: see docs/stability.md)."""
    material = Material(K=100.0, nu=nu)
    springs = cube4.with_stiffness(material, "k")
    atoms = uniaxial_atoms(cube4, springs, material, strain)
    assert newton(atoms, steps=1000) is True
    L_p = atoms.calc.spring_tensions(atoms)[1]
    assert np.min(L_p / springs.rest_length_p) > 0.3


def test_spring_driven_to_collapse_is_refused(cube4):
    """A frozen node placed on its free neighbour: the first force evaluation raises
    SpringCollapseError naming the spring, and the solver moves nothing."""
    material = Material(K=100.0, nu=0.3)
    springs = cube4.with_stiffness(material, "k")
    atoms = strained(cube4, springs, material, 0.01)
    fixed = np.zeros(len(atoms), bool)
    fixed[atoms.constraints[0].index] = True
    pairs = springs.pairs_p2
    p = int(np.flatnonzero(fixed[pairs[:, 0]] != fixed[pairs[:, 1]])[0])
    a, b = pairs[p] if fixed[pairs[p, 0]] else pairs[p, ::-1]
    atoms.positions[a] = atoms.positions[b] + 1e-9
    x0 = atoms.positions.copy()
    with pytest.raises(SpringCollapseError, match="below min_length_ratio"):
        MSMNewton(atoms, logfile=None).run(fmax=1e-6, steps=10)
    assert np.array_equal(atoms.positions, x0)


# --- scale of numbers --------------------------------------------------------------------

def test_relaxed_state_is_scale_free(cube4):
    """K from 1e-6 to 1e6 and every length times 1e-3 or 1e3: the relaxed positions, in
    units of the length scale, agree with the K = 1, s = 1 run to 1e-8 of a spring length."""
    def relaxed(K, s):
        network = scaled(cube4, s)
        material = Material(K=K, nu=0.3)
        atoms = strained(network, network.with_stiffness(material, "k"), material, 0.01)
        assert newton(atoms) is True
        return atoms.positions / s
    reference = relaxed(1.0, 1.0)
    for K, s in ((1e-6, 1.0), (1e6, 1.0), (1.0, 1e-3), (1.0, 1e3)):
        assert np.abs(relaxed(K, s) - reference).max() < 1e-8


def test_huge_coordinates_have_a_force_floor(cube4):
    """Translated by 1e6 Angstrom the positions carry ~1e-10 Angstrom of rounding, so the
    forces cannot go below ~1e-8 max|f0|: a tolerance above that floor converges; one below
    it raises ConvergenceError naming the rounding floor, with the forces left at the floor."""
    material = Material(K=100.0, nu=0.3)
    springs = cube4.with_stiffness(material, "k")
    for rtol, converges in ((1e-6, True), (1e-11, False)):
        atoms = strained(cube4, springs, material, 0.01)
        atoms.positions += 1e6
        f0 = free_force(atoms)
        if converges:
            assert MSMNewton(atoms, logfile=None).run(fmax=rtol * f0, steps=30)
        else:
            with pytest.raises(ConvergenceError, match="rounding floor"):
                MSMNewton(atoms, logfile=None).run(fmax=rtol * f0, steps=30)
        assert free_force(atoms) <= 1e-6 * f0


# --- an optimizer asked for what the calculator cannot give -------------------------------

def test_newton_needs_an_msm_calculator(cube4):
    from ase.calculators.emt import EMT
    from ase.constraints import FixBondLength

    atoms = cube4.atoms
    with pytest.raises(ValueError, match="MSMCalculator"):
        MSMNewton(atoms, logfile=None)
    atoms.calc = EMT()
    with pytest.raises(ValueError, match="MSMCalculator"):
        MSMNewton(atoms, logfile=None)
    material = Material(K=100.0, nu=0.3)
    atoms = strained(cube4, cube4.with_stiffness(material, "k"), material, 0.01)
    atoms.set_constraint(FixBondLength(0, 1))
    with pytest.raises(ValueError, match="FixBondLength"):
        MSMNewton(atoms, logfile=None).run(fmax=1e-6, steps=2)
    short = cube4.atoms[:10]
    short.calc = MSMCalculator(cube4.springs, D=0.0)
    with pytest.raises(ValueError, match="atoms has 10 nodes but the spring table is for"):
        MSMNewton(short, logfile=None).run(fmax=1e-6, steps=2)
