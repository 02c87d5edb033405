"""ASE finds ase_msm through its public plugin interface, in fresh processes.

The entry points come from pyproject.toml: the test writes them into a dist-info
directory placed first on PYTHONPATH (importlib.metadata keeps the first distribution of
a name), so it checks this source tree's declarations whatever version is installed.
"""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ase_msm import random_network

tomllib = pytest.importorskip("tomllib")
ROOT = Path(__file__).resolve().parents[2]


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


def plugin_section(out, package):
    """The block ``ase info --plugins`` prints for ``package``: from its header line
    ("<package> <version> — <summary>" over a rule of '=') to the next blank-line gap.
    Paths earlier in the output (a venv inside a checkout named like the package) do not match."""
    match = re.search(rf"^{re.escape(package)} \S+ \u2014 .*\n=+\n(.*?)(?:\n\n\n|\Z)", out, re.M | re.S)
    assert match, f"no plugin section for {package} in:\n{out}"
    return match.group(1)


def test_plugin_section_ignores_paths_named_like_the_package():
    out = ("python-3.11.7            /home/me/ase_msm/.venv/bin/python3\n"
           "ase_msm-0.1.0            /home/me/ase_msm/ase_msm\n\n\n"
           "ase 3.30.0 \u2014 Atomic Simulation Environment\n=====\n\nProvides:\n\n"
           "IOFormatPlugin\n--------------\ncif, xyz\n\n\n"
           "ase_msm 0.1.0 \u2014 Disordered mass-spring models\n=====\n\nProvides:\n\n"
           "IOFormatPlugin\n--------------\nmsm-network\n")
    section = plugin_section(out, "ase_msm")
    assert "msm-network" in section and "cif" not in section and "/home" not in section


def test_ase_reads_lists_and_converts_network_files(env, network_file, tmp_path):
    network, path = network_file
    traj = tmp_path / "net.traj"
    script = f"""
import sys
import ase.io
assert "ase_msm.kernel.calculator" not in sys.modules and "numba" not in sys.modules, "the io hook must stay light"
from ase.calculators.calculator import get_calculator_class
atoms = ase.io.read({str(path)!r})
cls = get_calculator_class("msm")
assert type(atoms.calc) is cls and cls.__module__ == "ase_msm.kernel.calculator", cls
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
    section = plugin_section(out, "ase_msm")  # ASE lists the package with the format it provides
    assert re.search(r"^IOFormatPlugin\n-+\n.*\bmsm-network\b", section, re.M), section
    from ase.io import read

    frame = read(traj)
    assert len(frame) == len(network) and (frame.positions == network.positions).all()
    assert len(frame.constraints[0].index) == int((~network.inner).sum())


def test_import_ase_msm_registers_the_calculator_without_numba(env):
    script = """
import sys
import ase_msm
assert "numba" not in sys.modules and "ase_msm.kernel.calculator" not in sys.modules, "import ase_msm must stay light"
from ase.calculators.calculator import get_calculator_class
from ase_msm.model.springs import SpringTable
cls = get_calculator_class("msm")
springs = SpringTable([[0, 1]], 2.0, [1.0])
calc = cls(springs, D=0.1)
from ase_msm.kernel.calculator import MSMCalculator
assert type(calc) is MSMCalculator and isinstance(calc, cls) and issubclass(MSMCalculator, cls)
assert cls.implemented_properties == MSMCalculator.implemented_properties
assert get_calculator_class("msm") is MSMCalculator  # the class replaced the stand-in
print("ok")
"""
    assert run(env, "-c", script).split() == ["ok"]
    light = run(env, "-c", "import sys, ase.io; from ase.calculators.calculator import get_calculator_class; "
                "print(get_calculator_class('msm').__name__, 'numba' in sys.modules)")
    assert light.split() == ["MSMCalculatorLoader", "False"]  # the io entry point alone registers the name
