"""Scale: the RSA-time stopping rule, the cell-list pair search, multigrid Newton, chunked Hardy."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from ase_msm import Material, MSMCalculator, random_network
from ase_msm.analysis.hardy import bond_matrix, default_radius
from ase_msm.kernel.jacobian import Linearisation
from ase_msm.model.network import random_points
from ase_msm.model.pairs import pairs_within
from ase_msm.model.rsa import PAPER_ATTEMPTS
from ase_msm.scenes import expand
from ase_msm.static.multigrid import free_block, rigid_modes
from ase_msm.static.newton import MSMNewton, allowed_projectors


def _bulk_density(box, seed, **rule):
    """Nodes per unit volume in the box shrunk by 1 on every side (the walls' denser layer cut off)."""
    x = random_points(box, 0.46, seed=seed, **rule)
    inside = np.all((x >= 1.0) & (x <= np.asarray(box) - 1.0), axis=1)
    return inside.sum() / np.prod(np.asarray(box) - 2.0)


def test_rsa_time_gives_the_same_density_in_any_box():
    """attempts=: the bulk density of 5^3 boxes and of 5 x 5 x 40 boxes agree within their noise."""
    small = [_bulk_density((5.0, 5.0, 5.0), s, attempts=PAPER_ATTEMPTS) for s in range(16)]
    long = [_bulk_density((5.0, 5.0, 40.0), s, attempts=PAPER_ATTEMPTS) for s in range(2)]
    noise = np.std(small) / np.sqrt(len(small)) + np.std(small) / np.sqrt(len(long) * 38 / 3)  # same noise per volume
    assert abs(np.mean(small) - np.mean(long)) < 3 * noise
    assert 6.2 < np.mean(long) < 6.7  # the paper cube's bulk: 6.4 nodes per unit volume


def test_rsa_time_contract():
    x = random_points((3.0, 4.0, 5.0), 0.46, seed=3, attempts=20.0)
    assert cKDTree(x).query(x, k=2)[0][:, 1].min() >= 0.46
    assert np.all((x >= 0) & (x < [3.0, 4.0, 5.0]))
    assert np.array_equal(x, random_points((3.0, 4.0, 5.0), 0.46, seed=3, attempts=20.0))
    assert len(x) < len(random_points((3.0, 4.0, 5.0), 0.46, seed=3, attempts=80.0))
    with pytest.raises(ValueError, match="attempts=-1"):
        random_points((3.0, 3.0, 3.0), 0.46, attempts=-1)


def test_paper_attempts_match_the_paper_cube():
    """The default rule's cube statistics at RSA time PAPER_ATTEMPTS (node count within 2 %, springs per node)."""
    old, new = random_network(seed=2), random_network(seed=2, attempts=PAPER_ATTEMPTS)
    assert abs(len(new) / len(old) - 1) < 0.02
    assert abs(new.springs_per_inner_node - old.springs_per_inner_node) < 0.3


def test_pairs_within_is_every_close_pair(small_random):
    x = small_random.positions * [1.0, 2.0, 0.5] - 3.0  # not a cube, not at the origin
    pairs, d = pairs_within(x, 0.885)
    assert {tuple(p) for p in pairs} == cKDTree(x).query_pairs(0.885)
    assert np.array_equal(pairs, pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]) and np.all(pairs[:, 0] < pairs[:, 1])
    assert np.allclose(d, np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1), rtol=0, atol=1e-15)


def _scene(nu, box=5.0):
    net = random_network(box=(box,) * 3, seed=4, attempts=PAPER_ATTEMPTS)
    material = Material(K=100.0, nu=nu)
    atoms = net.atoms
    atoms.calc = MSMCalculator(net.with_stiffness(material, "k"), material=material)
    expand(atoms, 0.01)
    return atoms


@pytest.mark.parametrize("nu", [0.25, 0.3])
def test_multigrid_newton_reaches_the_block_jacobi_solution(nu):
    solutions, iterations = {}, {}
    for preconditioner in ("jacobi", "amg"):
        atoms = _scene(nu)
        optimizer = MSMNewton(atoms, logfile=None, preconditioner=preconditioner)
        assert optimizer.run(fmax=1e-9)
        solutions[preconditioner], iterations[preconditioner] = atoms.positions, optimizer.linear_iterations
    assert np.abs(solutions["amg"] - solutions["jacobi"]).max() < 1e-10
    assert iterations["amg"] < iterations["jacobi"] / 2


def test_free_block_is_the_symmetric_projected_jacobian():
    """D = 0: exactly P (H + s I) P + I - P on the free nodes (with a plane constraint in the mix)."""
    from ase.constraints import FixedPlane
    atoms = _scene(0.25, box=4.0)
    inner = [c.index for c in atoms.constraints]
    free0 = np.setdiff1d(np.arange(len(atoms)), inner[0])
    atoms.set_constraint(atoms.constraints + [FixedPlane(free0[:15], (1.0, 1.0, 0.0))])
    S_p, L_p = atoms.calc.spring_tensions(atoms)
    P_n33 = allowed_projectors(atoms)
    free = np.flatnonzero(np.einsum("nii->n", P_n33) > 0.5)
    lin = Linearisation(atoms.positions, atoms.calc.arrays, S_p, L_p)
    dof = (3 * free[:, None] + np.arange(3)).ravel()
    P = np.zeros((dof.size, dof.size))
    for i, n in enumerate(free):
        P[3 * i:3 * i + 3, 3 * i:3 * i + 3] = P_n33[n]
    H = lin.hessian().toarray()[np.ix_(dof, dof)]
    shift = 2.5
    expected = P @ (H + shift * np.eye(dof.size)) @ P + np.eye(dof.size) - P
    assert np.allclose(free_block(lin, free, P_n33[free], shift).toarray(), expected, rtol=0, atol=1e-12)
    # the rigid-body modes are null vectors of the unstressed body's H (all nodes free)
    everything = np.arange(len(atoms))
    unstressed = Linearisation(atoms.positions, atoms.calc.arrays, np.zeros_like(S_p), L_p)
    identity = np.tile(np.eye(3), (len(atoms), 1, 1))
    A = free_block(unstressed, everything, identity, 0.0)
    modes = rigid_modes(atoms.positions, identity)
    assert np.abs(A @ modes).max() < 1e-12 * abs(A).max() * np.abs(modes).max()
    assert np.linalg.matrix_rank(modes) == 6


def test_bad_preconditioner_is_named():
    with pytest.raises(ValueError, match="preconditioner='ilu'"):
        MSMNewton(_scene(0.25, box=4.0), logfile=None, preconditioner="ilu")


def test_chunked_bond_matrix_is_bitwise_the_whole(small_random):
    x, pairs = small_random.positions, small_random.springs.pairs_p2
    radius = default_radius(small_random.springs.rest_length_p)
    whole = bond_matrix(x, x, pairs, radius, chunk=10**9)
    for chunk in (1, 7, 64):
        part = bond_matrix(x, x, pairs, radius, chunk=chunk)
        assert np.array_equal(part.indptr, whole.indptr) and np.array_equal(part.indices, whole.indices)
        assert np.array_equal(part.data, whole.data)
    # against a dense brute-force evaluation of the lens fractions
    from ase_msm.analysis.hardy import lens_volume
    mid = 0.5 * (x[pairs[:, 0]] + x[pairs[:, 1]])
    half = 0.5 * small_random.springs.rest_length_p
    d = np.linalg.norm(x[:, None, :] - mid[None, :, :], axis=2)
    dense = lens_volume(radius, half[None, :], d) / (4 / 3 * np.pi * half**3)
    assert np.allclose(whole.toarray(), dense, rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="chunk=0"):
        bond_matrix(x, x, pairs, radius, chunk=0)


def test_springs_between_fixed_nodes_do_not_touch_the_free_block():
    """MSMNewton keeps every spring when most touch a free node: H v on the free nodes is the same."""
    for nu in (0.25, 0.3):
        atoms = _scene(nu, box=4.0)
        arrays = atoms.calc.arrays
        S_p, L_p = atoms.calc.spring_tensions(atoms)
        free = np.flatnonzero(np.einsum("nii->n", allowed_projectors(atoms)) > 0.5)
        touches = np.isin(arrays.a_p, free) | np.isin(arrays.b_p, free)
        assert not touches.all()
        v = np.zeros((len(atoms), 3))
        v[free] = np.random.default_rng(1).normal(size=(len(free), 3))
        kept = Linearisation(atoms.positions, arrays, S_p, L_p, touches).matvec(v)[free]
        every = Linearisation(atoms.positions, arrays, S_p, L_p).matvec(v)[free]
        assert np.allclose(every, kept, rtol=0, atol=1e-12 * np.abs(kept).max())
