"""Springs that break: exact thresholds, analytic loads, the ELS bundle, linear scaling, bad input."""
import numpy as np
import pytest

from ase_msm.analysis.fracture.driver import FractureError, FractureRun
from ase_msm.analysis.fracture.history import HistoryFile, read_history
from ase_msm.analysis.fracture.specimens import (
    chain,
    fibre_bundle,
    notched_bar,
    rail_lattice,
)
from ase_msm.analysis.fracture.topology import (
    components,
    fragments,
    joined,
    loose_nodes,
)
from ase_msm.model.material import Material
from ase_msm.model.network import cubic_lattice_network, random_network
from ase_msm.model.strengths import Strengths


@pytest.mark.parametrize("protocol", ["weakest", "all"])
@pytest.mark.parametrize("criterion", ["strain", "force"])
def test_a_chain_breaks_at_exactly_its_weakest_threshold(protocol, criterion):
    atoms, springs, loading = chain(5, spacing=1.0, stiffness=2.0)
    threshold_p = np.array([0.03, 0.02, 0.011, 0.05, 0.04])
    result = FractureRun(atoms, springs, Strengths(threshold_p, criterion), 0.0, loading, protocol=protocol,
                         scaling="solve").run()
    assert result.status == "separated" and result.breaks == 1 and result.rows[0]["spring"] == 2
    # a chain carries one force; the weakest spring reaches 0.011 (strain, or force in eV/Å) at the peak
    peak_load, peak_u = result.peak
    strain = 0.011 if criterion == "strain" else 0.011 / 2.0
    np.testing.assert_allclose(peak_load, 2.0 * strain, rtol=1e-9)
    np.testing.assert_allclose(peak_u, 5 * strain, rtol=1e-9)
    np.testing.assert_allclose(result.rows[0]["ratio"], 1.0, atol=1e-6)


def _rail(scaling, threshold):
    net = cubic_lattice_network((6, 4, 4), spacing=1.0)
    springs = net.with_stiffness(Material(K=100.0, nu=0.25))
    atoms, springs, loading = rail_lattice(net, springs)
    run = FractureRun(atoms, springs, Strengths(np.full(len(springs), threshold)), 0.0, loading, scaling=scaling)
    return net, springs, run.run()


@pytest.mark.parametrize("scaling", ["linear", "solve"])
def test_a_uniform_lattice_fails_at_the_analytic_load(scaling):
    eps = 0.02
    net, springs, result = _rail(scaling, eps)
    span = 5.0  # grip layers at x = 0.5 and 5.5
    u_star = eps * span
    d_p3 = net.positions[springs.pairs_p2[:, 1]] - net.positions[springs.pairs_p2[:, 0]]
    x0 = net.positions[:, 0]
    cross_p = (np.minimum(x0[springs.pairs_p2[:, 0]], x0[springs.pairs_p2[:, 1]]) < 3.0) & (
        np.maximum(x0[springs.pairs_p2[:, 0]], x0[springs.pairs_p2[:, 1]]) > 3.0)
    d_c3 = d_p3[cross_p] * np.array([1.0 + eps, 1.0, 1.0])  # the homogeneous stretch, exact here
    L_c = np.linalg.norm(d_c3, axis=1)
    k_c, L0_c = springs.stiffness_p[cross_p], springs.rest_length_p[cross_p]
    load = np.sum(k_c * (L_c - L0_c) * np.abs(d_c3[:, 0]) / L_c)  # the axial force through x = 3
    first = result.rows[0]
    np.testing.assert_allclose(first["control"], u_star, rtol=1e-6)  # exact to the relaxation tolerance
    np.testing.assert_allclose(first["load"], load, rtol=1e-6)
    assert result.peak[0] >= first["load"]  # the diagonals hold on after the axial springs went
    assert result.status in ("separated", "load_dropped")
    axial = abs(first["ux"]) > 0.99  # the axial springs, all at their threshold, go first
    assert axial


def test_linear_scaling_is_right_to_first_order_in_the_strain():
    """A notched random bar (D = 0): the first break's load from linear scaling against the full
    solve; the difference is O(strain) (it shrinks with the threshold)."""
    net = random_network(box=(5.0, 3.0, 2.0), seed=3)
    springs = net.with_stiffness(Material(K=100.0, nu=0.25))
    atoms, table, loading = notched_bar(net, springs, depth=0.8, angle_deg=20.0)
    gaps = []
    for eps in (1e-2, 1e-3):
        strengths = Strengths.draw(table, eps, "uniform", width=0.5, seed=1)
        loads = [FractureRun(atoms, table, strengths, 0.0, loading, scaling=s, max_breaks=1).run().rows[0]["control"]
                 for s in ("linear", "solve")]
        gaps.append(abs(loads[0] - loads[1]) / loads[1])
    assert gaps[1] < 0.3 * gaps[0] and gaps[1] < 1e-3


def _els_bursts(threshold_p):
    """The equal-load-sharing bundle done by hand: force-controlled quasi-static loading breaks the
    weakest fibre at F_k = t_(k) (N - k), then every fibre that the raised share overloads."""
    t = np.sort(threshold_p)
    N = t.size
    F_k = t * (N - np.arange(N))  # the force at which fibre k (sorted) breaks with k broken before
    sizes, k = [], 0
    while k < N:
        F = F_k[k]
        j = k + 1
        while j < N and F_k[j] <= F:
            j += 1
        sizes.append(j - k)
        k = j
    return np.array(sizes), F_k.max()


def test_the_fibre_bundle_is_the_exact_equal_load_sharing_one():
    atoms, springs, loading = fibre_bundle(300)
    strengths = Strengths.draw(springs, 0.5, "uniform", width=1.9, seed=5)
    result = FractureRun(atoms, springs, strengths, 0.0, loading).run()
    sizes, F_max = _els_bursts(strengths.threshold_p)
    assert result.status == "separated" and result.breaks == 300
    np.testing.assert_array_equal(result.avalanche_sizes(), sizes)
    np.testing.assert_allclose(result.peak[0], F_max, rtol=1e-9)  # unit k and L0: strain = force


def test_topology_fragments_joins_and_loose_nodes():
    a_p, b_p = np.array([0, 1, 3]), np.array([1, 2, 4])
    _, label = components(6, a_p, b_p)
    held = np.array([True, False, True, False, False, False])
    assert fragments(label, held).size == 2  # {3, 4} and the bare node 5
    assert joined(label, np.array([1, 0, 0, 0, 0, 0], bool), np.array([0, 0, 1, 0, 0, 0], bool))
    x = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [0, 2, 0], [5, 5, 5]], float)
    P = np.tile(np.eye(3), (6, 1, 1))
    assert loose_nodes(x, a_p, b_p, ~held, P).tolist() == [1, 3, 4]  # springs on one line hold no node in 3D


def test_a_random_bar_runs_to_a_named_end_without_nan(tmp_path):
    net = random_network(box=(5.0, 3.0, 2.0), seed=2)
    springs = net.with_stiffness(Material(K=100.0, nu=0.25))
    atoms, table, loading = notched_bar(net, springs, depth=1.0, angle_deg=30.0)
    strengths = Strengths.draw(table, 0.01, "weibull", modulus=4.0, seed=3)
    with HistoryFile(tmp_path / "h.csv") as history:
        run = FractureRun(atoms, table, strengths, Material(K=100.0, nu=0.25).D, loading, protocol="all",
                          drop_fraction=0.0, history=history)
        result = run.run()
    assert result.status == "separated", result.reason
    assert np.isfinite(result.load).all() and result.peak[0] > 0 and result.work() > 0
    rows = read_history(tmp_path / "h.csv")
    assert [r["spring"] for r in rows] == [r["spring"] for r in result.rows]
    pieces = [r for r in rows if r["kind"] != "break"]
    assert all(run.out_n[r["a"]] or run.out_n[r["b"]] for r in pieces)
    ratio = np.array([r["ratio"] for r in rows if r["kind"] == "break"])
    assert ratio.min() >= 1.0 - 1e-3, ratio.min()  # LINEAR_SLACK at a new level, >= 1 inside an avalanche
    damage = run.damage_n()
    assert damage.max() <= 1.0 and np.count_nonzero(damage) > 0


def test_an_interrupted_run_keeps_its_history(tmp_path):
    atoms, springs, loading = fibre_bundle(50)
    strengths = Strengths.draw(springs, 0.5, "uniform", width=1.9, seed=1)
    path = tmp_path / "h.csv"

    def stop(run):
        if len(run.broken) >= 7:
            raise KeyboardInterrupt

    with HistoryFile(path) as history:
        result = FractureRun(atoms, springs, strengths, 0.0, loading, history=history, on_state=stop).run()
    assert result.status == "interrupted" and result.breaks >= 7
    assert len(read_history(path)) == len(result.rows)
    with open(path, "a") as handle:
        handle.write("99,1,0.5")  # a row cut by a kill
    assert len(read_history(path)) == len(result.rows)
    with pytest.raises(FileExistsError):
        HistoryFile(path)


def test_bad_input_is_named(tmp_path):
    atoms, springs, loading = chain(3)
    with pytest.raises(ValueError, match="spring 1 has strength -1.0"):
        Strengths([0.1, -1.0, 0.2])
    with pytest.raises(ValueError, match="spring 0 has strength nan"):
        Strengths([np.nan, 1.0, 1.0])
    with pytest.raises(ValueError, match="distribution='gauss'"):
        Strengths.draw(springs, 0.1, "gauss")
    with pytest.raises(ValueError, match="modulus=None"):
        Strengths.draw(springs, 0.1, "weibull")
    with pytest.raises(ValueError, match="width=2.5"):
        Strengths.draw(springs, 0.1, "uniform", width=2.5)
    with pytest.raises(ValueError, match="criterion='stress'"):
        Strengths([1.0, 1.0, 1.0], "stress")
    with pytest.raises(FractureError, match="protocol='random'"):
        FractureRun(atoms, springs, Strengths([1.0] * 3), 0.0, loading, protocol="random")
    with pytest.raises(ValueError, match="2 strengths for a table of 3"):
        FractureRun(atoms, springs, Strengths([1.0] * 2), 0.0, loading)
    loading.direction = -loading.direction  # a push: nothing in tension
    with pytest.raises(FractureError, match="the load breaks nothing"):
        FractureRun(atoms, springs, Strengths([0.1] * 3), 0.0, loading).run()


def test_strengths_round_trip(tmp_path):
    _, springs, _ = chain(10)
    strengths = Strengths.draw(springs, 0.02, "weibull", modulus=3.0, seed=7, compression=True)
    again = Strengths.fromdict(strengths.todict())
    np.testing.assert_array_equal(again.threshold_p, strengths.threshold_p)
    strengths.save(tmp_path / "s.npz")
    loaded = Strengths.load(tmp_path / "s.npz")
    np.testing.assert_array_equal(loaded.threshold_p, strengths.threshold_p)
    assert loaded.source == strengths.source and loaded.compression
    with pytest.raises(FileExistsError):
        strengths.save(tmp_path / "s.npz")
    other = Strengths.draw(springs, 0.02, "weibull", modulus=3.0, seed=8)
    assert not np.array_equal(other.threshold_p, strengths.threshold_p)
    assert np.all(Strengths.draw(springs, 0.02, "uniform", width=0.5, seed=1).threshold_p >= 0.015)


def test_the_bundle_bursts_follow_the_exact_hemmer_hansen_law():
    """Burst sizes of force-controlled ELS bundles (thresholds ~ uniform on [0, 1]) against the
    exact D(Delta) / N, bin by bin within Poisson errors; the law's slope steepens toward -5/2."""
    from ase_msm.analysis.fracture.cracks import burst_exponent, els_burst_density

    sizes = []
    for seed in range(2):
        atoms, springs, loading = fibre_bundle(500)
        strengths = Strengths.draw(springs, 0.5, "uniform", width=1.999, seed=seed)
        sizes.append(FractureRun(atoms, springs, strengths, 0.0, loading).run().avalanche_sizes()[:-1])
    sizes = np.concatenate(sizes)
    _, _, bins, density = burst_exponent(sizes, 1, 40)
    counts = density * sizes.size * (bins[:, 1] - bins[:, 0])
    expected = np.array([1000 * els_burst_density(np.arange(a, b)).sum() for a, b in bins])
    big = expected >= 5
    assert big.sum() >= 3
    assert np.all(np.abs(counts[big] - expected[big]) < 4.0 * np.sqrt(expected[big])), (counts, expected)
    d = np.array([10.0, 100.0, 1000.0])
    local = np.diff(np.log(els_burst_density(d))) / np.diff(np.log(d))
    assert -2.7 < local[0] < local[1] < -2.5  # approaching -5/2 from below
