"""Fracture speed: the cost of a break warm-started against a cold solve, and its growth with size.

For each bar (edge-notched random network, nu = 0.25, strengths 1 % +- 25 %, protocol weakest,
linear scaling): run ``--breaks`` breaks and report CPU seconds per break (everything: the
relaxations, the ratios, the component search); then, at the last state, one more break's
relaxation warm-started (the driver's way: the last displacements) against the same
relaxation cold (from the rest positions), in CPU seconds and Newton steps, best of
``--repeat``.  ``--to-separation`` runs the first size to the end instead (the 54k-spring bar
is box 20 x 10 x 5).  CPU seconds, one BLAS/numba thread; the machine is shared, so compare
ratios from the same run.
"""
import argparse
import os
import time

import numpy as np

from ase_msm.analysis.fracture.driver import FractureRun
from ase_msm.analysis.fracture.specimens import notched_bar
from ase_msm.model.material import Material
from ase_msm.model.network import random_network
from ase_msm.model.strengths import Strengths


def _run(box, breaks):
    material = Material(K=100.0, nu=0.25)
    net = random_network(box=box, seed=1)
    springs = net.with_stiffness(material, rule="kL")
    atoms, table, loading = notched_bar(net, springs, 0.25 * box[1], 0.0)
    strengths = Strengths.draw(table, 0.01, "uniform", width=0.5, seed=1)
    run = FractureRun(atoms, table, strengths, material.D, loading, max_breaks=breaks, drop_fraction=0.05)
    t0 = time.process_time()
    result = run.run()
    return run, result, time.process_time() - t0, len(table)


def _break_one(run):
    """Take out the most loaded spring (one more break) without relaxing."""
    r_s = run.ratios()
    run.calc.remove_springs(run.calc.arrays.active_table[int(np.argmax(r_s))])


def _relax_cost(run, cold, repeat):
    """CPU seconds and Newton steps of one relaxation at the current displacement (after ``_break_one``)."""
    u, x_n3 = run.u, run.atoms.positions.copy()
    best = (np.inf, 0)
    for _ in range(repeat):
        run.atoms.positions = x_n3
        run.last_u = 0.0 if cold else u  # 0: the free nodes start at rest (scale 0)
        steps0 = run.newton_steps
        t0 = time.process_time()
        run.relax(u)
        best = min(best, (time.process_time() - t0, run.newton_steps - steps0))
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--boxes", type=float, nargs="+", default=[8, 4, 2, 12, 6, 3, 20, 10, 5],
                        help="boxes as x y z triples (default: ~3.7k, ~12k, ~54k springs)")
    parser.add_argument("--breaks", type=int, default=30, help="breaks per size (the budget)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--to-separation", action="store_true", help="run the first box to its end")
    args = parser.parse_args()
    if len(args.boxes) % 3:
        parser.error(f"--boxes needs x y z triples, got {len(args.boxes)} numbers")
    boxes = [tuple(args.boxes[i:i + 3]) for i in range(0, len(args.boxes), 3)]
    print(f"threads: OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
          f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS')}, load average {os.getloadavg()[0]:.1f}")
    print("| box | springs | breaks | status | CPU s per break | warm relax (CPU s, Newton steps) | "
          "cold relax (CPU s, Newton steps) | cold / warm |")
    print("|---|---|---|---|---|---|---|---|")
    for i, box in enumerate(boxes):
        run, result, cpu, springs = _run(box, None if (args.to_separation and i == 0) else args.breaks)
        _break_one(run)
        warm = _relax_cost(run, False, args.repeat)
        cold = _relax_cost(run, True, args.repeat)
        print(f"| {box} | {springs} | {result.breaks} | {result.status} | {cpu / max(result.breaks, 1):.3f} | "
              f"{warm[0]:.3f}, {warm[1]} | {cold[0]:.3f}, {cold[1]} | {cold[0] / warm[0]:.1f} |", flush=True)


if __name__ == "__main__":
    main()
