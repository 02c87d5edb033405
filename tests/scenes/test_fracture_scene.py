"""The fracture output: its [fracture] section's errors, its files, history and database row."""
import json
import os

import numpy as np
import pytest
from ase.db import connect
from ase.io import read

from ase_msm.analysis.fracture.history import read_history
from ase_msm.cli import main
from ase_msm.scenes import SceneError, run_scene, scene_from_dict

TINY = dict(name="bar", outputs=["fracture"], network=dict(box=[5.0, 3.0, 2.0], seed=2), files=dict(prefix="bar"),
            fracture=dict(notch_depth=0.3, notch_angle=20.0, strength=0.01, width=0.5, drop_fraction=0.05, frames=20))


@pytest.mark.parametrize("section, message", [
    (dict(distribution="gauss"), 'fracture.distribution = "gauss": allowed values: constant, uniform, weibull'),
    (dict(protocol="random"), 'fracture.protocol = "random": allowed values: weakest, all'),
    (dict(strength=0.0), "fracture.strength = 0.0: must be > 0"),
    (dict(strength=float("nan")), "fracture.strength = nan: must be a number"),
    (dict(width=2.0), r"fracture.width = 2.0: must lie in \[0.0, 2.0\)"),
    (dict(notch_depth=1.0), r"fracture.notch_depth = 1.0: must lie in \[0.0, 1.0\)"),
    (dict(max_breaks=-1), "fracture.max_breaks = -1: must be >= 0"),
    (dict(pull="compression"), 'fracture.pull = "compression": this load cannot break anything'),
    (dict(budget=3), "fracture.budget = 3: unknown key"),
])
def test_fracture_section_errors_name_the_key(section, message):
    with pytest.raises(SceneError, match=message):
        scene_from_dict(dict(TINY, fracture=section))


def test_fracture_on_a_periodic_network_is_refused():
    with pytest.raises(SceneError, match="network.pbc = true: the fracture output pulls the body"):
        scene_from_dict(dict(TINY, network=dict(box=[5.0, 5.0, 5.0], pbc=True)))


def test_the_fracture_output_writes_its_files_and_row(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scene = scene_from_dict(TINY)
    report = run_scene(scene)
    m = report["metrics"]["fracture"]
    assert m["status"] in ("separated", "load_dropped") and m["breaks"] > 10
    assert m["peak_load"] > 0 and m["work"] > 0 and -1.0 <= m["anisotropy"] <= 1.0
    assert all(os.path.getsize(p) > 0 for p in m["files"])
    rows = read_history("bar_breaks.csv")
    assert len(rows) == m["breaks"] + m["removed"]
    saved = json.load(open("bar_breaks.json"))
    assert saved["history"]["spring"] == [r["spring"] for r in rows] and saved["status"] == m["status"]
    frames = read("bar_damage.extxyz", index=":")
    assert len(frames) == m["frames"] and np.isclose(frames[-1].arrays["damage"].max(), max(
        f.arrays["damage"].max() for f in frames))
    assert "break_order" in open("bar_broken.vtp").read()
    # OVITO's pair: the data file's bonds are the table's springs, the dump's rows their break order
    data = read("bar_broken.data", format="lammps-data", atom_style="bond")
    assert len(data) == len(frames[-1])
    lines = open("bar_broken.dump").read().splitlines()
    assert lines[lines.index("ITEM: NUMBER OF BONDS") + 1] == str(m["springs"])
    header = lines.index("ITEM: BONDS index btype batom1 batom2 break_order broken")
    dump = np.loadtxt(lines[header + 1:])
    order, broken = dump[:, 4], dump[:, 5]
    assert len(dump) == m["springs"] and broken.sum() == len(rows) == (order >= 0).sum()
    assert sorted(order[order >= 0].astype(int).tolist()) == list(range(len(rows)))
    with pytest.raises(FileExistsError, match="bar_breaks.csv exists"):
        run_scene(scene)  # nothing is overwritten unasked, and the check comes before the work


def test_the_cli_run_puts_the_history_in_the_row(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "bar.toml"
    path.write_text(scene_from_dict(dict(TINY, fracture=dict(TINY["fracture"], max_breaks=8))).to_toml())
    assert main(["run", str(path), "--db", "bar.db", "--json", "bar.json"]) == 0
    row = next(connect("bar.db").select())
    arrays = row.data["arrays"]
    assert row.fracture_status == "budget" and row.fracture_breaks == 8
    assert arrays["fracture_history_spring"].size >= 8 and arrays["fracture_threshold_p"].size == row.fracture_springs
    with pytest.raises(SystemExit) as exit_info:
        main(["run", str(path), "--set", "fracture.protocol=random"])
    assert exit_info.value.code == 2


def test_an_interrupted_scene_keeps_its_history_in_file_and_row(tmp_path, monkeypatch):
    import ase_msm.analysis.fracture.driver as driver

    monkeypatch.chdir(tmp_path)
    original, calls = driver.FractureRun.relax, []

    def relax(self, u):
        calls.append(u)
        if len(calls) == 6:
            raise KeyboardInterrupt  # Ctrl-C in the middle of a relaxation
        return original(self, u)

    monkeypatch.setattr(driver.FractureRun, "relax", relax)
    path = tmp_path / "bar.toml"
    path.write_text(scene_from_dict(TINY).to_toml())
    assert main(["run", str(path), "--db", "bar.db"]) == 0
    row = next(connect("bar.db").select())
    assert row.fracture_status == "interrupted"
    rows = read_history("bar_breaks.csv")
    assert 0 < len(rows) == row.data["arrays"]["fracture_history_spring"].size


def test_a_turned_lattice_breaks_along_its_own_axes(tmp_path, monkeypatch):
    """network.angle turns the lattice and the measures' axes with it: the broken springs of a
    lattice turned by 22.5 degrees are its (turned) directions, A = 1.  A periodic turned
    lattice is refused."""
    monkeypatch.chdir(tmp_path)
    lattice = dict(TINY, network=dict(kind="lattice", shape=[10, 6, 4], spacing=0.5, box=[5.0, 3.0, 2.0],
                                      angle=22.5), fracture=dict(TINY["fracture"], max_breaks=15, frames=0))
    m = run_scene(scene_from_dict(lattice))["metrics"]["fracture"]
    assert m["breaks"] >= 3 and m["anisotropy"] == pytest.approx(1.0)
    with pytest.raises(SceneError, match="network.angle = 22.5: a rotated lattice does not tile its box"):
        scene_from_dict(dict(lattice, outputs=["kl_score"], network=dict(lattice["network"], pbc=True)))
