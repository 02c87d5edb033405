"""The benchmark scripts: each answers ``--help`` without running, and benchmarks/README.md lists it."""
import json
import os
import pathlib
import re
import subprocess
import sys

import pytest

BENCHMARKS = pathlib.Path(__file__).resolve().parent.parent / "benchmarks"
HELPERS = {"common.py", "lammps_setup.py"}  # imported by the scripts, not run
SCRIPTS = sorted(p for p in BENCHMARKS.glob("*.py") if p.name not in HELPERS)


# One child process runs every script as ``__main__`` with ``--help`` (runpy), so numpy, ASE and
# numba load once and not twenty times; an alarm stops a script that runs instead of answering.
DRIVER = r"""
import contextlib, io, json, runpy, signal, sys
sys.path.insert(0, sys.argv[1])
class Ran(Exception):
    pass
def alarm(*_):
    raise Ran()
signal.signal(signal.SIGALRM, alarm)
results = {}
for script in sys.argv[2:]:
    out, code = io.StringIO(), "no exit"
    sys.argv = [script, "--help"]
    signal.alarm(60)
    try:
        with contextlib.redirect_stdout(out):
            runpy.run_path(script, run_name="__main__")
    except SystemExit as stop:
        code = stop.code or 0
    except Ran:
        code = "ran for 60 s instead of printing its help"
    except Exception as error:
        code = f"{type(error).__name__}: {error}"
    finally:
        signal.alarm(0)
    results[script.rsplit("/", 1)[-1]] = (code, out.getvalue())
sys.__stdout__.write("\n" + json.dumps(results))
"""


def run_help(scripts):
    """{script name: (exit code, standard output)} of ``SCRIPT --help`` for each of ``scripts``."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(BENCHMARKS.parent), os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, "-c", DRIVER, str(BENCHMARKS), *map(str, scripts)], capture_output=True,
                          text=True, env=env, cwd=BENCHMARKS.parent, timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


@pytest.fixture(scope="module")
def helps():
    return run_help(SCRIPTS)


def test_the_driver_sees_a_script_that_ignores_help(tmp_path):
    (tmp_path / "runs.py").write_text('print("machine: busy")\n')
    (tmp_path / "helps.py").write_text("import argparse\nargparse.ArgumentParser().parse_args()\n")
    found = run_help([tmp_path / "runs.py", tmp_path / "helps.py"])
    assert found["runs.py"] == ["no exit", "machine: busy\n"]
    assert found["helps.py"][0] == 0 and found["helps.py"][1].startswith("usage: helps.py")


def test_there_are_benchmarks():
    assert len(SCRIPTS) >= 10, SCRIPTS


@pytest.mark.parametrize("name", [s.name for s in SCRIPTS])
def test_help_prints_usage_and_runs_nothing(helps, name):
    code, out = helps[name]
    assert code == 0, f"{name} --help: exit {code}"
    assert out.startswith(f"usage: {name}"), out[:200]
    assert "machine:" not in out  # every benchmark prints its machine line first when it runs


def test_every_script_is_in_the_readme():
    readme = (BENCHMARKS / "README.md").read_text()
    missing = [s.name for s in SCRIPTS if f"`{s.name}`" not in readme]
    assert not missing, f"benchmarks/README.md does not describe {missing}"
    stale = sorted({name for name in re.findall(r"`(\w+\.py)`", readme) if not (BENCHMARKS / name).exists()})
    assert not stale, f"benchmarks/README.md lists scripts that do not exist: {stale}"
