"""The execution seam: the same numbers under every executor, rows as points arrive, --resume,
failures recorded and named, a killed worker's task retried, a worker over its memory limit
named, --workers without dask an argparse error."""
import json
import os
import sys

import pytest
from ase.db import connect
from ase.io import read

import ase_msm.scenes.run as scene_run
from ase_msm.base.counters import COUNTS
from ase_msm.cli import main
from ase_msm.cli.progress import Progress
from ase_msm.scenes import load_scene, scene_from_dict
from ase_msm.scenes.executor import Serial, group_points, scene_key
from ase_msm.scenes.sweep import sweep_grid

SWEEP = dict(name="small", outputs=["bulk_stress", "kl_score"], network=dict(box=[4.0, 4.0, 4.0], seed=5),
             files=dict(prefix="small"), sweep={"network.seed": [5, 6], "stiffness.variant": ["k const", "kL-tune"]},
             stiffness=dict(options=dict(max_iter=5)))


@pytest.fixture(scope="module")
def cluster():
    """One LocalCluster of two single-threaded workers (1 GB each) for the Dask tests: starting
    one and importing ase_msm in its workers is most of their time."""
    pytest.importorskip("distributed")
    from ase_msm.scenes.cluster import DaskExecutor

    with DaskExecutor(workers=2, memory_limit="1GB") as executor:
        executor.client.run(lambda: __import__("ase_msm.scenes.run"))
        yield executor


def scene_file(tmp_path, **changes):
    path = tmp_path / "s.toml"
    path.write_text(scene_from_dict({**SWEEP, **changes}).to_toml())
    return str(path)


def without_times(text):
    """Printed reports less the lines that hold times (effects, totals) and the log lines, one
    block per report, in the order of their names (a cluster prints them as they arrive)."""
    skipped = ("effects:", "total", "small[", "wrote")
    reports = []
    for line in text.splitlines():
        if line.startswith("== "):
            reports.append([])
        if reports and not line.lstrip().startswith(skipped):
            reports[-1].append(line)
    return sorted(reports)


def test_scene_key_is_stable_and_tells_scenes_apart(tmp_path):
    raw, scene = load_scene(scene_file(tmp_path))
    points = sweep_grid(raw, scene)
    again = sweep_grid(*load_scene(scene_file(tmp_path)))  # a TOML round trip: the same keys
    assert [p.key for p in points] == [p.key for p in again] and len({p.key for p in points}) == 4
    assert scene_key(points[0].scene) == points[0].key and len(points[0].key) == 16
    # grouped by network: the two variants of each seed share one group (and its cache)
    assert [[p.values for p in g] for g in group_points(points)] == [
        [{"network.seed": 5, "stiffness.variant": "k const"}, {"network.seed": 5, "stiffness.variant": "kL-tune"}],
        [{"network.seed": 6, "stiffness.variant": "k const"}, {"network.seed": 6, "stiffness.variant": "kL-tune"}]]


def test_serial_and_two_workers_print_the_same_numbers(tmp_path, monkeypatch, capsys, cluster):
    """The same sweep in this process and on the two workers (``--scheduler``: the LocalCluster
    that ``--workers 2`` starts): the same printed digits, JSON metrics, database rows and
    trajectories (which the workers send back and the client writes)."""
    path = scene_file(tmp_path, outputs=["bulk_stress", "kl_score", "trajectory"])
    for name in ("serial", "dask"):
        os.mkdir(tmp_path / name)
    monkeypatch.chdir(tmp_path / "serial")
    assert main(["run", path, "--json", "r.json", "--db", "r.db"]) == 0
    serial = capsys.readouterr().out
    monkeypatch.chdir(tmp_path / "dask")
    assert main(["run", path, "--json", "r.json", "--db", "r.db", "--scheduler", cluster.client.scheduler.address]) == 0
    captured = capsys.readouterr()
    assert "Dask cluster of 2 worker(s), dashboard http://" in captured.err
    assert without_times(serial) == without_times(captured.out)  # the reports, log lines aside
    assert sum(line.startswith("small[") for line in captured.out.splitlines()) > 4  # the workers' log lines came
    a, b = (json.load(open(tmp_path / name / "r.json")) for name in ("serial", "dask"))
    assert [r["metrics"] for r in a] == [r["metrics"] for r in b]  # every digit, the files' names included
    assert [list(r["cached"]) for r in a] == [list(r["cached"]) for r in b]  # the same sharing
    rows = [{row.scene_key: row.bulk_stress_ratio for row in connect(tmp_path / name / "r.db").select()}
            for name in ("serial", "dask")]
    assert rows[0] == rows[1] and len(rows[0]) == 4
    trajectories = sorted(os.listdir(tmp_path / "serial"))
    assert trajectories == sorted(os.listdir(tmp_path / "dask")) and len([t for t in trajectories
                                                                           if t.endswith(".traj")]) == 4
    for name in trajectories:
        if name.endswith(".traj"):
            frames = [read(tmp_path / run / name, ":") for run in ("serial", "dask")]
            assert all((x.positions == y.positions).all() for x, y in zip(*frames)) and len(frames[1]) == 2


def test_a_point_that_raises_is_recorded_and_named(tmp_path, monkeypatch, capsys):
    """max_iter = -1: the tuning refuses it (SceneError) at one point; the other points run,
    the failure has its row, and the command exits 1 naming it."""
    monkeypatch.chdir(tmp_path)
    path = scene_file(tmp_path, sweep={"stiffness.options.max_iter": [5, -1]}, stiffness=dict(variant="kL-tune"))
    assert main(["run", path, "--quiet", "--db", "r.db"]) == 1
    err = capsys.readouterr().err
    assert "small[stiffness.options.max_iter=-1]: failed: SceneError" in err and "max_iter=-1" in err
    assert "1 point(s) failed: small[stiffness.options.max_iter=-1]" in err
    rows = list(connect("r.db").select())
    assert len(rows) == 2 and sum("failed" in row for row in rows) == 1
    assert [row.failed for row in rows if "failed" in row][0].startswith("SceneError: stiffness.variant")


def test_an_interrupted_run_keeps_its_rows_and_resume_runs_the_rest(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    path = scene_file(tmp_path)
    original = scene_run.run_scene
    calls = []

    def interrupted(scene, *args, **kwargs):  # Ctrl-C during the third point
        calls.append(scene.name)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return original(scene, *args, **kwargs)
    monkeypatch.setattr(scene_run, "run_scene", interrupted)
    assert main(["run", path, "--quiet", "--db", "r.db"]) == 130
    kept = {row.scene_key for row in connect("r.db").select()}
    assert len(kept) == 2  # each finished point's row, written when it arrived
    monkeypatch.setattr(scene_run, "run_scene", original)
    networks = COUNTS["network"]
    with pytest.raises(SystemExit) as stop:
        main(["run", path, "--quiet", "--resume"])
    assert stop.value.code == 2 and "--resume skips the points already in the database: give it with --db" in \
        capsys.readouterr().err
    assert main(["run", path, "--db", "r.db", "--resume", "--json", "rest.json"]) == 0
    assert "2 point(s) already in r.db, not run" in capsys.readouterr().err
    assert COUNTS["network"] - networks == 1  # the third and fourth points: one network (seed 6)
    rows = list(connect("r.db").select())
    assert len(rows) == 4 and len({row.scene_key for row in rows}) == 4 and kept < {row.scene_key for row in rows}
    assert main(["run", path, "--quiet", "--db", "r.db", "--resume"]) == 0 and len(connect("r.db")) == 4


def test_workers_without_dask_say_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed raises ImportError
    with pytest.raises(SystemExit) as stop:
        main(["run", scene_file(tmp_path), "--workers", "2"])
    assert stop.value.code == 2
    assert "pip install 'ase_msm[distributed]'" in capsys.readouterr().err


def test_a_memory_limit_that_is_not_a_size_is_an_argparse_error(tmp_path, capsys):
    pytest.importorskip("distributed")
    with pytest.raises(SystemExit) as stop:
        main(["run", scene_file(tmp_path), "--workers", "2", "--worker-memory", "lots"])
    assert stop.value.code == 2 and "--worker-memory 'lots': not a size such as 2GB" in capsys.readouterr().err


def test_progress_shows_done_total_elapsed_and_eta(capsys):
    import io

    out = io.StringIO()
    with Progress(4, "sweep", stream=out, force=True) as progress:
        progress.advance(note="a")
        progress.advance(2)
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("sweep: 1/4, ") and "ETA" in lines[0] and lines[0].endswith(", a")
    assert lines[1].startswith("sweep: 3/4")
    silent = io.StringIO()  # not a terminal, not forced; or quiet
    Progress(2, "x", stream=silent).advance()
    Progress(2, "x", stream=out, force=True, quiet=True).advance()
    assert silent.getvalue() == "" and len(out.getvalue().splitlines()) == 2


def test_a_killed_worker_is_replaced_and_its_task_retried(tmp_path, cluster):
    """os.kill from the task on its first attempt: the nanny restarts the worker, the scheduler
    runs the task again, and every point arrives with the serial run's numbers."""
    from ase_msm.scenes.cluster import run_group_remote

    raw, scene = load_scene(scene_file(tmp_path))
    groups = group_points(sweep_grid(raw, scene))
    marker = str(tmp_path / "killed")

    def dies_once(scenes):
        import os as os_
        import signal

        if scenes[0].network.seed == 6 and not os_.path.exists(marker):
            open(marker, "w").close()
            os_.kill(os_.getpid(), signal.SIGKILL)
        return run_group_remote(scenes)

    serial = {}
    Serial().run(groups, lambda point, report: serial.setdefault(point.key, report["metrics"]))
    results = {}
    cluster.map(dies_once, [[p.scene for p in g] for g in groups],
                lambda scenes, reports: results.update({scene_key(s): r for s, r in zip(scenes, reports)}))
    assert os.path.exists(marker)  # the worker was killed
    assert {k: r["metrics"] for k, r in results.items()} == serial


def test_a_worker_over_its_memory_limit_is_a_named_failure(cluster, monkeypatch):
    """A task that holds 1.3 GB on a 1 GB worker: the nanny restarts the worker; with no retries
    allowed the task fails at once, named as over the memory limit (not a hang)."""
    import numpy as np

    def hog(_):
        import time

        block = np.ones(1_000_000_000 // 8)  # 1 GB more than the 0.3 GB of an idle worker
        time.sleep(30)
        return block.size

    monkeypatch.setattr(cluster.cluster.scheduler, "allowed_failures", 0)  # distributed.scheduler.allowed-failures
    outcome = []
    cluster.map(hog, [0], lambda item, result: outcome.append(cluster.failure(result)))
    assert len(outcome) == 1 and "over its memory limit (1GB per worker" in outcome[0]


def test_a_worker_shares_a_network_between_consecutive_groups_and_keeps_glibc_defaults(tmp_path, cluster):
    """Two tasks on one network on one worker: the second takes the network (and the variant's
    stiffness) from the first, as the serial executor does; another network replaces it (one
    network held per worker), and the end of an executor's run drops it.  The workers' environment is pinned and has no
    MALLOC_TRIM_THRESHOLD_ (distributed's default 65536 made each scene 1.2-1.3x slower)."""
    from ase_msm.scenes.cluster import run_group_remote

    raw, scene = load_scene(scene_file(tmp_path))
    seed5, seed6 = ([p.scene] for p in sweep_grid(raw, scene)[::2])  # k const, seeds 5 and 6
    worker = sorted(cluster.client.scheduler_info()["workers"])[0]

    def cached(scenes):
        report = cluster.client.submit(run_group_remote, scenes, False, workers=[worker], pure=False).result()[0]
        return sorted(report["cached"])

    cached(seed6)  # whatever the worker ran before: now seed 6 is its last network
    assert cached(seed5) == []
    assert cached(seed5) == ["network", "relax", "stiffness"]  # the same scene again: all it shares
    assert "network" not in cached(seed6) and "network" not in cached(seed5)
    cluster.run(group_points(sweep_grid(raw, scene))[:1], lambda point, report: None)  # a run drops them at its end
    held = cluster.client.run(lambda: __import__("ase_msm.scenes.cluster", fromlist=["_LAST"])._LAST["network"])
    assert set(held.values()) == {None}
    environ = cluster.client.run(lambda: {k: os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_", "OMP_NUM_THREADS")})
    assert all(e == {"MALLOC_TRIM_THRESHOLD_": None, "OMP_NUM_THREADS": "1"} for e in environ.values())
