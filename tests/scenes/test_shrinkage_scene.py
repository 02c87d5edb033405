"""The shrinkage output: its [shrinkage] section's errors, its files, history, plan and database row."""
import json
import os

import numpy as np
import pytest
from ase.db import connect
from ase.io import read

from ase_msm.analysis.fracture.history import read_history
from ase_msm.cli import main
from ase_msm.scenes import SceneError, run_scene, scene_from_dict
from ase_msm.scenes.plan import estimate

TINY = dict(name="film", outputs=["shrinkage"], network=dict(box=[6.0, 3.0, 2.0], seed=2), files=dict(prefix="film"),
            fracture=dict(strength=0.01, width=0.1, frames=20), shrinkage=dict(strain=0.011, steps=8))


@pytest.mark.parametrize("section, message", [
    (dict(strain=0.5), r"shrinkage.strain = 0.5: must lie in \[0.0, 0.5\)"),
    (dict(strain=0.0), "shrinkage.strain = 0.0: must be > 0"),
    (dict(steps=2.5), "shrinkage.steps = 2.5: must be an integer"),
    (dict(front_width=-1.0), "shrinkage.front_width = -1.0: must be > 0"),
    (dict(substrate=float("nan")), "shrinkage.substrate = nan: must be a number"),
])
def test_shrinkage_section_errors_name_the_key(section, message):
    with pytest.raises(SceneError, match=message):
        scene_from_dict(dict(TINY, shrinkage=section))


def test_shrinkage_on_a_periodic_network_is_refused():
    with pytest.raises(SceneError, match="network.pbc = true: the shrinkage output holds a slab on its substrate"):
        scene_from_dict(dict(TINY, network=dict(box=[5.0, 5.0, 5.0], pbc=True)))


def test_the_shrinkage_output_writes_its_files_and_row(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scene = scene_from_dict(TINY)
    assert dict(estimate(scene))["shrinkage"] > 0  # planned, and only the effects it needs
    assert [name for name, _ in estimate(scene)] == ["network", "stiffness", "shrinkage"]
    m = run_scene(scene)["metrics"]["shrinkage"]
    assert m["status"] == "dried" and m["breaks"] > 10 and m["max_ratio"] >= 1.0
    assert m["crack_count"] >= 1 and len(m["front_x"]) == len(m["crack_counts"]) == 8
    assert np.all(np.diff(m["breaks_x"]) >= 0) and m["breaks_x"][-1] == m["breaks"]
    assert all(os.path.getsize(p) > 0 for p in m["files"])
    rows = read_history("film_shrinkage.csv")
    assert len(rows) == m["breaks"] + m["removed"]
    assert all(0 < r["control"] <= 7.0 for r in rows)  # the front position
    saved = json.load(open("film_shrinkage.json"))
    assert saved["history"]["spring"] == [r["spring"] for r in rows] and saved["crack_counts"] == m["crack_counts"]
    assert open("film_pattern.png", "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    frames = read("film_shrinkage.extxyz", index=":")
    assert len(frames) == m["frames"] and "damage" in frames[-1].arrays
    assert "break_order" in open("film_shrinkage.vtp").read()
    with pytest.raises(FileExistsError, match="film_shrinkage.csv exists"):
        run_scene(scene)


def test_the_cli_run_puts_the_shrinkage_history_in_the_row(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "film.toml"
    path.write_text(scene_from_dict(dict(TINY, fracture=dict(TINY["fracture"], max_breaks=6))).to_toml())
    assert main(["run", str(path), "--db", "film.db"]) == 0
    row = next(connect("film.db").select())
    assert row.shrinkage_status == "budget" and row.shrinkage_breaks == 6
    assert row.data["arrays"]["shrinkage_history_spring"].size >= 6
    with pytest.raises(SystemExit) as exit_info:
        main(["run", str(path), "--set", "shrinkage.strain=0.7"])
    assert exit_info.value.code == 2


def test_an_interrupted_shrinkage_keeps_its_history_in_file_and_row(tmp_path, monkeypatch):
    import ase_msm.analysis.fracture.shrinkage as shrinkage

    monkeypatch.chdir(tmp_path)
    original, calls = shrinkage.ShrinkageRun.relax_free, []

    def relax_free(self):
        calls.append(1)
        if len(calls) == 12:
            raise KeyboardInterrupt  # Ctrl-C in the middle of a relaxation
        return original(self)

    monkeypatch.setattr(shrinkage.ShrinkageRun, "relax_free", relax_free)
    path = tmp_path / "film.toml"
    path.write_text(scene_from_dict(TINY).to_toml())
    assert main(["run", str(path), "--db", "film.db"]) == 0
    row = next(connect("film.db").select())
    assert row.shrinkage_status == "interrupted"
    rows = read_history("film_shrinkage.csv")
    assert 0 < len(rows) == row.data["arrays"]["shrinkage_history_spring"].size == row.shrinkage_breaks
