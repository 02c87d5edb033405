"""What an ASE trajectory costs with MSMCalculator: the README "Use" snippet and 30 FIRE steps.

ASE's Trajectory writes ``calc.todict()`` into every frame, so its size decides the file
size.  Rows: the README snippet (paper cube, seed 1, K = 100, nu = 0.3, k const, 1 %
expansion, FIRE to fmax 1e-6 with ``trajectory=``), and 30 FIRE steps without / with a
trajectory.  ``--full`` makes ``todict()`` carry the spring table (``todict(springs=True)``),
which is what every frame held before todict() was made small.

Run: python benchmarks/bench_trajectory.py [--full]
"""
import os
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ase.optimize import FIRE  # noqa: E402
from common import argument_parser, machine  # noqa: E402

from ase_msm import Material, MSMCalculator, random_network  # noqa: E402


def snippet_atoms(full):
    net = random_network(box=(10, 10, 10), min_dist=0.46, cutoff=0.885, seed=1)
    mat = Material(K=100.0, nu=0.3)
    atoms = net.atoms
    atoms.calc = MSMCalculator(net.with_stiffness(mat, rule="kL"), material=mat)
    if full:  # the old behaviour: the whole table in every frame
        atoms.calc.todict = lambda skip_default=True: MSMCalculator.todict(atoms.calc, skip_default, springs=True)
    atoms.set_cell(atoms.cell * 1.01, scale_atoms=True)
    return atoms


def run(full, trajectory, fmax=1e-6, steps=100_000, repeats=1):
    best = None
    for _ in range(repeats):
        atoms = snippet_atoms(full)
        with tempfile.TemporaryDirectory() as folder:
            path = os.path.join(folder, "relax.traj") if trajectory else None
            start = time.perf_counter()
            optimizer = FIRE(atoms, trajectory=path, logfile=None)
            optimizer.run(fmax=fmax, steps=steps)
            optimizer.close() if hasattr(optimizer, "close") else None
            elapsed = time.perf_counter() - start
            size = os.path.getsize(path) if trajectory else 0
        row = (elapsed, size, optimizer.nsteps)
        best = row if best is None or row[0] < best[0] else best
    return best


def main():
    options = argument_parser(__doc__)
    options.add_argument("--full", action="store_true", help="todict() with the spring table (the old frames)")
    full = options.parse_args().full
    print(machine(), "| todict:", "with the spring table (old)" if full else "small (new)")
    print("| run | time | trajectory size | FIRE steps |\n|---|---|---|---|")
    elapsed, size, steps = run(full, True)
    print(f"| README snippet, FIRE to 1e-6 with trajectory | {elapsed:.2f} s | {size / 1e6:.2f} MB | {steps} |")
    for trajectory in (False, True):
        elapsed, size, steps = run(full, trajectory, steps=30, repeats=3)
        label = "with" if trajectory else "without"
        print(f"| 30 FIRE steps {label} trajectory | {elapsed:.2f} s | {size / 1e6:.2f} MB | {steps} |")


if __name__ == "__main__":
    main()
