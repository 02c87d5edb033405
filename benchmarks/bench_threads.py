"""BLAS threads around numba work: whole relaxations with the default OpenBLAS pool and with one thread.

The paper cube (random_network(seed=1), Material(K=100, nu), k const) expanded by 1 %,
relaxed by ASE's FIRE and by MSMNewton; interleaved, best of ``--repeat``.  Run without
OPENBLAS_NUM_THREADS set (the point is the default pool):

    python benchmarks/bench_threads.py [--repeat 3]
"""
import os
import time
import warnings

from ase.optimize import FIRE
from common import argument_parser, machine
from threadpoolctl import threadpool_info, threadpool_limits

from ase_msm import Material, MSMCalculator, random_network
from ase_msm.scenes import expand
from ase_msm.static.newton import MSMNewton


def relax(network, springs, material, optimizer, fmax):
    atoms = network.atoms
    atoms.calc = MSMCalculator(springs, material=material)
    expand(atoms, 0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        opt = optimizer(atoms, logfile=None)
        t = time.perf_counter()
        opt.run(fmax=fmax, steps=20000)
    return time.perf_counter() - t, opt.nsteps


def main():
    parser = argument_parser(__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    blas = [(pool["internal_api"], pool["num_threads"]) for pool in threadpool_info() if pool["user_api"] == "blas"]
    print(f"machine: {machine()}; BLAS pools {blas}; OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}; "
          f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS')}")
    network = random_network(seed=1)
    print(f"{'nu':>5} {'method':>10} {'fmax':>7} {'steps':>6} {'default s':>9} {'1 thread s':>10} {'ratio':>6}")
    for nu, optimizer, fmax in [(0.25, FIRE, 1e-4), (0.3, FIRE, 1e-4), (0.25, MSMNewton, 1e-8), (0.3, MSMNewton, 1e-8)]:
        material = Material(K=100.0, nu=nu)
        springs = network.with_stiffness(material, "k")
        relax(network, springs, material, optimizer, fmax)  # compile outside the timings
        default = pinned = float("inf")
        for _ in range(args.repeat):
            seconds, steps = relax(network, springs, material, optimizer, fmax)
            default = min(default, seconds)
            with threadpool_limits(limits=1, user_api="blas"):
                pinned = min(pinned, relax(network, springs, material, optimizer, fmax)[0])
        print(f"{nu:5.2f} {optimizer.__name__:>10} {fmax:7.0e} {steps:6d} {default:9.3f} {pinned:10.3f} "
              f"{default / pinned:6.2f}", flush=True)


if __name__ == "__main__":
    main()
