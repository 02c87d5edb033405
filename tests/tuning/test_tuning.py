"""Tuning of the spring constants (Section 5): kL-score, kL-tune, ikL-tune and their contracts."""
import io

import numpy as np
import pytest
from ase.optimize import FIRE

from ase_msm import Material, MSMCalculator, Network, SpringTable, random_network, tuning
from ase_msm.analysis.hardy import HardyProbes, default_radius
from ase_msm.kernel.forces import SpringArrays, compiled_kernel, spring_virials
from ase_msm.scenes import expand

MAT = Material(K=100.0, nu=0.25)


@pytest.fixture(scope="module")
def cube5():
    """A 5^3 random network (~860 nodes, ~300 inner): big enough to have a bulk."""
    return random_network(box=(5.0, 5.0, 5.0), seed=3)


@pytest.fixture(scope="module")
def tuned5(cube5):
    start = cube5.with_stiffness(MAT, "k")
    return start, *tuning.kl_tune(cube5, start, MAT)


@pytest.fixture(scope="module")
def ikl5(cube5):
    start = cube5.with_stiffness(MAT, "kL")
    return start, *tuning.ikl_tune(cube5, start, MAT, max_iter=5)


def snapshot(springs):
    return [a.tobytes() for a in (springs.pairs_p2, springs.stiffness_p, springs.rest_length_p)]


def test_kl_score_vanishes_inside_the_cubic_lattice(lattice):
    """Every inner lattice node sees its 18 springs in +- pairs: Eq. 20 is exactly 0."""
    for springs in (lattice.with_stiffness(MAT, "k"), lattice.with_stiffness(MAT, "kL")):
        assert tuning.kl_score(lattice, springs) < 1e-15
    rng = np.random.default_rng(0)
    uneven = lattice.springs.replace(stiffness=rng.uniform(0.5, 1.5, len(lattice.springs)))
    assert tuning.kl_score(lattice, uneven) > 0.05


def test_kl_score_by_hand():
    """Node 0: k L vectors (2,0,0) + (0,2,0) + (0,0,-3) over 2 + 2 + 3; node 1 has one spring."""
    x = np.array([[2.0, 2, 2], [3, 2, 2], [2, 3, 2], [2, 2, 1], [4, 4, 4]])
    springs = SpringTable([[0, 1], [2, 0], [0, 3], [1, 4]], [2.0, 2.0, 3.0, 5.0], [1.0, 1.0, 1.0, 3**0.5])
    inner = np.array([True, True, False, False, False])
    network = Network(x, springs, (5, 5, 5), 1.5, inner=inner)
    node0 = np.sqrt(2**2 + 2**2 + 3**2) / (2 + 2 + 3)
    node1 = np.linalg.norm(2.0 * np.array([-1, 0, 0]) + 5.0 * np.array([1, 2, 2])) / (2.0 + 5.0 * 3)
    assert tuning.kl_score(network, springs) == pytest.approx((node0 + node1) / 2, rel=1e-14)


def test_kl_tune_lowers_score_monotonically_within_the_clamp(cube5, tuned5):
    start, springs, report = tuned5
    history = np.array(report.s_kl)
    assert np.all(np.diff(history) < 0)
    assert report.stop_reason == "target" and history[-1] < tuning.TARGET < history[0] / 100
    assert len(history) == report.iterations + 1
    assert tuning.kl_score(cube5, springs) == pytest.approx(history[-1], rel=1e-9)  # D = 0: Eq. 20
    ratio = springs.stiffness_p / start.stiffness_p
    assert np.all(np.abs(ratio - 1) <= tuning.CLAMP * (1 + 1e-12))
    plain, plain_report = tuning.kl_tune(cube5, start, MAT, method="descent")
    assert np.all(np.diff(plain_report.s_kl) < 0) and plain_report.iterations > report.iterations
    tight, tight_report = tuning.kl_tune(cube5, start, MAT, clamp=0.05)
    ratio = tight.stiffness_p / start.stiffness_p
    assert tight_report.clamped > 0 and np.all(np.abs(ratio - 1) <= 0.05 * (1 + 1e-12))
    assert np.all(np.diff(tight_report.s_kl) < 0)


def test_kl_tune_keeps_the_bulk_modulus(cube5, tuned5):
    """keep_modulus holds sum k L^2 over bulk springs (Eq. 15); without it the bulk softens."""
    start, springs, report = tuned5
    bulk = cube5.bulk_springs()
    kl2 = lambda s: np.sum(s.stiffness_p[bulk] * s.rest_length_p[bulk] ** 2)  # noqa: E731
    assert kl2(springs) == pytest.approx(kl2(start), rel=1e-9)
    assert abs(report.stress_error[-1]) < 1e-9
    free, free_report = tuning.kl_tune(cube5, start, MAT, keep_modulus=False)
    assert kl2(free) < 0.98 * kl2(start)
    assert free_report.stress_error[-1] == pytest.approx(kl2(free) / kl2(start) - 1, rel=1e-6)


def relax(network, springs, strain=0.01):
    """Expand by ``strain``, relax with FIRE: RMS inner-node displacement and bulk stress change."""
    atoms = network.atoms
    atoms.calc = MSMCalculator(springs, material=MAT)
    expand(atoms, strain)
    x0 = atoms.positions.copy()
    lo, hi = network.bulk_region()
    volume = np.prod(hi - lo) * (1 + strain) ** 3
    bulk = network.bulk_springs()
    before = atoms.calc.region_stress(atoms, bulk, volume)[:3].mean()
    assert FIRE(atoms, logfile=None).run(fmax=1e-7, steps=5000)
    shift = np.linalg.norm(atoms.positions - x0, axis=1)[network.inner]
    return np.sqrt(np.mean(shift**2)), abs(atoms.calc.region_stress(atoms, bulk, volume)[:3].mean() - before)


def test_tuned_network_barely_relaxes(cube5, tuned5):
    start, springs, _ = tuned5
    moved_start, dsigma_start = relax(cube5, start)
    moved, dsigma = relax(cube5, springs)
    assert moved < 0.03 * moved_start
    assert dsigma < 0.01 * dsigma_start


def test_returned_table_is_new_and_valid(cube5, tuned5):
    start, springs, _ = tuned5
    assert springs is not start and not springs.stiffness_p.flags.writeable
    again = SpringTable(springs.pairs_p2, springs.stiffness_p, springs.rest_length_p, n_nodes=springs.n_nodes)
    assert np.array_equal(again.stiffness_p, springs.stiffness_p)
    assert np.array_equal(springs.pairs_p2, start.pairs_p2)
    assert np.array_equal(springs.rest_length_p, start.rest_length_p)  # pre-strain undone


def test_input_table_is_untouched_even_when_a_callback_raises(cube5):
    start = cube5.with_stiffness(MAT, "kL")
    before = snapshot(start)
    seen = []

    def callback(iteration, springs):
        seen.append((iteration, springs.stiffness_p.copy()))
        if iteration == 3:
            raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        tuning.kl_tune(cube5, start, MAT, callback=callback)
    assert [i for i, _ in seen] == [1, 2, 3] and not np.array_equal(seen[0][1], start.stiffness_p)
    with pytest.raises(RuntimeError, match="stop here"):
        tuning.ikl_tune(cube5, start, MAT, callback=callback, max_iter=2)
    tuning.ikl_tune(cube5, start, MAT, max_iter=2)
    assert snapshot(start) == before


@pytest.mark.parametrize("D", [0.0, 0.3, -0.375])
def test_adjoint_is_the_transpose_of_the_kernel(small_random, D):
    """<y, f(k + dk) - f(k)> + <z, S(k + dk) - S(k)> = adjoint(y, z) . dk: f and S are linear in k."""
    rng = np.random.default_rng(1)
    springs = small_random.springs.replace(stiffness=rng.uniform(1, 2, len(small_random.springs)))
    prestrain = tuning.Prestrain(small_random, springs, D, 0.01)
    k, dk = np.array(springs.stiffness_p), rng.normal(size=len(springs))
    y, z = rng.normal(size=(len(small_random), 3)), rng.normal(size=len(springs))
    (f1, S1), (f0, S0) = prestrain.response(k + dk), prestrain.response(k)
    change = np.vdot(y, f1 - f0) + np.dot(z, S1 - S0)
    assert np.dot(prestrain.adjoint(y, z), dk) == pytest.approx(change, rel=1e-12)


def test_dispersive_kl_tune_balances_the_kernel_forces(cube5):
    material = Material(K=100.0, nu=0.0)
    springs, report = tuning.kl_tune(cube5, cube5.with_stiffness(material, "kL"), material)
    assert report.s_kl[-1] < tuning.TARGET < report.s_kl[0] / 100
    prestrain = tuning.Prestrain(cube5, springs, material.D, tuning.EPS)
    f, S = prestrain.response(springs.stiffness_p)
    scale = np.bincount(springs.pairs_p2.ravel(), np.repeat(np.abs(S), 2), len(cube5))
    assert np.mean(np.linalg.norm(f, axis=1)[cube5.inner] / scale[cube5.inner]) == pytest.approx(report.s_kl[-1])


def test_prestrain_stress_target_on_the_lattice(lattice):
    """Rest lengths L / (1 + eps) at fixed nodes: the bulk virial is 3 K eps / (1 + eps) I."""
    springs = lattice.with_stiffness(MAT, "k")
    prestrain = tuning.Prestrain(lattice, springs, MAT.D, 0.02)
    _, S = prestrain.response(springs.stiffness_p)
    lo, hi = lattice.bulk_region()
    bulk = lattice.bulk_springs()
    sigma = spring_virials(lattice.positions, prestrain.arrays, S, prestrain.L_p)[bulk].sum(0) / np.prod(hi - lo)
    assert np.allclose(sigma[:3], tuning.target_stress(MAT, 0.02), rtol=1e-12)
    assert np.allclose(sigma[3:], 0, atol=1e-12)


def test_ikl_tune_evens_out_the_hardy_stress(cube5, ikl5):
    start, springs, report = ikl5
    kl_report = report.stages[0]
    assert report.s_kl[-1] < tuning.TARGET and kl_report.s_kl[-1] < tuning.TARGET
    assert report.stress_error[-1] < 0.6 * report.stress_error[0]
    assert np.all(np.abs(springs.stiffness_p / start.stiffness_p - 1) <= tuning.CLAMP * (1 + 1e-12))
    # the tuning's own stress error, recomputed with the Hardy module at the pre-strained state
    radius = default_radius(start.rest_length_p)
    probes = cube5.positions[tuning.probe_nodes(cube5, radius)]
    strained = springs.replace(rest_length=springs.rest_length_p / (1 + tuning.EPS))
    atoms = cube5.atoms
    atoms.calc = MSMCalculator(strained, material=MAT)
    sigma = HardyProbes(probes, cube5.positions, springs.pairs_p2, radius).stress(atoms)
    error = sigma - tuning.target_stress(MAT) * np.array([1, 1, 1, 0, 0, 0])
    rms = np.sqrt(np.mean(np.sum(error[:, :3] ** 2, 1) + 2 * np.sum(error[:, 3:] ** 2, 1))) / tuning.target_stress(MAT)
    assert rms == pytest.approx(report.stress_error[-1], rel=1e-9)


def test_paper_update_is_clamped_and_valid(cube5):
    start = cube5.with_stiffness(MAT, "kL")
    springs, report = tuning.ikl_tune(cube5, start, MAT, update="paper", step=0.1, max_iter=3)
    assert np.all(np.abs(springs.stiffness_p / start.stiffness_p - 1) <= tuning.CLAMP * (1 + 1e-12))
    assert report.s_kl[-1] < tuning.TARGET and np.isfinite(report.stress_error[-1])


def test_variants(cube5):
    out = tuning.variants(cube5, MAT)
    assert list(out) == ["k const", "kL const", "kL-tune", "ikL-tune"]
    score = {name: tuning.kl_score(cube5, springs) for name, (springs, _) in out.items()}
    assert score["k const"] > score["kL const"] > 100 * score["kL-tune"]
    assert score["ikL-tune"] < tuning.TARGET
    for name, (springs, report) in out.items():
        assert report.s_kl[-1] == pytest.approx(score[name], rel=1e-9)


def test_logfile(cube5, tmp_path, capsys):
    start = cube5.with_stiffness(MAT, "kL")
    _, report = tuning.kl_tune(cube5, start, MAT, logfile="-", max_iter=2)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["kL-tune", "iter", "S_kL"] and len(lines) == report.iterations + 2
    path = tmp_path / "tune.log"
    tuning.kl_tune(cube5, start, MAT, logfile=path, max_iter=2)
    untimed = lambda text: [line.split()[:-1] for line in text]  # noqa: E731
    assert untimed(path.read_text().splitlines()) == untimed(lines)
    stream = io.StringIO()
    tuning.kl_tune(cube5, start, MAT, logfile=stream, max_iter=2)
    assert stream.getvalue().splitlines()[1:] and not stream.closed
    tuning.kl_tune(cube5, start, MAT, logfile=None, max_iter=2)
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("kwargs, message", [
    (dict(eps=0.0), "eps=0.0"), (dict(eps=-0.01), "eps=-0.01"), (dict(eps=np.nan), "eps=nan"),
    (dict(clamp=1.5), "clamp=1.5"), (dict(clamp=0), "clamp=0"), (dict(target=-1e-3), "target=-0.001"),
    (dict(min_change=np.inf), "min_change=inf"), (dict(max_iter=-1), "max_iter=-1"),
    (dict(max_iter=2.5), "max_iter=2.5"), (dict(method="newton"), "method='newton'"),
    (dict(keep_modulus="yes"), "keep_modulus='yes'"),
])
def test_bad_options_raise(cube5, kwargs, message):
    start = cube5.springs
    with pytest.raises(ValueError, match=message):
        tuning.kl_tune(cube5, start, MAT, **kwargs)
    with pytest.raises(ValueError, match=message):
        tuning.ikl_tune(cube5, start, MAT, **kwargs)


@pytest.mark.parametrize("kwargs, message", [
    (dict(update="eq23"), "update='eq23'"), (dict(force_weight=0.0), "force_weight=0.0"),
    (dict(step=-1.0), "step=-1.0"), (dict(radius=3.0), "radius=3.0"),
])
def test_bad_ikl_options_raise(cube5, kwargs, message):
    with pytest.raises(ValueError, match=message):
        tuning.ikl_tune(cube5, cube5.springs, MAT, **kwargs)


def test_bad_inputs_raise(cube5, small_random):
    with pytest.raises(ValueError, match="spring table is for"):
        tuning.kl_tune(cube5, small_random.springs, MAT)
    with pytest.raises(ValueError, match="D=2.0"):
        tuning.kl_tune(cube5, cube5.springs, D=2.0)
    with pytest.raises(ValueError, match="not both"):
        tuning.kl_tune(cube5, cube5.springs, MAT, D=0.0)
    with pytest.raises(ValueError, match="material=0.3 is not a Material"):
        tuning.kl_tune(cube5, cube5.springs, 0.3)


def test_spring_arrays_replace_is_a_new_table(small_random):
    """SpringArrays.replace (tuning's cheap path) gives what a rebuilt table gives."""
    rng = np.random.default_rng(2)
    springs = small_random.springs
    k, L0 = rng.uniform(1, 2, len(springs)), springs.rest_length_p * rng.uniform(0.95, 1.05, len(springs))
    fast = SpringArrays(springs, 0.3).replace(stiffness=k, rest_length=L0)
    slow = SpringArrays(springs.replace(stiffness=k, rest_length=L0), 0.3)
    x = small_random.positions * 1.01
    for a, b in zip(compiled_kernel(x, fast)[:4], compiled_kernel(x, slow)[:4]):
        assert np.array_equal(a, b)
    assert np.array_equal(fast.kl2_sum_n, slow.kl2_sum_n)
    with pytest.raises(ValueError, match="k_p has shape"):
        fast.replace(stiffness=k[:-1])
