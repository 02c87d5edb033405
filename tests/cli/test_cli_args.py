"""The CLI checks every physical argument at parse time and never leaves a partial file."""
import os

import pytest
from ase.db import connect
from ase.io import read
from ase.io.trajectory import TrajectoryWriter
from conftest import exits_with_usage_error

from ase_msm import cli, random_network, results
from ase_msm.cli import paper_commands as paper


@pytest.mark.parametrize("argv, message", [
    (["cube", "--nu", "0.7"], "nu=0.7 is outside the open interval (-1.0, 0.5)"),
    (["cube", "--nu", "-1"], "nu=-1 is outside"),
    (["cube", "--K", "-1"], "--K: -1 must be > 0"),
    (["cube", "--K", "nan"], "'nan' is not a finite number"),
    (["cube", "--strain", "0"], "strain=0 must be non-zero"),
    (["cube", "--seeds", "1", "x"], "seed 'x' is not an integer"),
    (["young", "--nu", "0.6"], "nu=0.6 is outside"),
    (["young", "--strain", "-1.5"], "strain=-1.5 must be non-zero and inside (-1, 1)"),
    (["demo", "--fmax", "-1"], "--fmax: -1 must be > 0"),
    (["demo", "--fmax", "0"], "--fmax: 0 must be > 0"),
    (["cube", "--fmax", "1e-20"], "--fmax: 1e-20 is below 1e-14 eV/Å: round-off keeps the forces above it"),
    (["demo", "--seed", "-3"], "seed -3 must lie in [0, 2^32)"),
    (["demo", "--output", "no/such/folder/c.traj"], "does not exist"),
    (["cube", "--db", "no/such/folder/r.db"], "does not exist"),
    (["network", "x.npz", "--kind", "lattice", "--angle", "nan"], "argument --angle: 'nan' is not a finite number"),
    (["network", "x.npz", "--kind", "lattice", "--angle", "10", "--pbc"],
     "network.angle = 10.0: a rotated lattice does not tile its box: it is free only"),
])
def test_bad_arguments_are_usage_errors(capsys, argv, message):
    exits_with_usage_error(capsys, argv, message)


def test_db_must_be_a_database(capsys, tmp_path):
    exits_with_usage_error(capsys, ["cube", "--db", str(tmp_path / "r.txt")], "use a .db (SQLite) or .json file")
    (tmp_path / "junk.db").write_bytes(b"not sqlite at all" * 100)
    exits_with_usage_error(capsys, ["cube", "--db", str(tmp_path / "junk.db")], "is not an ase.db database")


def test_every_option_has_help_with_its_default():
    parser = cli.build_parser()
    for name, sub in parser._subparsers._group_actions[0].choices.items():
        text = sub.format_help()
        assert "--quiet" in text and ("--db" in text) == (name != "network"), name  # network: no state to store
        for action in sub._actions:
            if action.option_strings and action.dest != "help":
                assert action.help, (name, action.dest)
        assert "(default: " in text, name
        assert "%%" not in text, name  # the description is printed as written, not %-formatted
    assert "(default: 1e-06)" in parser._subparsers._group_actions[0].choices["demo"].format_help()
    writes = {"demo": "--overwrite", "variants": "--overwrite", "young": "--overwrite"}
    for name, option in writes.items():
        assert option in parser._subparsers._group_actions[0].choices[name].format_help()


def test_existing_output_needs_overwrite(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for argv in (["demo"], ["variants"], ["young", "--sweep"]):
        target = {"demo": "cube.traj", "variants": "variants.png", "young": "young_sweep.png"}[argv[0]]
        (tmp_path / target).write_bytes(b"precious")
        exits_with_usage_error(capsys, argv, f"{target} exists; pass --overwrite")
        assert (tmp_path / target).read_bytes() == b"precious"


def small_demo(monkeypatch, box=3.0, seed=1):
    """The demo's scene on a small cube (the paper cube takes longer; same code path)."""
    original = paper.demo_scene

    def scene(*args):
        small = original(*args)
        small.network.box, small.network.seed = [box] * 3, seed
        return small
    monkeypatch.setattr(paper, "demo_scene", scene)


def test_failed_or_interrupted_run_leaves_no_file(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    small_demo(monkeypatch)

    def breaks(error):
        def write(self, atoms=None, **kwargs):
            self.backend.fd.write(b"half a frame")
            raise error
        return write

    monkeypatch.setattr(TrajectoryWriter, "write", breaks(RuntimeError("disk full")))
    with pytest.raises(RuntimeError):
        cli.main(["demo", "--quiet", "--output", "c.traj"])
    assert os.listdir(tmp_path) == []  # neither c.traj nor the temporary file
    monkeypatch.setattr(TrajectoryWriter, "write", breaks(KeyboardInterrupt()))
    capsys.readouterr()
    assert cli.main(["demo", "--quiet", "--output", "c.traj"]) == 130  # Ctrl-C: one line, exit 130
    assert capsys.readouterr().err.strip() == "ase-msm demo: interrupted"
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("argv", [
    ["demo", "--output", "{folder}", "--overwrite"], ["demo", "--output", "."],
    ["variants", "--plot", "{folder}", "--overwrite"], ["young", "--sweep", "--plot", "{folder}"],
    ["cube", "--db", "{folder}"], ["cube", "--db", "{folder}.db"],
])
def test_a_folder_is_refused_at_parse_time(capsys, tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out.db").mkdir()
    argv = [arg.format(folder="out") for arg in argv]
    exits_with_usage_error(capsys, argv, "is a folder; give a file name")
    assert sorted(os.listdir(tmp_path)) == ["out", "out.db"] and os.listdir(tmp_path / "out") == []


@pytest.mark.parametrize("argv, allowed", [
    (["demo", "--output", "out.xyz"], ".traj"),
    (["demo", "--output", "out"], ".traj"),
    (["variants", "--plot", "bars.txt"], ".png"),
    (["young", "--sweep", "--plot", "sweep.traj"], ".pdf"),
])
def test_output_extension_must_be_one_ase_msm_writes(capsys, tmp_path, monkeypatch, argv, allowed):
    monkeypatch.chdir(tmp_path)
    err = exits_with_usage_error(capsys, argv, "cannot write that format here; use a name ending in")
    assert allowed in err and os.listdir(tmp_path) == []


def test_the_extensions_offered_are_written(tmp_path):
    """Every extension the --plot check allows is one matplotlib's savefig writes; --output's is a Trajectory."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ase.io.formats import filetype

    from ase_msm.cli.args import TRAJECTORY_EXTENSIONS, plot_extensions
    figure = plt.figure(figsize=(1, 1))
    for ext in (".png", ".pdf", ".svg", ".jpg"):
        assert ext in plot_extensions()
        figure.savefig(tmp_path / f"f{ext}")
    plt.close(figure)
    from ase import Atoms

    from ase_msm.base.atomic import write_frames
    write_frames(tmp_path / f"c{TRAJECTORY_EXTENSIONS[0]}", [Atoms("X")])
    assert filetype(str(tmp_path / "c.traj")) == "traj"


def test_demo_quiet_writes_trajectory_and_database(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    small_demo(monkeypatch, box=4.0, seed=2)
    assert cli.main(["demo", "--quiet", "--fmax", "1e-3", "--db", "r.db"]) == 0
    assert capsys.readouterr().out == ""
    frames = read("cube.traj", ":")
    assert len(frames) >= 2
    assert [row.variant for row in connect("r.db").select()] == ["k const"]
    network, springs, atoms = results.read_row("r.db", scene="demo")
    assert len(network) == len(frames[-1]) and (atoms.positions == frames[-1].positions).all()
    assert abs(atoms.get_forces()).max() < 1e-3 * 1.01
    assert cli.main(["demo", "--quiet", "--fmax", "1e-3", "--overwrite", "--db", "r.db"]) == 0
    assert len(connect("r.db")) == 2  # a database collects rows


def test_cube_writes_one_row_per_state(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    original = paper.cube

    def cube(*args, **kwargs):  # the paper cube on a 5^3 box: the same code path, faster
        scene = original(*args, **kwargs)
        scene.network.box = [5.0] * 3
        return scene
    monkeypatch.setattr(paper, "cube", cube)
    small = {seed: random_network(box=(5.0, 5.0, 5.0), seed=seed) for seed in (1, 2)}
    assert cli.main(["cube", "--quiet", "--rules", "k", "kL", "--seeds", "1", "2", "--db", "r.db"]) == 0
    rows = list(connect("r.db").select(scene="cube"))
    # one row per state, written as each arrives (the points of one network run together)
    assert sorted((row.variant, row.seed) for row in rows) == [("k const", 1), ("k const", 2), ("kL const", 1),
                                                               ("kL const", 2)]
    assert len({row.scene_key for row in rows}) == 4
    assert all(row.converged and row.nodes == len(small[row.seed]) for row in rows)


def test_a_database_url_is_not_checked_as_a_file():
    """--db accepts a server URL (cli_args.database); the output check must not read it as a path."""
    import argparse

    from ase_msm.cli.args import check_outputs, database

    url = "postgresql://user@host/db"
    assert database(url) == url
    check_outputs(argparse.ArgumentParser(), argparse.Namespace(db=url, overwrite=False), "db")  # no SystemExit
