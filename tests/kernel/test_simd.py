"""The blocked (SIMD) backend's contract: the numpy reference's numbers, free and periodic,
any D, every output, compiled once, and chunk colours that never let two threads write a node."""
import itertools

import numpy as np
import pytest
from conftest import jiggle

from ase_msm import Material, MSMCalculator, random_network
from ase_msm.kernel import simd
from ase_msm.kernel.forces import KernelPass, SpringArrays

TOL = 1e-13  # relative to the largest magnitude of each output


def close(a, b, name):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.abs(a - b).max() <= TOL * max(np.abs(b).max(), 1e-300), name


def agree(x, arrays, cell=None, springs=True, collapse=0.5):
    fast = KernelPass(x, arrays.with_backend("simd"), collapse, cell=cell, springs=springs)
    ref = KernelPass(x, arrays.with_backend("reference"), collapse, cell=cell)
    for name in ("forces", "J_n", "virial"):
        close(getattr(fast, name), getattr(ref, name), name)
    assert fast.energy == pytest.approx(ref.energy, rel=TOL, abs=0.0)
    if springs:
        assert fast.has_springs
    close(fast.S_p, ref.S_p, "S_p")  # springs=False: read later, by one more pass
    close(fast.L_p, ref.L_p, "L_p")
    assert (fast.n_collapsed, fast.n_bad) == (ref.n_collapsed, ref.n_bad) == (0, 0)
    return fast


@pytest.mark.parametrize("D", [0.0, 0.3, -0.375, 0.9])
@pytest.mark.parametrize("springs", [True, False])
def test_simd_matches_reference(paper_cube, D, springs):
    table = paper_cube.with_stiffness(Material(K=100.0, nu=0.25), "kL")
    agree(jiggle(paper_cube.positions * 1.01, 0.02), SpringArrays(table, D), springs=springs)


@pytest.mark.parametrize("D", [0.0, 0.3])
def test_simd_periodic_matches_reference(D):
    network = random_network(box=(4.0, 4.0, 4.0), seed=3, pbc=True)
    arrays = SpringArrays(network.springs.replace(stiffness=2.0), D)
    x = jiggle(network.positions * 1.01, 0.02)
    fast = agree(x, arrays, cell=np.diag(network.box * 1.01))
    assert np.abs(fast.virial).max() > 0


def test_simd_node_virials_and_calculator(small_random):
    """Per-node virials (delegated to the compiled loops) and the calculator's results with backend="simd"."""
    x = jiggle(small_random.positions * 1.01, 0.02)
    arrays = SpringArrays(small_random.springs, 0.3)
    fast = KernelPass(x, arrays.with_backend("simd"), node_virials=True)
    ref = KernelPass(x, arrays.with_backend("reference"), node_virials=True)
    close(fast.node_virials, ref.node_virials, "node_virials")
    results = []
    for backend in ("simd", "reference"):
        atoms = small_random.atoms
        atoms.positions = x
        atoms.calc = MSMCalculator(small_random.springs, D=0.3)
        atoms.calc.backend = backend
        results.append((atoms.get_forces(), atoms.get_stress(), atoms.get_potential_energy()))
        assert atoms.calc.arrays.backend == backend
    for name, a, b in zip(("forces", "stress", "energy"), *results):
        close(a, b, name)


def test_simd_collapse_and_nan_show(small_random):
    arrays = SpringArrays(small_random.springs, 0.0, "simd")
    x = small_random.positions.copy()
    a, b = arrays.a_p[0], arrays.b_p[0]
    x[b] = x[a] + 0.1 * (x[b] - x[a])  # spring 0 at a tenth of its rest length
    out = KernelPass(x, arrays, collapse=0.5)
    ref = KernelPass(x, arrays.with_backend("reference"), collapse=0.5)
    assert out.n_collapsed == ref.n_collapsed >= 1
    x[5, 1] = np.nan
    bad = KernelPass(x, arrays)
    assert bad.n_bad > 0
    with pytest.raises(ValueError, match="position"):
        bad.check_finite()


def test_simd_is_compiled_once(small_random):
    """Writable and read-only positions, each variant: one compiled signature."""
    x = small_random.positions * 1.01
    frozen = x.copy()
    frozen.setflags(write=False)
    for D in (0.0, 0.3):
        arrays = SpringArrays(small_random.springs, D, "simd")
        for springs in (True, False):
            forces = [KernelPass(y, arrays, springs=springs).forces for y in (x, frozen)]
            assert np.array_equal(*forces)
            assert len(simd.blocked(D != 0.0, False, springs).signatures) == 1


def test_colours_keep_chunks_two_apart_disjoint(paper_cube):
    arrays = SpringArrays(paper_cube.springs, 0.0)
    bounds = simd.colours(arrays.a_p, arrays.b_p, arrays.n_nodes, 4)
    assert bounds is not None and bounds[0] == 0 and bounds[-1] == len(arrays.a_p)
    assert np.all(np.diff(bounds) > 0)
    written = [set(arrays.a_p[lo:hi]) | set(arrays.b_p[lo:hi]) for lo, hi in itertools.pairwise(bounds)]
    for c in range(len(written) - 2):
        assert not written[c] & written[c + 2], c
    shuffled = np.random.default_rng(0).permutation(len(arrays.a_p))
    assert simd.colours(arrays.a_p[shuffled], arrays.b_p[shuffled], arrays.n_nodes, 4) is None
    assert simd.colours(arrays.a_p, arrays.b_p, arrays.n_nodes, 3) is None  # odd: no two colours


@pytest.mark.slow
def test_simd_threaded_matches_serial(paper_cube):
    """The coloured threaded pass (compiles the parallel variant: about a minute here)."""
    import numba
    if numba.get_num_threads() < 2:
        pytest.skip("one numba thread")
    table = paper_cube.with_stiffness(Material(K=100.0, nu=0.25), "k")
    x = jiggle(paper_cube.positions * 1.01, 0.02)
    for D in (0.0, 0.3):
        arrays = SpringArrays(table, D, "simd")
        serial, threaded = KernelPass(x, arrays), KernelPass(x, arrays, threaded=True)
        assert simd._bounds(arrays) is not None
        for name in ("forces", "S_p", "L_p", "J_n", "virial"):
            close(getattr(threaded, name), getattr(serial, name), name)
