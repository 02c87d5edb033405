"""ASE finds ase_msm through its public plugin interface, in fresh processes.

The entry points come from pyproject.toml: the test writes them into a dist-info
directory placed first on PYTHONPATH (importlib.metadata keeps the first distribution of
a name), so it checks this source tree's declarations whatever version is installed.
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ase_msm import random_network

tomllib = pytest.importorskip("tomllib")
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    site = tmp_path_factory.mktemp("site")
    dist = site / f"ase_msm-{project['version']}.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: ase_msm\nVersion: {project['version']}\n"
                                   f"Summary: {project['description']}\n")
    lines = []
    for group, points in project["entry-points"].items():
        lines += [f"[{group}]"] + [f"{name} = {target}" for name, target in points.items()] + [""]
    (dist / "entry_points.txt").write_text("\n".join(lines))
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(ROOT)]))


@pytest.fixture(scope="module")
def network_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("net") / "net.npz"
    network = random_network(box=(3.0, 3.0, 3.0), seed=5)
    network.save(path, D=0.2)
    return network, path


def run(env, *args):
    return subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True, check=True,
                          cwd=ROOT / "tests").stdout


def test_ase_reads_lists_and_converts_network_files(env, network_file, tmp_path):
    network, path = network_file
    traj = tmp_path / "net.traj"
    script = f"""
import sys
import ase.io
assert "ase_msm.calculator" not in sys.modules and "numba" not in sys.modules, "the io hook must stay light"
from ase.calculators.calculator import get_calculator_class
atoms = ase.io.read({str(path)!r})
cls = get_calculator_class("msm")
assert type(atoms.calc) is cls and cls.__module__ == "ase_msm.calculator", cls
assert atoms.calc.D == 0.2 and len(atoms.calc.springs) == {len(network.springs)}
assert abs(atoms.get_forces()).max() < 1e-12  # the saved rest state
from ase.gui.images import Images
images = Images()
images.read([{str(path)!r}])
print("read", len(atoms), len(images))
from ase.cli.main import main
main(args=["convert", {str(path)!r}, {str(traj)!r}])
main(args=["info", "--plugins"])
"""
    out = run(env, "-c", script)
    assert out.splitlines()[0].split() == ["read", str(len(network)), "1"]
    listing = out[out.index("ase_msm"):]  # ASE lists the package with the format it provides
    assert "IOFormatPlugin" in listing.split("\n\n\n")[0] and "msm-network" in listing
    from ase.io import read

    frame = read(traj)
    assert len(frame) == len(network) and (frame.positions == network.positions).all()
    assert len(frame.constraints[0].index) == int((~network.inner).sum())
