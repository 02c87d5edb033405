"""Networks at scale: build (RSA + springs) and static solve, time and peak memory per spring.

The scene: random_network(box=(L, L, L), seed=1, attempts=rsa.PAPER_ATTEMPTS) (the
scale-free stopping rule: the same material in every box), Material(K=100, nu=0.25)
(D = 0), k constant by Eq. 15 over the bulk, expanded by 1 %, non-inner nodes held,
MSMNewton to max|F| < 1e-8 F_s (F_s = mean |S_p| in the scaled state).  Every size
runs in a fresh process; peak memory is the kernel's high-water mark of its resident
set (VmHWM), reset between stages, so a stage's peak includes everything still alive.

Run: python benchmarks/bench_scale.py [--max-springs 2e6] [--boxes 10 30 60]
         [--preconditioner auto|jacobi|amg]
Threads: OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 (set here).
"""
import argparse
import json
import os
import subprocess
import sys
import time

from common import THREAD_VARIABLES, argument_parser, pin_threads  # noqa: E402

pin_threads(THREAD_VARIABLES + ("MKL_NUM_THREADS",))

import numpy as np  # noqa: E402

BOXES = (10.0, 21.5, 30.0, 45.0, 60.0, 97.0)
SPRINGS_PER_VOLUME = 56.0  # about, in a big box (rough, to apply --max-springs before building)
STAGES = ("rsa", "springs", "stiffness", "solve")


def _peak_bytes():
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return 0


def _reset_peak():
    try:
        with open("/proc/self/clear_refs", "w") as handle:
            handle.write("5")
    except OSError:  # not Linux: the peak then only grows
        pass


def run_one(box, preconditioner, fmax_rel, warm=True):
    """Build and solve one size in this process; returns a dict of the measures.

    ``warm``: first the same on a 4^3 box, untimed, so that loading the compiled
    kernels from numba's cache is not counted."""
    if warm:
        run_one(4.0, preconditioner, fmax_rel, warm=False)
    from ase_msm import Material, MSMCalculator
    from ase_msm.model.network import Network, random_points, spatial_order, springs_within
    from ase_msm.model.rsa import PAPER_ATTEMPTS
    from ase_msm.scenes import expand
    from ase_msm.static.newton import MSMNewton

    out, times, cpu_times, peaks = {}, {}, {}, {}
    min_dist, cutoff = 0.46, 0.885

    def stage(name, function):
        _reset_peak()
        start, cpu = time.perf_counter(), time.process_time()
        result = function()
        times[name] = time.perf_counter() - start
        cpu_times[name] = time.process_time() - cpu
        peaks[name] = _peak_bytes()
        return result

    points = stage("rsa", lambda: random_points((box,) * 3, min_dist, seed=1, attempts=PAPER_ATTEMPTS))

    def network():
        positions = spatial_order(points, cutoff)
        return Network(positions, springs_within(positions, cutoff), (box,) * 3, cutoff)

    net = stage("springs", network)
    del points
    material = Material(K=100.0, nu=0.25)

    def stiffness():
        springs = net.with_stiffness(material, "k")
        net.springs = springs  # the unit-stiffness table is not needed any more
        return springs

    springs = stage("stiffness", stiffness)

    def solve():
        atoms = net.atoms
        atoms.calc = MSMCalculator(springs, material=material)
        expand(atoms, 0.01)
        force_scale = float(np.mean(np.abs(atoms.calc.spring_tensions(atoms)[0])))
        optimizer = MSMNewton(atoms, logfile=None, preconditioner=preconditioner)
        optimizer.run(fmax=fmax_rel * force_scale, steps=100)
        out.update(steps=optimizer.nsteps, krylov=optimizer.linear_iterations,
                   fmax=float(np.linalg.norm(atoms.get_forces(), axis=1).max()) / force_scale)

    stage("solve", solve)
    out.update(box=box, nodes=len(net), springs=len(springs), per_inner=net.springs_per_inner_node,
               times=times, cpu_times=cpu_times, peaks=peaks)
    return out


def hardy_one(box):
    """Hardy probes at every node of one box: build seconds, bonds, peak bytes above the network."""
    from ase_msm import random_network
    from ase_msm.analysis.hardy import node_probes
    from ase_msm.model.rsa import PAPER_ATTEMPTS

    net = random_network(box=(box,) * 3, seed=1, attempts=PAPER_ATTEMPTS)
    node_probes(random_network(box=(3.0,) * 3, seed=1))  # compile outside the timing
    _reset_peak()
    before = _peak_bytes()
    start = time.perf_counter()
    probes = node_probes(net)
    seconds = time.perf_counter() - start
    peak = _peak_bytes() - before
    matrix = probes.bonds.data.nbytes + probes.bonds.indices.nbytes + probes.bonds.indptr.nbytes
    return dict(box=box, nodes=len(net), springs=len(net.springs), bonds=probes.bonds.nnz, seconds=seconds,
                peak=peak, matrix=matrix)


def table(rows):
    print(f"{'box':>6} {'nodes':>10} {'springs':>11} {'S/inner':>7} {'RSA s':>7} {'springs s':>9} {'solve s':>8} "
          f"{'steps':>5} {'Krylov':>6} {'peak GB':>7} {'B/spring':>8} {'solve ns/spring':>15}")
    for r in rows:
        peak = max(r["peaks"].values())
        t = r["times"]
        print(f"{r['box']:6.1f} {r['nodes']:10d} {r['springs']:11d} {r['per_inner']:7.2f} {t['rsa']:7.2f} "
              f"{t['springs']:9.2f} {t['solve']:8.2f} {r['steps']:5d} {r['krylov']:6d} {peak / 1e9:7.2f} "
              f"{peak / r['springs']:8.0f} {1e9 * t['solve'] / r['springs']:15.0f}")
    if len(rows) > 1:
        logP = np.log([r["springs"] for r in rows])
        for name in ("rsa", "springs", "solve"):
            slope = np.polyfit(logP, np.log([r["times"][name] for r in rows]), 1)[0]
            print(f"{name} time grows as P^{slope:.2f} over this range")
        slope = np.polyfit(logP, np.log([max(r["peaks"].values()) for r in rows]), 1)[0]
        print(f"peak memory grows as P^{slope:.2f}")
    print("CPU seconds of this process per stage (the cores are shared): " + "; ".join(
        f"box {r['box']:.0f}: " + " ".join(f"{s} {r['cpu_times'][s]:.1f}" for s in STAGES) for r in rows if "cpu_times" in r))
    print("per-stage peak (GB, everything alive in that stage): " + "; ".join(
        f"box {r['box']:.0f}: " + " ".join(f"{s} {r['peaks'][s] / 1e9:.2f}" for s in STAGES) for r in rows))


def main(argv=None):
    parser = argument_parser(__doc__)
    parser.add_argument("--max-springs", type=float, default=2e6, help="skip boxes expected to exceed this")
    parser.add_argument("--boxes", type=float, nargs="+", default=BOXES)
    parser.add_argument("--preconditioner", default="auto", choices=("auto", "jacobi", "amg"))
    parser.add_argument("--fmax-rel", type=float, default=1e-8)
    parser.add_argument("--hardy", action="store_true", help="Hardy probes at every node instead of the solve")
    parser.add_argument("--child", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        one = hardy_one(args.child) if args.hardy else run_one(args.child, args.preconditioner, args.fmax_rel)
        print(json.dumps(one))
        return
    from common import machine
    task = ("Hardy probes at every node" if args.hardy else
            f"preconditioner {args.preconditioner}, MSMNewton to max|F| < {args.fmax_rel:g} F_s")
    print(f"machine: {machine()}; threads: OPENBLAS/OMP/NUMBA = 1; {task}")
    rows = []
    for box in args.boxes:
        if SPRINGS_PER_VOLUME * box**3 > args.max_springs:
            print(f"box {box}: skipped (about {SPRINGS_PER_VOLUME * box**3:.3g} springs > --max-springs)")
            continue
        here = os.path.dirname(os.path.abspath(__file__))
        result = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", str(box), "--preconditioner",
                                 args.preconditioner, "--fmax-rel", str(args.fmax_rel)] + ["--hardy"] * args.hardy,
                                capture_output=True, text=True, cwd=os.getcwd(),
                                env=dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd(), here])))
        if result.returncode:
            print(f"box {box}: failed\n{result.stderr[-2000:]}")
            continue
        rows.append(json.loads(result.stdout.splitlines()[-1]))
        print(json.dumps(rows[-1]), flush=True)
    (hardy_table if args.hardy else table)(rows)


def hardy_table(rows):
    print(f"{'box':>6} {'nodes':>9} {'springs':>10} {'bonds':>11} {'build s':>8} {'ns/bond':>7} {'peak GB':>7} "
          f"{'B/bond':>6} {'peak/matrix':>11}")
    for r in rows:
        print(f"{r['box']:6.1f} {r['nodes']:9d} {r['springs']:10d} {r['bonds']:11d} {r['seconds']:8.2f} "
              f"{1e9 * r['seconds'] / r['bonds']:7.1f} {r['peak'] / 1e9:7.2f} {r['peak'] / r['bonds']:6.1f} "
              f"{r['peak'] / r['matrix']:11.2f}")
    print("peak: resident-set high-water mark during node_probes above what was resident before "
          "(the network); matrix: data + indices + indptr of the CSR")


if __name__ == "__main__":
    main()
