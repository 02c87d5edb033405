"""The floors under the force pass, measured here (memory bandwidth and the parts
of the spring loop alone, ns per spring), beside the kernel backends.

Rows (CPU time of this thread, best of ``--repeat``; 0.2 s batches):
  stream copy          GB/s of a 256 MB numpy copy (read + write); the bandwidth floor of
                       a pass is its bytes per spring over this
  arithmetic, vector   sqrt and divide of k (L - L0) / L on pre-gathered lanes, the loop LLVM
                       vectorises (fastmath reassoc for the energy sum)
  arithmetic, scalar   the same loop with the vectoriser off (NUMBA_LOOP_VECTORIZE=0 in a child)
  gather               the spring vectors x_b - x_a into lanes, nothing else
  scatter              -g to node a, +g to node b from lanes, nothing else
  plain loop           forces only, one scalar loop (what LAMMPS's harmonic/omp does)
  kernel <backend>     KernelPass(springs=False), forces, energy, virial, collapse check

Run: python benchmarks/bench_floors.py [--sides 10 20 30] [--repeat 7]
"""
import argparse
import functools
import os
import subprocess
import sys
import time

import numba
import numpy as np
from common import machine

from ase_msm import Material, random_network
from ase_msm.kernel.compiled import scatter_pair
from ase_msm.kernel.forces import KernelPass, SpringArrays
from common import argument_parser  # noqa: E402,I001

B = 256
FM = {"reassoc"}


@numba.njit(fastmath=FM, error_model="numpy")
def arithmetic(dx, dy, dz, k_p, L0_p, s):
    twice = 0.0
    P = k_p.size
    for lo in range(0, P, B):
        m = min(B, P - lo)
        kk, ll = k_p[lo:lo + m], L0_p[lo:lo + m]
        for i in range(m):
            L = np.sqrt(dx[i] * dx[i] + dy[i] * dy[i] + dz[i] * dz[i])
            dL = L - ll[i]
            F = -kk[i] * dL
            twice -= F * dL
            s[i] = F / L
    return twice


@numba.njit(error_model="numpy")
def gather(x, a_p, b_p, dx, dy, dz):
    P = a_p.size
    for lo in range(0, P, B):
        m = min(B, P - lo)
        for i in range(m):
            a, b = a_p[lo + i], b_p[lo + i]
            dx[i], dy[i], dz[i] = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
    return dx[0]


@numba.njit(error_model="numpy")
def scatter(f, a_p, b_p, s, dx, dy, dz):
    P = a_p.size
    for lo in range(0, P, B):
        m = min(B, P - lo)
        for i in range(m):
            a, b = a_p[lo + i], b_p[lo + i]
            scatter_pair(f, a, b, s[i] * dx[i], s[i] * dy[i], s[i] * dz[i])


@numba.njit(error_model="numpy")
def plain(x, a_p, b_p, k_p, L0_p, f):
    f[:] = 0.0
    for p in range(a_p.size):
        a, b = a_p[p], b_p[p]
        dx, dy, dz = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
        L = np.sqrt(dx * dx + dy * dy + dz * dz)
        s = -k_p[p] * (L - L0_p[p]) / L
        scatter_pair(f, a, b, s * dx, s * dy, s * dz)


def best_seconds(function, repeat):
    function()
    t = time.thread_time()
    function()
    number = max(1, int(0.2 / max(time.thread_time() - t, 1e-6)))
    best = np.inf
    for _ in range(repeat):
        t = time.thread_time()
        for _ in range(number):
            function()
        best = min(best, (time.thread_time() - t) / number)
    return best


def stream_gbs(repeat):
    a = np.ones(32 * 2**20)
    b = np.empty_like(a)
    return 2 * a.nbytes / best_seconds(lambda: np.copyto(b, a), repeat) / 1e9


def rows(side, repeat):
    network = random_network(box=(float(side),) * 3, seed=1)
    springs = network.with_stiffness(Material(K=100.0, nu=0.25), "k")
    x = network.positions + 0.01 * (network.positions - network.positions.mean(axis=0))
    arrays = SpringArrays(springs, 0.0)
    a_p, b_p, k_p, L0_p = arrays.a_p, arrays.b_p, arrays.k_p, arrays.L0_p
    rng = np.random.default_rng(0)
    lanes = [rng.random(B) + 0.5 for _ in range(3)]
    s, f = np.empty(B), np.zeros((len(x), 3))
    out = {"arithmetic, vector": lambda: arithmetic(*lanes, k_p, L0_p, s),
           "gather": lambda: gather(x, a_p, b_p, *lanes),
           "scatter": lambda: scatter(f, a_p, b_p, lanes[0], *lanes),
           "plain loop": lambda: plain(x, a_p, b_p, k_p, L0_p, f)}
    for backend in ("compiled", "simd"):
        for D in (0.0, 0.3):
            out[f"kernel {backend} D={D:g}"] = functools.partial(KernelPass, x, SpringArrays(springs, D, backend),
                                                                 springs=False)
    return len(springs), len(x), {name: best_seconds(function, repeat) for name, function in out.items()}


def main():
    parser = argument_parser(__doc__)
    parser.add_argument("--sides", nargs="+", type=int, default=[10, 20, 30])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--scalar-only", action="store_true", help=argparse.SUPPRESS)  # the child run
    args = parser.parse_args()
    if args.scalar_only:
        for side in args.sides:
            P, _, best = rows(side, args.repeat)
            print(f"{1e9 * best['arithmetic, vector'] / P:.3f}")
        return
    print(f"machine: {machine()}; load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"stream copy: {stream_gbs(args.repeat):.1f} GB/s (read + write)")
    child = subprocess.run([sys.executable, __file__, "--scalar-only", "--repeat", str(args.repeat), "--sides",
                            *map(str, args.sides)], capture_output=True, text=True, check=True,
                           env={**os.environ, "NUMBA_LOOP_VECTORIZE": "0", "NUMBA_CACHE_DIR": "/tmp/floors-scalar"})
    scalar = child.stdout.split()
    for i, side in enumerate(args.sides):
        P, n, best = rows(side, args.repeat)
        bytes_d0 = 24 * P + 48 * n  # a, b (int32), k, L0 streamed; x read and f written per node
        print(f"\nbox {side}: {P} springs, {n} nodes; D=0 forces-only streams >= {bytes_d0 / P:.0f} B/spring")
        if i < len(scalar):
            print(f"  {'arithmetic, scalar':<24} {float(scalar[i]):7.2f} ns/spring")
        for name, seconds in best.items():
            print(f"  {name:<24} {1e9 * seconds / P:7.2f} ns/spring")
    print(f"(load average {' '.join(f'{v:.2f}' for v in os.getloadavg())})")


if __name__ == "__main__":
    main()
