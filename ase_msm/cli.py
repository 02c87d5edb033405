"""The ``ase-msm`` command line."""
import argparse
import sys

from .scenes import paper
from .scenes.cli import add_commands as add_scene_commands, one_blas_thread


def _demo(args):
    return paper.demo(args)


def _cube(args):
    return paper.cube_table(args)


def _variants(args):
    return paper.variants_table(args)


def _young(args):
    return paper.young_table(args)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="ase-msm", description="Disordered mass-spring models (Kot 2021) for ASE")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="expand the paper's cube by 1 %% and relax it (Section 4)")
    demo.add_argument("--seed", type=int, default=1)
    demo.add_argument("--fmax", type=float, default=1e-6)
    demo.add_argument("--output", default="cube.traj")
    demo.add_argument("--overwrite", action="store_true", help="replace an existing --output file")
    demo.set_defaults(run=_demo)
    cube = sub.add_parser("cube", help="the Section 4 cube scene: Hardy sigma_22, eps_22 along (x, 5, 5)")
    cube.add_argument("--rules", nargs="+", default=["k", "kL"], choices=["k", "kL"])
    cube.add_argument("--seeds", nargs="+", type=int, default=[1])
    cube.add_argument("--K", type=float, default=100.0)
    cube.add_argument("--nu", type=float, default=0.25)
    cube.add_argument("--strain", type=float, default=0.01)
    cube.add_argument("--fmax", type=float, default=1e-8)
    cube.set_defaults(run=_cube)
    var = sub.add_parser("variants", help="Figures 11-13: k const, kL const, kL-tune, ikL-tune on the cube")
    var.add_argument("--seeds", nargs="+", type=int, default=[1])
    var.add_argument("--plot", default="variants.png", help="bar plot (needs matplotlib); '' for none")
    var.set_defaults(run=_variants)
    young = sub.add_parser("young", help="Section 6: E of a compressed block (Eq. 24); --sweep for Figure 14")
    young.add_argument("--sweep", action="store_true", help="E / E_theory against connectivity <S>")
    young.add_argument("--nu", type=float, default=0.25)
    young.add_argument("--strain", type=float, default=-0.01)
    young.add_argument("--seed", type=int, default=1)
    young.add_argument("--plot", default="young_sweep.png", help="with --sweep: plot file ('' for none)")
    young.set_defaults(run=_young)
    add_scene_commands(sub)
    args = parser.parse_args(argv)
    with one_blas_thread():  # BLAS threads spinning on shared cores stall the numba work
        return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
