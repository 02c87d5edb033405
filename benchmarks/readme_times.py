"""The README's command times, from a fresh clone: install, then each command cold and warm.

Clones the repository (``--repo``, default: the one this script is in, at HEAD) into a
temporary folder, makes a virtual environment there and installs the README's extras
(``pip install -e '.[test,examples,distributed]'``), then runs the README's commands one
after another in that clone, the first ``ase-msm demo`` on a cold numba cache (nothing
compiled yet) and the rest warm, and prints per command: CPU seconds (user + sys of the
command's process tree, interpreter start included), wall seconds and the load average.
``--tests`` also times the test command (``python -m pytest -q``; a warm cache by then).
``OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1`` unless set.

  python benchmarks/readme_times.py [--tests] [--keep DIR]
"""
import os
import pathlib
import resource
import shutil
import subprocess
import tempfile
import time

from common import argument_parser, machine, pin_threads, thread_settings

COMMANDS = [("ase-msm demo", "cold cache"), ("ase-msm demo --overwrite", "warm"),
            ("ase-msm cube --seeds 1 2 3", ""), ("ase-msm variants --overwrite", ""), ("ase-msm young", ""),
            ("ase-msm young --sweep --overwrite", ""), ("ase-msm run examples/scenes/cube.toml --overwrite", ""),
            ("ase-msm pareto --quick", ""), ("ase-msm network net.npz --box 6 6 6 --pbc --overwrite", ""),
            ("ase-msm elastic net.npz", "")]


def timed(command, cwd, env):
    """(CPU s of the finished children, wall s, exit code, the output's last lines) of one shell command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(command, shell=True, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    tail = "\n".join(out.stdout.splitlines()[-12:])
    return after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime, wall, out.returncode, tail


def main(argv=None):
    parser = argument_parser(__doc__)
    parser.add_argument("--repo", default=str(pathlib.Path(__file__).resolve().parents[1]),
                        help="the repository to clone (default: this one)")
    parser.add_argument("--tests", action="store_true", help="also time python -m pytest -q")
    parser.add_argument("--keep", metavar="DIR", help="clone into DIR (must not exist) and keep it")
    args = parser.parse_args(argv)
    pin_threads(("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"))
    folder = args.keep or tempfile.mkdtemp(prefix="ase_msm-fresh-")
    clone = os.path.join(folder, "ase_msm") if not args.keep else folder
    print(f"{machine()}; {thread_settings()}; clone of {args.repo} in {clone}")
    try:
        subprocess.run(["git", "clone", "-q", args.repo, clone], check=True)
        venv = os.path.join(clone, ".venv")
        env = dict(os.environ, PATH=os.path.join(venv, "bin") + os.pathsep + os.environ["PATH"], VIRTUAL_ENV=venv)
        env.pop("NUMBA_CACHE_DIR", None)  # the clone's own __pycache__: cold
        steps = [("python3 -m venv .venv && pip install -q -e '.[test,examples,distributed]'", "install")]
        steps += COMMANDS + ([("python -m pytest -q", "tests")] if args.tests else [])
        print("| command | | CPU s | wall s | load average (1 min) |\n|---|---|---|---|---|")
        failed = []
        for command, note in steps:
            cpu, wall, code, tail = timed(command, clone, env)
            status = "" if code == 0 else f" (exit {code})"
            print(f"| `{command}` | {note}{status} | {cpu:.1f} | {wall:.1f} | {os.getloadavg()[0]:.2f} |", flush=True)
            if code:
                failed.append((command, tail))
        for command, tail in failed:
            print(f"\n{command}: exit non-zero; its last lines:\n{tail}")
    finally:
        if not args.keep:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
