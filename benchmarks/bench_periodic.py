"""Periodic networks on the paper cube: the pair search against matscipy's, and free vs periodic costs.

Table 1, the scene rsa.random_points((10, 10, 10), 0.46, seed=1, pbc=True) (the paper's rule,
10^4 rejections), cutoff 0.885.  Rows: ``pairs.periodic_pairs_within`` (sorted i < j table with
int8 shifts), ``pairs.pairs_within`` on the same points as a free body (the reference cost),
matscipy's ``neighbour_list("ijdS")`` as it comes (both directions, unsorted) and reduced to
the same sorted i < j table.  Times relative to the periodic cell list.

Table 2, free against periodic paper cubes (seed 1): node counts and RSA time for both stopping
rules, springs per inner node at ``attempts=40``, one ``KernelPass`` (D != 0, nu = 0.4) and one
``atoms.get_forces()`` after a small move, and the calculator's re-imaging
(``geometry.follow_images``: every spring at the first pass, then a check per pass and the
springs of the nodes that jumped by a quarter cell or more).
Best of --repeat.

Run: python benchmarks/bench_periodic.py [--repeat 7]
Threads: OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 (set here).
"""
import os
import time

from common import THREAD_VARIABLES, argument_parser, pin_threads  # noqa: E402

pin_threads(THREAD_VARIABLES + ("MKL_NUM_THREADS",))

import numpy as np  # noqa: E402
from matscipy.neighbours import neighbour_list  # noqa: E402

from ase_msm import Material, MSMCalculator, random_network  # noqa: E402
from ase_msm.kernel.forces import KernelPass  # noqa: E402
from ase_msm.model.geometry import _scaled, follow_images  # noqa: E402
from ase_msm.model.pairs import pairs_within, periodic_pairs_within  # noqa: E402
from ase_msm.model.rsa import PAPER_ATTEMPTS, random_points  # noqa: E402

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


def _free_and_periodic(repeat):
    """Table 2: (quantity, free, periodic) rows."""
    box, rows = (10.0,) * 3, []
    for rule, kwargs in (("max_rejections", {}), ("attempts=40", {"attempts": PAPER_ATTEMPTS})):
        built = [random_points(box, 0.46, seed=1, pbc=pbc, **kwargs) for pbc in (False, True)]
        rows.append((f"nodes, {rule}", *[f"{len(x)}" for x in built]))
        seconds = [_best(lambda p=pbc: random_points(box, 0.46, seed=1, pbc=p, **kwargs), repeat) for pbc in (False, True)]
        rows.append((f"RSA {rule} (ms)", *[f"{t * 1e3:.0f}" for t in seconds]))
    material, rng = Material(K=100.0, nu=0.4), np.random.default_rng(0)
    nets = [random_network(box, seed=1, attempts=PAPER_ATTEMPTS, pbc=pbc) for pbc in (False, True)]
    rows.append(("springs per inner node, attempts=40", *[f"{net.springs_per_inner_node:.2f}" for net in nets]))
    passes, calls = [], []
    for net in nets:
        atoms = net.atoms
        atoms.calc = MSMCalculator(net.with_stiffness(material), material=material)
        cell = atoms.cell.array if net.periodic else None
        passes.append(_best(lambda: KernelPass(net.positions, atoms.calc.arrays, cell=cell), repeat))
        x0 = atoms.positions.copy()

        def moved_forces():
            atoms.positions = x0 + 1e-4 * rng.standard_normal(x0.shape)
            atoms.get_forces()
        calls.append(_best(moved_forces, repeat))
    rows.append(("KernelPass, D != 0 (ms)", *[f"{t * 1e3:.2f}" for t in passes]))
    rows.append(("get_forces after a move (ms)", *[f"{t * 1e3:.2f}" for t in calls]))
    x_n3, pairs_p2, cell, shift_p3 = nets[1].positions, nets[1].springs.pairs_p2, nets[1].cell, nets[1].springs.shift_p3
    anchors_n3, jumped_n3 = _scaled(x_n3, cell), x_n3.copy()
    jumped_n3[5] += cell[1]
    for name, args in (("first pass, every spring", (x_n3, pairs_p2, cell)),
                       ("no node jumped", (x_n3, pairs_p2, cell, anchors_n3, shift_p3)),
                       ("one node jumped a cell", (jumped_n3, pairs_p2, cell, anchors_n3, shift_p3))):
        rows.append((f"follow_images, {name} (ms)", "-", f"{_best(lambda a=args: follow_images(*a), repeat) * 1e3:.2f}"))
    return rows


def main():
    parser = argument_parser(__doc__)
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
    print(f"\n{'paper cube 10^3, seed 1':42s} {'free':>8s} {'periodic':>9s}")
    for name, free, periodic in _free_and_periodic(args.repeat):
        print(f"{name:42s} {free:>8s} {periodic:>9s}")


if __name__ == "__main__":
    main()
