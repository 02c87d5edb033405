"""The ``ase-msm`` command line."""
import argparse
import os
import sys
import time

from .material import Material
from .network import random_network
from .scenes import relax_expanded_cube


def _demo(args):
    if os.path.exists(args.output) and not args.overwrite:
        sys.exit(f"ase-msm: {args.output} exists; pass --overwrite or choose --output")
    t0 = time.perf_counter()
    network = random_network(seed=args.seed)
    print(f"paper cube 10 x 10 x 10, minL 0.46, maxL 0.885, seed {args.seed}: {network}")
    material = Material(K=100.0, nu=0.25)
    report = relax_expanded_cube(network, material, rule="k", strain=0.01, fmax=args.fmax,
                                 trajectory=args.output, logfile="-")
    print(f"nodes {report['nodes']}  springs {report['springs']}  "
          f"springs per inner node {report['springs_per_inner_node']:.2f}")
    print(f"mean diagonal bulk virial stress: scaled {report['sigma_scaled']:.4f}  "
          f"relaxed {report['sigma_relaxed']:.4f}  (theory {report['theory']:.4f}; "
          f"first order 3 K eps = {report['first_order']:.1f}; paper: about 3.0 -> 2.8)")
    print(f"relaxed in {report['steps']} FIRE steps to max |F| {report['fmax']:.2e}; "
          f"trajectory {args.output}; wall time {time.perf_counter() - t0:.2f} s")
    return 0 if report["converged"] else 1


def main(argv=None):
    parser = argparse.ArgumentParser(prog="ase-msm", description="Disordered mass-spring models (Kot 2021) for ASE")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="expand the paper's cube by 1 %% and relax it (Section 4)")
    demo.add_argument("--seed", type=int, default=1)
    demo.add_argument("--fmax", type=float, default=1e-6)
    demo.add_argument("--output", default="cube.traj")
    demo.add_argument("--overwrite", action="store_true", help="replace an existing --output file")
    demo.set_defaults(run=_demo)
    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
