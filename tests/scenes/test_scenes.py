"""Scenes: the spec and its errors, the plan, only-what-is-asked (by counting), the report, files."""
import dataclasses
import glob
import json
import os

import numpy as np
import pytest
from ase.io import read

import ase_msm.analysis.hardy
import ase_msm.scenes.effects as scene_effects
from ase_msm import Material, random_network
from ase_msm.analysis.hardy import HardyProbes
from ase_msm.analysis.measures import deviation
from ase_msm.base.counters import COUNTS
from ase_msm.cli import main
from ase_msm.kernel.forces import spring_virials
from ase_msm.scenes import OUTPUTS, Scene, SceneError, line_points, load_scene, run_scene, scene_from_dict
from ase_msm.scenes.plan import describe, effects, estimate
from ase_msm.scenes.spec import sweep_points
from ase_msm.tuning.registry import VARIANTS

EXAMPLES = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "..", "examples", "scenes", "*.toml")))
SMALL = dict(network=dict(box=[6.0, 6.0, 6.0], seed=5), files=dict(prefix="small"))


def small(**raw):
    return scene_from_dict({**SMALL, **raw})


@pytest.fixture
def bond_builds(monkeypatch):
    """Counts the Hardy bond-matrix builds, independently of the runner's own bookkeeping."""
    calls = []
    original = ase_msm.analysis.hardy.bond_matrix
    monkeypatch.setattr(ase_msm.analysis.hardy, "bond_matrix", lambda *a, **k: calls.append(1) or original(*a, **k))
    return calls


def test_deviations():
    values = np.array([1.0, 2.0, 3.0])
    assert deviation(values) == pytest.approx(np.sqrt(2 / 3))          # Eq. 17
    assert deviation(values, 0.0) == pytest.approx(np.sqrt(14 / 3))    # Eq. 18


def test_line_stays_clear_of_the_border():
    net = random_network(box=(6.0, 6.0, 6.0), seed=5)
    points = line_points(net, radius=1.0, count=11)
    assert np.allclose(points[:, 1:], 3.0)
    assert points[0, 0] == pytest.approx(net.cutoff + 1.0)
    assert points[-1, 0] == pytest.approx(6.0 - net.cutoff - 1.0)


def test_toml_round_trip(tmp_path):
    scene = small(outputs=["young", "poisson"], load=dict(kind="uniaxial", strain=-0.02, borders="fixed_x"),
                  stiffness=dict(variant="kL-tune", options=dict(target=1e-3)), sweep={"material.nu": [0.1, 0.3]})
    path = tmp_path / "s.toml"
    path.write_text(scene.to_toml())
    assert load_scene(path)[1] == scene


@pytest.mark.parametrize("path", EXAMPLES, ids=os.path.basename)
def test_example_scenes_load_and_plan(path):
    raw, scene = load_scene(path)
    points = sweep_points(raw, scene, path)
    assert points and all(effects(s)[:2] == ["network", "stiffness"] for _, s in points)
    assert "total" in describe(points[0][1])


@pytest.mark.parametrize("key, value, message", [
    ("outputs", ["hardy_lines"], "outputs = .hardy_lines.: unknown output; the vocabulary is: " + ", ".join(OUTPUTS)),
    ("stiffness", dict(variant="kL tune"), 'stiffness.variant = "kL tune": allowed values: k const, kL const'),
    ("network", dict(cutoff=True), "network.cutoff = true: "),  # TOML's spelling, not Python's True
    ("solver", dict(fmax=1e-20), "solver.fmax = 1e-20: must be >= 1e-14"),
    ("load", dict(strian=0.1), "load.strian = 0.1: unknown key; allowed keys of \\[load\\]: kind, strain"),
    ("network", dict(cutoff=-1.0), "network.cutoff = -1.0: must be > 0"),
    ("material", dict(nu=0.5), "material.nu = 0.5"),
    ("solver", dict(max_steps=1.5), "solver.max_steps = 1.5: must be an integer"),
    ("load", dict(strain=-1.0), "load.strain = -1.0: must lie in \\(-1, 1\\)"),
    ("hardy", dict(through=[1.0, 2.0]), "hardy.through = \\[1.0, 2.0\\]: must be \\[\\] or a point"),
])
def test_bad_scene_names_file_key_and_allowed(tmp_path, key, value, message):
    path = tmp_path / "bad.toml"
    path.write_text(Scene().to_toml())
    raw, _ = load_scene(path)
    with pytest.raises(SceneError, match=f"^{path}: {message}"):
        scene_from_dict({**raw, key: value}, str(path))


def test_cli_errors_are_argparse_errors(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(small(outputs=["young"], load=dict(kind="uniaxial")).to_toml())
    for argv, message in ([["--outputs", "bulk_stres"], "the vocabulary is"],
                          [["--set", "load.kind=expand"], "outputs \\['young'\\] need load.kind = 'uniaxial'"],
                          [["--set", "stiffness.variant=kL-tune", "--set", "stiffness.options.updte=1"],
                           "stiffness.options.updte = 1: not a tuning option; allowed: eps, clamp"],
                          [["--set", "foo.bar=1"], "unknown section 'foo'; sections: network, material"],
                          [["--outputs", "kl_score", "--set", "stiffness.variant=kL-tune",
                            "--set", "stiffness.options.clamp=2"], "clamp=2 must lie in (0, 1)"]):
        with pytest.raises(SystemExit) as exit_:
            main(["run", str(path), *argv])
        assert exit_.value.code == 2
        assert message.replace("\\", "") in capsys.readouterr().err


def test_the_line_moves_with_hardy_through():
    report = run_scene(small(outputs=["strain_line"], hardy=dict(points=5, axis=2, through=[2.0, 4.0, 0.0])))
    line = report["metrics"]["strain_line"]
    assert line["x"][0] == pytest.approx(0.885 + line["radius"]) and line["x"][-1] == pytest.approx(
        6.0 - 0.885 - line["radius"])  # along z, one probe radius and a cutoff clear of the faces


def test_a_failed_relaxation_is_reported_not_raised(tmp_path, capsys, monkeypatch):
    from ase_msm.static.newton import ConvergenceError

    def fails(atoms, solver):
        raise ConvergenceError("the network is floppy: node 7")
    monkeypatch.setattr(scene_effects, "relax", fails)
    path = tmp_path / "s.toml"
    path.write_text(small(outputs=["bulk_stress"]).to_toml())
    assert main(["run", str(path)]) == 1
    assert "ConvergenceError: the network is floppy: node 7" in capsys.readouterr().err


def test_plan_follows_the_outputs():
    assert effects(small(outputs=["kl_score"], stiffness=dict(variant="kL-tune"))) == [
        "network", "stiffness", "tuning kL-tune", "kl_score"]
    full = effects(small(outputs=["bulk_stress", "hardy_line", "strain_line", "trajectory"]))
    assert full == ["network", "stiffness", "bonds line", "load", "bulk_stress scaled", "line stress scaled",
                    "line strain scaled", "relax", "bulk_stress", "line stress", "line strain", "trajectory"]
    assert "bonds line" not in effects(small(outputs=["bulk_stress"]))


def test_runs_only_the_planned_effects(bond_builds, monkeypatch):
    tunings = []
    ikl = VARIANTS["ikL-tune"]
    monkeypatch.setitem(VARIANTS, "ikL-tune", dataclasses.replace(
        ikl, method=lambda *a, **k: tunings.append(1) or ikl.method(*a, **k)))
    scene = small(outputs=["bulk_stress"], stiffness=dict(variant="kL-tune"))
    report = run_scene(scene)
    assert report["effects"] == effects(scene)
    assert not bond_builds and not tunings  # no Hardy output: no bond matrix; kL-tune: no ikL-tune
    assert report["counts"] == dict(network=1, tuning=1, relaxation=1)
    assert report["times"]["total"] >= sum(report["times"][e] for e in report["effects"])
    assert list(report["metrics"]) == ["bulk_stress"]
    with_line = run_scene(small(outputs=["bulk_stress", "hardy_line"]))
    assert len(bond_builds) == 1 and with_line["counts"]["bond_matrix"] == 1


def test_kl_score_alone_neither_loads_nor_relaxes():
    before = dict(COUNTS)
    report = run_scene(small(outputs=["kl_score"]))
    assert report["effects"] == ["network", "stiffness", "kl_score"]
    assert COUNTS["relaxation"] == before.get("relaxation", 0)
    assert 0.05 < report["metrics"]["kl_score"]["S_kL"] < 0.2


def test_line_stress_reads_only_the_springs_that_touch_the_probes(bond_builds):
    """Same stress as over all springs; the virials of the untouched springs are never formed."""
    net = random_network(box=(6.0, 6.0, 6.0), seed=5)
    material = Material(K=100.0, nu=0.3)
    atoms = net.atoms
    from ase_msm.kernel.calculator import MSMCalculator

    atoms.calc = MSMCalculator(net.with_stiffness(material, "kL"), material=material)
    atoms.positions *= 1.01
    probes = HardyProbes(line_points(net, 1.0, 7), net.positions, net.springs.pairs_p2, 1.0)
    assert np.array_equal(probes.touched_p, np.unique(probes.bonds.indices))
    assert probes.touched_p.size < 0.5 * len(net.springs)
    S_p, L_p = atoms.calc.spring_tensions(atoms)
    full_m6 = probes.bonds @ spring_virials(atoms.positions, atoms.calc.arrays, S_p, L_p)
    J_m = np.linalg.det(probes.deformation_gradient(atoms.positions))
    assert np.allclose(probes.stress(atoms), full_m6 / (probes.volume * J_m)[:, None], rtol=1e-12, atol=1e-14)


def test_cube_report_physics_and_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scene = small(outputs=["bulk_stress", "hardy_line", "strain_line", "hardy_nodes", "trajectory"],
                  stiffness=dict(variant="kL const"), material=dict(nu=0.3))
    report = run_scene(scene)
    line, strain, bulk = (report["metrics"][k] for k in ("hardy_line", "strain_line", "bulk_stress"))
    assert report["relaxation"]["converged"]
    # the scaled state is affine: the strain fit returns the imposed strain exactly
    assert np.abs(np.array(strain["scaled"]) - 0.01).max() < 1e-12 and strain["Delta_t_scaled"] < 1e-12
    assert 1e-5 < strain["Delta_r"] < 5e-3
    assert line["Delta_r"] == pytest.approx(deviation(np.subtract(line["relaxed"], line["scaled"]), 0))
    assert abs(line["mean_scaled"] / line["theory"] - 1) < 0.1 and 0.8 < bulk["ratio"] < 1.0
    frames = read("small.traj", index=":")
    assert len(frames) == 2 and not np.array_equal(frames[0].positions, frames[1].positions)
    for f in frames:
        assert {"energy", "forces", "stress"} <= set(f.calc.results)
    assert np.allclose(frames[0].positions, random_network(box=(6.0, 6.0, 6.0), seed=5).positions * 1.01)
    nodes = read("small_nodes.xyz")
    assert np.allclose(nodes.positions, frames[1].positions)
    assert set(nodes.arrays) >= {"hardy_yy", "von_mises", "disp"}
    assert not glob.glob(".*.part")
    with pytest.raises(FileExistsError, match=r"small(\.traj|_nodes\.xyz) exists; pass --overwrite"):
        run_scene(scene)
    assert os.path.getsize("small.traj") > 0


def test_cli_run_json_set_outputs_and_plan(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "s.toml"
    path.write_text(small(outputs=["bulk_stress"]).to_toml())
    before = dict(COUNTS)
    assert main(["run", str(path), "--plan", "--outputs", "kl_score,hardy_line"]) == 0
    assert "bonds line" in capsys.readouterr().out and dict(COUNTS) == before  # nothing ran
    assert main(["run", str(path), "--json", "r.json", "--quiet", "--set", "material.nu=0.4",
                 "--outputs", "kl_score,bulk_stress"]) == 0
    out = capsys.readouterr().out
    assert out == ""  # --quiet: nothing but errors
    data = json.loads((tmp_path / "r.json").read_text())
    assert {"effects", "times", "metrics"} <= set(data) and "total" in data["times"]
    assert set(data["metrics"]) == {"kl_score", "bulk_stress"}
    nu = Material(K=100.0, nu=0.4)
    assert data["metrics"]["bulk_stress"]["theory"] == pytest.approx(3 * nu.K * 0.01 / 1.01**2)
    with pytest.raises(SystemExit) as exit_:
        main(["run", str(path), "--json", "r.json"])
    assert exit_.value.code == 2 and "r.json exists" in capsys.readouterr().err
    for argv, message in ((["--outputs", " , "], "names no output"), (["--plan", "--json", "p.json"], "--plan runs")):
        with pytest.raises(SystemExit) as exit_:
            main(["run", str(path), *argv])
        assert exit_.value.code == 2 and message in capsys.readouterr().err and not os.path.exists("p.json")


def test_variant_sweep_tunes_each_variant_once_and_shares_the_network():
    raw = {**SMALL, "outputs": ["kl_score"], "sweep": {"stiffness.variant": ["k const", "kL const", "kL-tune"]},
           "stiffness": dict(options=dict(target=1e-3, update="paper"))}  # update: ikL-tune's only, unused here
    from ase_msm.scenes import run_sweep

    results = run_sweep(raw, scene_from_dict(raw))
    counts = [r["counts"] for _, r in results]
    assert counts == [dict(network=1), {}, dict(tuning=1)]
    assert [list(r["cached"]) for _, r in results] == [[], ["network"], ["network", "stiffness"]]
    scores = [r["metrics"]["kl_score"]["S_kL"] for _, r in results]
    assert scores[2] < 0.1 * scores[1]  # kL-tune balances the forces (Section 5.2)


def test_demo_refuses_to_overwrite(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cube.traj").write_bytes(b"keep me")
    with pytest.raises(SystemExit) as stop:
        main(["demo"])
    assert stop.value.code == 2 and "cube.traj exists" in capsys.readouterr().err
    assert (tmp_path / "cube.traj").read_bytes() == b"keep me"


def test_spring_forces_sweep_writes_figure3_files(tmp_path, monkeypatch):
    """Each point: a slab PNG and spring midpoints (total = direct + dispersive; none at D = 0);
    the sweep: all points in one figure, refused when it exists."""
    monkeypatch.chdir(tmp_path)
    from ase_msm.scenes import run_sweep

    raw = {"network": dict(box=[4.0, 4.0, 4.0], seed=5), "files": dict(prefix="small"), "outputs": ["spring_forces"],
           "load": dict(kind="uniaxial", strain=-0.05),
           "sweep": {"material.nu": [0.0, 0.25]}}
    results = run_sweep(raw, scene_from_dict(raw))
    assert sorted(glob.glob("*.png")) == ["small_0.0_springs.png", "small_0.25_springs.png", "small_springs_sweep.png"]
    assert all(os.path.getsize(p) > 10_000 for p in glob.glob("*.png"))
    mid = read("small_0.0_springs.xyz")
    metrics = [r["metrics"]["spring_forces"] for _, r in results]
    assert len(mid) == metrics[0]["springs_written"] < metrics[0]["springs"]  # the slab's springs only
    assert np.allclose(mid.arrays["total"], mid.arrays["direct"] + mid.arrays["dispersive"])
    assert metrics[0]["max_abs_dispersive"] > 0 and metrics[1]["max_abs_dispersive"] == 0.0  # D = -3/8, D = 0
    with pytest.raises(FileExistsError, match="small_springs_sweep.png exists; pass --overwrite"):
        run_sweep(raw, scene_from_dict(raw))
    os.remove("small_springs_sweep.png")
    for name in ("small_0.0_springs.png", "small_0.0_springs.xyz"):
        os.remove(name)  # only the last point's files exist: still refused before any work
    relaxations = COUNTS["relaxation"]
    with pytest.raises(FileExistsError, match="small_0.25_springs.png exists"):
        run_sweep(raw, scene_from_dict(raw))
    assert COUNTS["relaxation"] == relaxations and not os.path.exists("small_0.0_springs.png")


def test_lattice_and_saved_networks(tmp_path):
    """The three network kinds; a saved network is the same network (same S_kL to the last digit)."""
    net = random_network(box=(5.0, 5.0, 5.0), seed=3)
    net.save(tmp_path / "n.npz")
    built = run_scene(scene_from_dict(dict(outputs=["kl_score"], network=dict(box=[5.0, 5.0, 5.0], seed=3))))
    saved = dict(kind="file", path=str(tmp_path / "n.npz"))
    loaded = run_scene(scene_from_dict(dict(outputs=["kl_score"], network=saved)))
    assert loaded["metrics"] == built["metrics"] and loaded["network"] == built["network"]
    lattice = run_scene(scene_from_dict(dict(outputs=["bulk_stress"], network=dict(kind="lattice", shape=[5, 5, 5],
                                                                                   spacing=0.5))))
    assert lattice["network"]["nodes"] == 125
    assert lattice["metrics"]["bulk_stress"]["mean_diagonal_scaled"] == pytest.approx(
        lattice["metrics"]["bulk_stress"]["theory"], rel=1e-10)  # the lattice is exact (README: Stress)
    with pytest.raises(SceneError, match="network.path"):
        scene_from_dict(dict(network=dict(kind="file")))


def test_run_db_writes_one_row_per_sweep_point(tmp_path, monkeypatch):
    from ase.db import connect

    monkeypatch.chdir(tmp_path)
    path = tmp_path / "s.toml"
    path.write_text(small(outputs=["bulk_stress"], sweep={"stiffness.variant": ["k const", "kL const"]}).to_toml())
    assert main(["run", str(path), "--quiet", "--db", "r.db"]) == 0
    rows = list(connect("r.db").select())
    assert [(r.variant, r.seed) for r in rows] == [("k const", 5), ("kL const", 5)]
    assert all(r.converged and 0.8 < r.bulk_stress_ratio < 1.0 and r.times_relax > 0 for r in rows)


@pytest.mark.parametrize("name, box", [("cube", [5.0, 5.0, 5.0]), ("block", [10.0, 4.0, 4.0]),
                                       ("variants", [5.0, 5.0, 5.0])])
def test_example_scenes_run_on_a_small_network(name, box, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from ase_msm.scenes import run_sweep

    path = os.path.join(os.path.dirname(EXAMPLES[0]), f"{name}.toml")
    raw, scene = load_scene(path, sets=[f"network.box={box}"])
    results = run_sweep(raw, scene, path)
    seen = set()
    for (_, sub), (_, report) in zip(sweep_points(raw, scene), results):
        assert report["effects"] == [e for e in effects(sub) if e not in report["cached"]]  # the plan, ran
        # the sweep estimate charges exactly the effects the runner did not take from its cache
        assert [name for name, seconds in estimate(sub, seen) if seconds > 0] == report["effects"]
        assert set(report["metrics"]) == set(scene.outputs)
        assert report.get("relaxation", {}).get("converged", True)


def test_poisson_reports_the_nu_the_scene_set():
    """nu_set is the scene's number, not the (C, D) round trip's 0.4000000000000001."""
    from ase_msm.scenes import run_scene

    report = run_scene(small(material=dict(nu=0.4), outputs=["poisson"],
                             load=dict(kind="uniaxial", strain=-0.01, borders="fixed_x")))
    poisson = report["metrics"]["poisson"]
    assert poisson["nu_set"] == 0.4 and poisson["error"] == poisson["nu"] - 0.4


def test_sets_are_validated_together_in_any_order():
    path = EXAMPLES[[os.path.basename(p) for p in EXAMPLES].index("cube.toml")]
    for sets in (['outputs=["young"]', "load.kind=uniaxial"], ["load.kind=uniaxial", 'outputs=["young"]']):
        raw, scene = load_scene(path, sets=sets)
        assert scene.outputs == ["young"] and scene.load.kind == "uniaxial"
    with pytest.raises(SceneError, match="need load.kind = 'uniaxial'"):
        load_scene(path, sets=['outputs=["young"]'])


def test_lattice_shape_and_non_finite_numbers_are_refused_under_their_own_keys():
    with pytest.raises(SceneError, match=r"network.shape = \[4.6, 4, 4\]: must be a list of three positive integers"):
        scene_from_dict({"network": {"kind": "lattice", "shape": [4.6, 4, 4]}})
    with pytest.raises(SceneError, match=r"material.K = inf: must be a finite number"):
        scene_from_dict({"material": {"K": float("inf")}})
    with pytest.raises(SceneError, match=r"network.box = \[inf, 4.0, 4.0\]: must hold finite numbers"):
        scene_from_dict({"network": {"box": [float("inf"), 4.0, 4.0]}})
    assert scene_from_dict({"network": {"kind": "lattice", "shape": [4.0, 4, 4]}}).network.shape == [4, 4, 4]


def test_elastic_metrics_keep_stability_and_the_solver():
    scene = scene_from_dict(dict(outputs=["elastic"], network=dict(box=[3.0, 3.0, 3.0], seed=2, pbc=True),
                                 material=dict(K=100.0, nu=0.3), stiffness=dict(variant="kL const")))
    metrics = run_scene(scene)["metrics"]["elastic"]
    assert metrics["stable"] is True and metrics["min_eigenvalue"] > 0 and metrics["solver"] in ("direct", "iterative")


def test_run_scene_given_what_load_scene_returns_says_what_to_pass(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(scene_from_dict(dict(name="s", outputs=["bulk_stress"], network=dict(box=[4.0] * 3))).to_toml())
    with pytest.raises(TypeError, match=r"run_scene takes a Scene, got a tuple \(load_scene returns \(raw, scene\)"):
        run_scene(load_scene(str(path)))
    with pytest.raises(TypeError, match="run_scene takes a Scene, got a dict$"):
        run_scene(load_scene(str(path))[0])
