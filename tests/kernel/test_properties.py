"""Property-based checks of the two-pass kernel (Section 3) on random small networks.

Each example is a handful of nodes in [-1, 1]^3 joined by a random subset of the
possible springs (isolated nodes included), with random stiffness, rest lengths within
+-30 % of the current lengths, and D anywhere in (-0.5, 1).
"""
from itertools import combinations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation

from ase_msm import SpringTable
from ase_msm.kernel.forces import SpringArrays, compiled_kernel, energy, reference_kernel

SETTINGS = settings(max_examples=60, deadline=None)
D_ANY = st.floats(-0.499, 0.999)


@st.composite
def networks(draw, max_nodes=9):
    """(positions x_n3, SpringTable) with every spring longer than 0.05."""
    n = draw(st.integers(2, max_nodes))
    x_n3 = draw(hnp.arrays(np.float64, (n, 3), elements=st.floats(-1.0, 1.0)))
    candidates = np.array(list(combinations(range(n), 2)))
    keep = draw(hnp.arrays(bool, len(candidates)))
    assume(keep.any())
    pairs = candidates[keep]
    length_p = np.linalg.norm(x_n3[pairs[:, 1]] - x_n3[pairs[:, 0]], axis=1)
    assume(length_p.min() > 0.05)
    P = len(pairs)
    k_p = draw(hnp.arrays(np.float64, P, elements=st.floats(0.01, 100.0)))
    strain_p = draw(hnp.arrays(np.float64, P, elements=st.floats(-0.3, 0.3)))
    return x_n3, SpringTable(pairs, k_p, length_p / (1.0 + strain_p), n_nodes=n)


def force_scale(springs):
    """An upper bound on any node force: every spring at 30 % strain, times the degree."""
    return float(np.max(springs.stiffness_p * springs.rest_length_p) * max(springs.degree_n.max(), 1))


@SETTINGS
@given(networks(), D_ANY)
def test_zero_net_force_and_torque(net, D):
    x_n3, springs = net
    f_n3 = compiled_kernel(x_n3, SpringArrays(springs, D))[0]
    tol = 1e-13 * force_scale(springs) * len(x_n3)
    assert np.abs(f_n3.sum(axis=0)).max() <= tol
    assert np.abs(np.cross(x_n3, f_n3).sum(axis=0)).max() <= 2 * tol


@SETTINGS
@given(networks(), D_ANY, hnp.arrays(np.float64, 3, elements=st.floats(-10.0, 10.0)),
       hnp.arrays(np.float64, 3, elements=st.floats(-np.pi, np.pi)))
def test_translation_and_rotation_invariance(net, D, shift_c, rotvec_c):
    """f(R x + t) = R f(x): forces are a function of the spring vectors only."""
    x_n3, springs = net
    arrays = SpringArrays(springs, D)
    R = Rotation.from_rotvec(rotvec_c).as_matrix()
    f_n3 = compiled_kernel(x_n3, arrays)[0]
    moved_n3 = compiled_kernel(x_n3 @ R.T + shift_c, arrays)[0]
    # storing R x + t rounds each coordinate by ~ulp(11); the force moves by k times that
    assert np.abs(moved_n3 - f_n3 @ R.T).max() <= 1e-12 * force_scale(springs) / springs.rest_length_p.min()


def directional_derivative(x_n3, arrays, v_n3, h):
    e = [energy(arrays, *compiled_kernel(x_n3 + s * h * v_n3, arrays)[2:4]) for s in (1.0, -1.0)]
    return (e[0] - e[1]) / (2.0 * h)


def check_gradient(x_n3, arrays, seed, h=1e-6):
    """-f = grad E along a random direction v, by central differences; their truncation
    error is ~ h^2 |d^3E/ds^3| ~ h^2 k |v|^3 / L (the spring lengths are nonlinear in x)."""
    v_n3 = np.random.default_rng(seed).normal(size=x_n3.shape)
    f_n3 = compiled_kernel(x_n3, arrays)[0]
    slope = directional_derivative(x_n3, arrays, v_n3, h)
    v = np.linalg.norm(v_n3)
    truncation = 10 * h**2 * arrays.k_p.max() * v**3 / arrays.L0_p.min()
    assert abs(slope + np.sum(f_n3 * v_n3)) <= 1e-6 * np.linalg.norm(f_n3) * v + truncation


@SETTINGS
@given(networks(), st.integers(0, 2**32 - 1))
def test_d0_forces_are_the_energy_gradient(net, seed):
    x_n3, springs = net
    check_gradient(x_n3, SpringArrays(springs, 0.0), seed)


@SETTINGS
@given(networks(), D_ANY, st.integers(0, 2**32 - 1))
def test_uniform_kl2_forces_are_the_energy_gradient(net, D, seed):
    """k L0^2 the same for every spring: conservative for every D (forces module docstring)."""
    x_n3, springs = net
    springs = springs.replace(stiffness=1.0 / springs.rest_length_p**2)
    check_gradient(x_n3, SpringArrays(springs, D), seed)


@SETTINGS
@given(networks(), D_ANY)
def test_compiled_matches_reference(net, D):
    x_n3, springs = net
    arrays = SpringArrays(springs, D)
    ratio_p = np.linalg.norm(x_n3[springs.pairs_p2[:, 1]] - x_n3[springs.pairs_p2[:, 0]], axis=1) / springs.rest_length_p
    assume(np.abs(ratio_p - 0.9).min() > 1e-9)  # no spring exactly at the collapse threshold
    fast, ref = compiled_kernel(x_n3, arrays, 0.9), reference_kernel(x_n3, arrays, 0.9)
    scale = float(np.max(arrays.k_p * arrays.L0_p)) * 1e-3  # below it, forces are round-off of cancelling springs
    for a, b in zip(fast[:4], ref[:4]):
        assert np.abs(a - b).max() <= 1e-12 * max(np.abs(b).max(), scale)
    assert fast[4] == ref[4]


@SETTINGS
@given(networks(), D_ANY)
def test_energy_is_bounded_by_the_direct_energy(net, D):
    """With W = sum 0.5 k dL^2 (Cauchy-Schwarz on J_n, any k):
    (1 - |D| + min(D, 0)) W <= E <= (1 - |D| + max(D, 0)) W.
    The lower margin min(1 - D, 1 + 2D) vanishes exactly at the unstable limits D -> 1, -0.5."""
    x_n3, springs = net
    arrays = SpringArrays(springs, D)
    _, _, L_p, J_n, _ = compiled_kernel(x_n3, arrays)
    W = 0.5 * np.sum(springs.stiffness_p * (L_p - springs.rest_length_p) ** 2)
    E = energy(arrays, L_p, J_n)
    slack = 1e-12 * W
    assert (1 - abs(D) + min(D, 0.0)) * W - slack <= E <= (1 - abs(D) + max(D, 0.0)) * W + slack
