"""Tuning with D != 0 (Section 5 across nu): kL-tune and ikL-tune reach their target on both sides of D = 0."""
import numpy as np
import pytest

from ase_msm import Material, random_network, tuning
from ase_msm.analysis.measures import balance_score
from ase_msm.tuning.descent import clamp_box

NUS = (0.45, 0.4, -0.5, -0.9)  # D = 0.828, 0.643, -0.474, -0.496


@pytest.fixture(scope="module")
def cube6():
    """A 6^3 random network (1612 nodes, 487 inner)."""
    return random_network(box=(6.0, 6.0, 6.0), seed=1)


def kernel_score(network, springs, D):
    """S_kL from the kernel's own forces and tensions under the 1 % pre-strain."""
    prestrain = tuning.Prestrain(network, springs, D, tuning.EPS)
    f_n3, S_p = prestrain.response(np.asarray(springs.stiffness_p))
    balance = tuning.ForceBalance(prestrain, network.inner, S_p)
    return balance_score(f_n3, balance.scale(S_p), network.inner)


def bulk_trace(network, springs, D):
    """-sum S_p L_p over the bulk springs under the pre-strain: the bulk virial stress times V."""
    prestrain = tuning.Prestrain(network, springs, D, tuning.EPS)
    S_p = prestrain.response(np.asarray(springs.stiffness_p))[1]
    return -float(np.sum(S_p * prestrain.L_p * network.bulk_springs()))


@pytest.mark.parametrize("nu", NUS)
def test_kl_tune_reaches_the_target_for_dispersive_materials(cube6, nu):
    """The stop is 'target', the reported S_kL is the returned table's (recomputed from the
    kernel), every k lies in the widened box, and keep_modulus held the bulk virial stress."""
    material = Material(K=100.0, nu=nu)
    start, _ = tuning.kl_const(cube6, material)
    springs, report = tuning.kl_tune(cube6, start, material)
    assert report.stop_reason == "target"
    score = kernel_score(cube6, springs, material.D)
    assert score == pytest.approx(report.s_kl[-1], rel=1e-9) and score < tuning.TARGET
    assert np.all(np.diff(report.s_kl) < 0)
    lo, hi = clamp_box(np.asarray(start.stiffness_p), tuning.CLAMP, material.D)
    assert np.all((springs.stiffness_p >= lo * (1 - 1e-12)) & (springs.stiffness_p <= hi * (1 + 1e-12)))
    assert bulk_trace(cube6, springs, material.D) == pytest.approx(bulk_trace(cube6, start, material.D), rel=1e-10)


def test_the_plus_minus_half_clamp_stalls_for_large_D_and_the_widened_box_does_not(cube6):
    """nu = 0.4 with k >= k_start / 2 (as the +-50 % box before): S_kL stalls far above the
    target with thousands of springs at the bounds; the box of ``clamp_box`` reaches it."""
    material = Material(K=100.0, nu=0.4)
    start, _ = tuning.kl_const(cube6, material)
    tight = 1.0 - 0.5 ** (1.0 - abs(material.D))  # (1 - tight)^(1 / (1 - |D|)) = 0.5: k in [0.5, 1.74] k_start
    _, stalled = tuning.kl_tune(cube6, start, material, clamp=tight, max_iter=60)
    assert stalled.s_kl[-1] > 10 * tuning.TARGET and stalled.clamped > 1000
    _, report = tuning.kl_tune(cube6, start, material)
    assert report.stop_reason == "target" and report.iterations < 60


def test_clamp_box_is_the_plain_clamp_for_D_zero():
    k = np.array([1.0, 2.5, 0.3])
    lo, hi = clamp_box(k, 0.5, 0.0)
    assert np.array_equal(lo, 0.5 * k) and np.array_equal(hi, 1.5 * k)
    lo, hi = clamp_box(k, 0.5, 0.8)
    assert np.allclose(lo, 0.5**5 * k, rtol=1e-12) and np.allclose(hi, 1.5**5 * k, rtol=1e-12)
    lo, hi = clamp_box(k, 0.5, -0.5)
    assert np.allclose(lo / k, 0.25, rtol=1e-12) and np.allclose(hi / k, 2.25, rtol=1e-12)


def test_a_small_step_that_still_lowers_the_score_is_not_slow(cube6):
    """D = -0.474: late iterations change no k by min_change (0.2 %) yet cut S_kL by > 1 %
    each; the old 'slow' rule stopped at the first of them, the progress rule goes on."""
    material = Material(K=100.0, nu=-0.5)
    start, _ = tuning.kl_const(cube6, material)
    k_n = [np.asarray(start.stiffness_p)]
    _, report = tuning.kl_tune(cube6, start, material, callback=lambda i, t: k_n.append(np.array(t.stiffness_p)))
    change = np.max(np.abs(np.diff(k_n, axis=0)) / k_n[0], axis=1)
    falls = np.array(report.s_kl[1:]) / np.array(report.s_kl[:-1])
    small = np.flatnonzero(change < tuning.MIN_CHANGE)
    assert report.stop_reason == "target" and small.size and small[0] < len(change) - 1
    assert np.all(falls[small] < 1 - tuning.descent.PROGRESS)
    assert report.s_kl[small[0] + 1] > tuning.TARGET  # where the old rule would have stopped


@pytest.mark.parametrize("nu", (0.4, -0.9))
def test_ikl_tune_reaches_the_target_for_dispersive_materials(cube6, nu):
    material = Material(K=100.0, nu=nu)
    start, _ = tuning.kl_const(cube6, material)
    springs, report = tuning.ikl_tune(cube6, start, material, max_iter=5)
    assert report.stop_reason == "target" and report.stages[0].stop_reason == "target"
    assert kernel_score(cube6, springs, material.D) == pytest.approx(report.s_kl[-1], rel=1e-9)
    assert report.s_kl[-1] < tuning.TARGET
    assert min(e for e in report.stress_error if np.isfinite(e)) < report.stress_error[0]


@pytest.fixture(scope="module")
def periodic4():
    """A periodic random network in a 4^3 cell (431 nodes, all inner, 18.4 springs per node)."""
    return random_network(box=(4.0, 4.0, 4.0), seed=2, pbc=True)


@pytest.mark.parametrize("nu", (0.25, 0.45, -0.9))
def test_a_periodic_network_tunes_to_the_target_with_every_node_balanced(periodic4, nu):
    network = periodic4
    material = Material(K=100.0, nu=nu)
    start, _ = tuning.kl_const(network, material)
    springs, report = tuning.kl_tune(network, start, material)
    assert report.stop_reason == "target"
    prestrain = tuning.Prestrain(network, springs, material.D, tuning.EPS)
    f_n3, S_p = prestrain.response(np.asarray(springs.stiffness_p))
    balance = tuning.ForceBalance(prestrain, network.inner, S_p)
    assert network.periodic and balance.count == len(network)  # every node is balanced, none is a border
    assert balance_score(f_n3, balance.scale(S_p), network.inner) == pytest.approx(report.s_kl[-1], rel=1e-9)
    assert report.s_kl[-1] < tuning.TARGET < report.s_kl[0]
    assert np.allclose(f_n3.sum(axis=0), 0.0, atol=1e-12 * np.abs(f_n3).max())
    # the whole cell is the bulk: keep_modulus holds -sum S L over every spring
    S0_p = prestrain.response(np.asarray(start.stiffness_p))[1]
    assert np.sum(S_p * prestrain.L_p) == pytest.approx(np.sum(S0_p * prestrain.L_p), rel=1e-10)


def test_ikl_tune_on_a_periodic_network_probes_every_node(periodic4):
    network = periodic4
    material = Material(K=100.0, nu=0.4)
    radius = 1.025
    assert np.all(tuning.probe_nodes(network, radius))  # no probe is "outside" a periodic cell
    start, _ = tuning.kl_const(network, material)
    springs, report = tuning.ikl_tune(network, start, material, max_iter=5, radius=radius)
    assert report.stop_reason == "target" and report.s_kl[-1] < tuning.TARGET
    assert report.stress_error[-1] < report.stress_error[0]


@pytest.mark.parametrize("nu", (0.45, -0.9))
def test_the_tuned_bulk_keeps_its_stress_on_relaxation(nu):
    """What the balance is for: expanded 1 % and relaxed (borders frozen, MSMNewton), the tuned
    bulk keeps its scaled stress (measured: within 0.15 %), kL const loses 9-14 %."""
    from ase_msm.scenes import run_scene
    from ase_msm.scenes.spec import scene_from_dict
    ratio = {}
    for variant in ("kL const", "kL-tune"):
        scene = scene_from_dict(dict(name="cube", outputs=["bulk_stress"], network=dict(kind="random", box=[6.0] * 3,
                                     seed=1), material=dict(K=100.0, nu=nu), stiffness=dict(variant=variant),
                                     load=dict(kind="expand", strain=0.01),
                                     solver=dict(name="newton", fmax=1e-8, max_steps=1000)))
        bulk = run_scene(scene)["metrics"]["bulk_stress"]
        ratio[variant] = bulk["mean_diagonal"] / bulk["mean_diagonal_scaled"]
    assert abs(ratio["kL-tune"] - 1) < 0.005 < 0.05 < 1 - ratio["kL const"]


def test_a_tuned_periodic_network_keeps_its_bulk_stress_on_relaxation(periodic4):
    """Cell and nodes scaled by 1.01, relaxed at fixed cell, nu = 0.45: kL-tune's stress stays
    (measured 1.0044 of the scaled value), kL const's drops (0.815)."""
    from ase_msm import MSMCalculator
    from ase_msm.static.newton import MSMNewton
    material = Material(K=100.0, nu=0.45)
    start, _ = tuning.kl_const(periodic4, material)
    ratio = {}
    for name, table in (("kL const", start), ("kL-tune", tuning.kl_tune(periodic4, start, material)[0])):
        atoms = periodic4.make_atoms()
        atoms.calc = MSMCalculator(table, material)
        atoms.set_cell(atoms.cell * 1.01, scale_atoms=True)
        scaled = atoms.get_stress()[:3].mean()
        MSMNewton(atoms, logfile=None).run(fmax=1e-8, steps=200)
        ratio[name] = atoms.get_stress()[:3].mean() / scaled
    assert abs(ratio["kL-tune"] - 1) < 0.01 < 0.1 < 1 - ratio["kL const"]
