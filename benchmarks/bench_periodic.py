"""Periodic pair search on the paper cube: ase_msm's cell list against matscipy's neighbour list.

The scene: rsa.random_points((10, 10, 10), 0.46, seed=1, pbc=True) (the paper's rule, 10^4
rejections), cutoff 0.885.  Rows: ``pairs.periodic_pairs_within`` (sorted i < j table with
int8 shifts), ``pairs.pairs_within`` on the same points as a free body (the reference cost),
matscipy's ``neighbour_list("ijdS")`` as it comes (both directions, unsorted) and reduced to
the same sorted i < j table.  Best of --repeat, times relative to the periodic cell list.

Run: python benchmarks/bench_periodic.py [--repeat 7]
Threads: OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 (set here).
"""
import argparse
import os
import time

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "NUMBA_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402
from matscipy.neighbours import neighbour_list  # noqa: E402

from ase_msm.pairs import pairs_within, periodic_pairs_within  # noqa: E402
from ase_msm.rsa import random_points  # noqa: E402

CUTOFF = 0.885


def _best(function, repeat):
    function()  # compile / warm up
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def _matscipy_sorted(x_n3, box):
    i, j, d, shift = neighbour_list("ijdS", positions=x_n3, cell=np.diag(box), pbc=np.ones(3, bool), cutoff=CUTOFF)
    keep = i < j
    i, j, d, shift = i[keep], j[keep], d[keep], shift[keep]
    order = np.lexsort((j, i))
    return np.c_[i[order], j[order]], d[order], shift[order]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    box = np.full(3, 10.0)
    x_n3 = random_points(box, 0.46, seed=1, pbc=True)
    ours = periodic_pairs_within(x_n3, CUTOFF, box)
    theirs = _matscipy_sorted(x_n3, box)
    same = np.array_equal(ours[0], theirs[0]) and np.array_equal(ours[2], theirs[2])
    rows = [("ase_msm periodic cell list", lambda: periodic_pairs_within(x_n3, CUTOFF, box)),
            ("ase_msm free cell list (same points)", lambda: pairs_within(x_n3, CUTOFF)),
            ("matscipy neighbour_list ijdS, raw", lambda: neighbour_list(
                "ijdS", positions=x_n3, cell=np.diag(box), pbc=np.ones(3, bool), cutoff=CUTOFF)),
            ("matscipy, reduced to sorted i < j", lambda: _matscipy_sorted(x_n3, box))]
    print(f"paper cube, periodic: {len(x_n3)} nodes, {len(ours[0])} springs; tables identical: {same}")
    print(f"threads: OPENBLAS/OMP/NUMBA = {os.environ['NUMBA_NUM_THREADS']}; best of {args.repeat}")
    base = None
    print(f"{'method':40s} {'ms':>8s} {'ratio':>6s}")
    for name, function in rows:
        seconds = _best(function, args.repeat)
        base = base or seconds
        print(f"{name:40s} {seconds * 1e3:8.2f} {seconds / base:6.2f}")


if __name__ == "__main__":
    main()
