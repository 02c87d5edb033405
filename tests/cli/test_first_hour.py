"""What a first hour meets: reports that rerun themselves, memory-aware refusals, networks and
spring files from the command line, rows as they finish, meaningful stars."""
import json
import os
from pathlib import Path

import numpy as np
import pytest
from ase.io import read
from conftest import exits_with_usage_error

from ase_msm import cli
from ase_msm.base.versions import PACKAGES
from ase_msm.model.network import Network
from ase_msm.scenes import plan
from ase_msm.scenes.pareto import HEADLINE, MEASURES, mark_fronts
from ase_msm.scenes.spec import load_scene, scene_from_dict

CUBE = str(Path(__file__).resolve().parents[2] / "examples" / "scenes" / "cube.toml")
SMALL = ["--set", "network.box=[4, 4, 4]", "--set", "material.nu=0.4", "--set", "network.seed=2"]


def _json(path):
    with open(path) as handle:
        return json.load(handle)


def test_a_json_report_holds_what_was_run_and_reruns_to_the_same_numbers(tmp_path, capsys):
    first, second = tmp_path / "a.json", tmp_path / "b.json"
    assert cli.main(["run", CUBE, *SMALL, "--json", str(first), "--quiet"]) == 0
    report = _json(first)
    assert report["scene_spec"]["material"]["nu"] == 0.4 and report["scene_spec"]["network"]["seed"] == 2
    assert report["scene_spec"]["network"]["box"] == [4.0, 4.0, 4.0]
    assert report["input"]["overrides"] == SMALL[1::2] and report["input"]["source"] == CUBE
    assert report["seeds"] == {"network.seed": 2}
    assert set(report["versions"]) >= set(PACKAGES) - {"matscipy"}
    assert cli.main(["run", str(first), "--json", str(second), "--quiet"]) == 0
    again = _json(second)
    assert again["metrics"] == report["metrics"] and again["scene_spec"] == report["scene_spec"]
    assert again["input"]["source"] == str(first)


def test_a_database_row_reruns_to_the_same_numbers(tmp_path):
    db, out = tmp_path / "r.db", tmp_path / "c.json"
    assert cli.main(["run", CUBE, *SMALL, "--db", str(db), "--json", str(tmp_path / "a.json"), "--quiet"]) == 0
    assert cli.main(["run", f"{db}@1", "--json", str(out), "--quiet"]) == 0
    assert _json(out)["metrics"] == _json(tmp_path / "a.json")["metrics"]
    from ase.db import connect

    row = connect(db).get(id=1)
    assert row.data["provenance"]["scene_spec"]["material"]["nu"] == 0.4 and "ase_msm_version" in row


def test_a_report_that_is_not_one_is_a_usage_error(capsys, tmp_path):
    (tmp_path / "x.json").write_text('{"metrics": {}}')
    exits_with_usage_error(capsys, ["run", str(tmp_path / "x.json")], "holds no resolved scene")
    exits_with_usage_error(capsys, ["run", str(tmp_path / "none.db@3")], "does not exist")


def test_a_scene_beyond_the_free_memory_is_refused_before_any_work(capsys):
    exits_with_usage_error(capsys, ["run", CUBE, "--set", "network.box=[400, 400, 400]"], "this machine has free")
    _, scene = load_scene(CUBE, ["network.box=[400, 400, 400]"])
    with pytest.raises(plan.MemoryLimitError, match=r"need about .* GB .*more than the 1 GB .*limits.memory_gb"):
        plan.check_memory(scene, free=1e9)
    _, allowed = load_scene(CUBE, ["network.box=[400, 400, 400]", "limits.memory_gb=1e6"])
    assert plan.check_memory(allowed, free=1e9) == plan.peak_memory(allowed)
    _, small = load_scene(CUBE)
    assert plan.check_memory(small, free=1e12) < 1e9
    exits_with_usage_error(capsys, ["run", CUBE, "--set", "limits.memory_gb=-1"], "must be >= 0")


def test_peak_memory_grows_with_the_network_and_the_probe_radius():
    _, small = load_scene(CUBE)
    _, big = load_scene(CUBE, ["network.box=[20, 20, 20]"])
    _, nodes = load_scene(CUBE, ["outputs=['hardy_nodes']"])
    _, wide = load_scene(CUBE, ["outputs=['hardy_nodes']", "hardy.radius=3.0"])
    assert plan.BASE_BYTES < plan.peak_memory(small) < plan.peak_memory(big)
    assert plan.peak_memory(small) < plan.peak_memory(nodes) < plan.peak_memory(wide)


@pytest.mark.parametrize("sets", [[], ["outputs=['hardy_nodes']"]])
def test_peak_memory_estimate_is_within_2x_of_the_measured_peak(tmp_path, sets):
    """The plan's peak against the peak RSS of a run in a fresh process.  The scene runs twice
    there and the peak is reset in between (Linux ``clear_refs``), so numba's compiling on a
    cold cache (hundreds of MB of LLVM, as in a fresh CI clone) is not counted as the run's."""
    import subprocess
    import sys

    if not os.access("/proc/self/clear_refs", os.W_OK):
        pytest.skip("needs Linux's /proc/self/clear_refs to reset the peak RSS")
    code = ("import json, sys; from ase_msm.scenes.spec import load_scene; from ase_msm.scenes.run import run_scene; "
            "from ase_msm.scenes.plan import peak_memory; "
            "raw, s = load_scene(sys.argv[1], sys.argv[2:]); run_scene(s, overwrite=True); "
            "open('/proc/self/clear_refs', 'w').write('5'); "
            "e = peak_memory(s); run_scene(s, overwrite=True); "
            "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1]; "
            "print(json.dumps([e, int(hwm) * 1024]))")
    out = subprocess.run([sys.executable, "-c", code, CUBE, "network.box=[8, 8, 8]", *sets], capture_output=True,
                         text=True, cwd=tmp_path, check=True)
    estimate, peak = json.loads(out.stdout.strip().splitlines()[-1])
    assert 0.5 < estimate / peak < 2.0


@pytest.mark.parametrize("path, sets", [
    ("cube.toml", ["network.box=[8, 8, 8]"]),                                        # expansion, Hardy line
    ("block.toml", ["network.box=[20, 5, 5]", "material.nu=0.4"]),                   # uniaxial, D != 0
    ("figure3.toml", ["sweep={}", "material.nu=0.25", "network.box=[8, 8, 8]"]),     # 10 %, the springs' PNG
    ("notched_bar.toml", ["fracture.max_breaks=20"]),                                 # breaks
])
def test_time_estimate_is_within_2x_of_the_measured_cpu(tmp_path, path, sets):
    """The plan's seconds against the CPU seconds of the scene run here (after a first run that
    loads or compiles the kernels).  The plan follows the machine's speed through its probe
    (``plan.machine_speed``), probed here just before and just after the run, since this
    guest's speed can change by 2x within seconds; the better of two attempts must hold 2x."""
    import time

    from ase_msm.scenes.run import run_scene

    _, scene = load_scene(str(Path(CUBE).parent / path), [*sets, f"files.prefix='{tmp_path}/x'"])
    run_scene(scene, overwrite=True)
    ratios = []
    for _ in range(2):
        plan.machine_speed.cache_clear()
        before = sum(seconds for _, seconds in plan.estimate(scene))
        start = time.process_time()
        run_scene(scene, overwrite=True)
        measured = time.process_time() - start
        plan.machine_speed.cache_clear()
        after = sum(seconds for _, seconds in plan.estimate(scene))
        ratios.append(measured / (0.5 * (before + after)))
        if 0.5 < ratios[-1] < 2.0:
            break
    assert 0.5 < ratios[-1] < 2.0, ratios


def test_plan_shows_time_and_memory(capsys):
    assert cli.main(["run", CUBE, "--plan"]) == 0
    text = capsys.readouterr().out
    assert "peak memory" in text and "GB" in text and "total" in text
    assert cli.main(["pareto", "--quick", "--plan"]) == 0
    text = capsys.readouterr().out
    assert "scene runs" in text and "estimated time" in text and "peak memory" in text


def test_network_command_builds_saves_and_refuses_to_overwrite(tmp_path, capsys):
    path = tmp_path / "p.npz"
    assert cli.main(["network", str(path), "--box", "4", "4", "4", "--pbc", "--nu", "0.3", "--quiet"]) == 0
    network = Network.load(path)
    assert network.periodic and len(network) > 100
    with np.load(path) as data:
        assert float(data["D"]) == pytest.approx(0.2307692307, rel=1e-6)
    exits_with_usage_error(capsys, ["network", str(path)], "exists; pass --overwrite")
    assert cli.main(["elastic", str(path), "--affine", "--quiet"]) == 0
    lattice = tmp_path / "l.npz"
    assert cli.main(["network", str(lattice), "--kind", "lattice", "--shape", "5", "5", "5", "--quiet"]) == 0
    assert len(Network.load(lattice)) == 125 and not Network.load(lattice).periodic
    exits_with_usage_error(capsys, ["network", str(tmp_path / "t.npz"), "--kind", "lattice", "--shape", "3", "3", "3"],
                           "box (3.0, 3.0, 3.0) has no bulk")
    exits_with_usage_error(capsys, ["network", str(tmp_path / "x.traj")], "ending in .npz")


def test_spring_files_from_a_scene(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = cli.main(["run", CUBE,
                     "--outputs", "spring_forces,spring_lammps,spring_vtk", "--set", "network.box=[4, 4, 4]",
                     "--json", "r.json", "--quiet"])
    assert code == 0
    metrics = _json("r.json")["metrics"]
    springs = metrics["spring_forces"]["springs"]
    assert 0 < metrics["spring_forces"]["springs_written"] < springs  # a slab, not every midpoint
    assert len(read("cube_springs.xyz")) == metrics["spring_forces"]["springs_written"]
    data = read("cube_springs.data", format="lammps-data", atom_style="bond")
    assert len(data) == metrics["spring_vtk"]["points"]
    with open("cube_springs.dump") as handle:
        assert f"ITEM: NUMBER OF BONDS\n{springs}\n" in handle.read()
    with open("cube_springs.vtp") as handle:
        assert f'NumberOfLines="{springs}"' in handle.read()


def test_sweep_points_are_reported_as_they_finish():
    from ase_msm.scenes.paper import cube, swept
    from ase_msm.scenes.sweep import run_sweep

    raw, scene = swept(cube(outputs=("kl_score",)), {"network.seed": [1, 2, 3]})
    raw["network"]["box"] = [3.0, 3.0, 3.0]
    scene = scene_from_dict(raw)
    seen = []  # on_done runs in this process as each point arrives (before run_sweep returns)
    results = run_sweep(raw, scene, on_done=lambda point, report: seen.append((point.values, report["scene"])))
    assert [values for values, _ in seen] == [{"network.seed": s} for s in (1, 2, 3)] and len(results) == 3


def test_stars_mark_only_headline_fronts():
    rng = np.random.default_rng(1)
    rows = [dict(t_cube=t, t_block=t, **{name: float(v) for (name, *_), v in zip(MEASURES, rng.random(len(MEASURES)))})
            for t in rng.random(16)]
    mark_fronts(rows)
    from ase_msm.cli.tables import format_table

    for row in rows:
        row.update(variant="k const", cutoff=0.885, radius=1.5, solver="newton", fmax=1e-8, nu=0.25, t_total=1.0)
    starred = [line for line in format_table(rows).splitlines()[1:] if line.startswith("*")]
    on_headline = [r for r in rows if set(r["front"]) & set(HEADLINE)]
    assert len(starred) == len(on_headline) < len([r for r in rows if r["front"]])


@pytest.mark.parametrize("argv, count", [(["young", "--sweep", "--plan"], "all 28"),
                                         (["variants", "--plan", "--seeds", "1", "2"], "all 8"),
                                         (["cube", "--plan", "--seeds", "1", "2"], "all 4")])
def test_paper_commands_plan_and_run_nothing(capsys, argv, count):
    from ase_msm.base.counters import COUNTS

    before = dict(COUNTS)
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert count in text and "peak memory" in text and "wall time" in text
    assert dict(COUNTS) == before
