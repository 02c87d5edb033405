"""examples/see_springs.py handles its arguments before any work (argparse: help, exit 2, no traceback)."""
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "examples" / "see_springs.py"


def run(*args, cwd):
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120)


def test_help_prints_usage_and_creates_nothing(tmp_path):
    done = run("--help", cwd=tmp_path)
    assert done.returncode == 0 and "usage:" in done.stdout and "--overwrite" in done.stdout
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("setup, args, message", [
    (lambda p: (p / "springs_out").mkdir(), (), "springs_out exists; pass --overwrite"),
    (lambda p: (p / "f").write_text("x"), ("f", "--overwrite"), "f exists and is not a folder"),
    (lambda p: None, ("no/such/out",), "does not exist"),
])
def test_bad_out_is_a_usage_error(tmp_path, setup, args, message):
    setup(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    done = run(*args, cwd=tmp_path)
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before
