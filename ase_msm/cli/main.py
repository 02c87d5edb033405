"""The ``ase-msm`` command line (BLAS pinned to one thread: ``ase_msm.base.threads``).

Every physical argument is checked at parse time (``ase_msm.cli.args``): a bad value is an
argparse error (exit code 2, no traceback).  Output files are refused if they exist
(``--overwrite`` replaces them) and are written under a temporary name, renamed only when
the run succeeds.  ``--db FILE`` appends one ase.db row per finished state
(``ase_msm.io.results``; for ``elastic`` the network's state with the tensors and moduli as
metrics); ``--quiet`` prints nothing but errors.  ``demo``, ``cube``, ``variants``
and ``young`` are thin wrappers of the scene runner (``ase_msm.scenes.paper``); ``run
SCENE.toml`` and ``pareto`` come from ``ase_msm.cli.scene_commands``; ``elastic NETWORK.npz`` prints
the elastic tensor of a periodic network (``ase_msm.analysis.elastic``).
"""
import argparse
import sys

from ..base.threads import one_blas_thread
from ..base.versions import package_version
from . import paper_commands as paper
from .args import (
    add_common_options,
    check_outputs,
    database,
    dispersion,
    force_tolerance,
    network_file,
    poisson_ratio,
    positive_float,
    quiet,
    seed,
    strain,
)
from .network_command import add_command as add_network_command
from .progress import compile_notice
from .execution import add_executor_options
from .scene_commands import add_commands as add_scene_commands
from .tables import elastic_report


def _elastic(args):
    import json
    import warnings

    from ..analysis.elastic import UnstableTensorWarning, elastic_tensor
    from ..io.aseio import read_msm_network
    from ..model.material import dispersion_from_poisson

    try:
        atoms = read_msm_network(args.network)
        if args.D is not None or args.nu is not None:
            # --D / --nu ask explicitly for that D, also for a table tuned for another (said below)
            atoms.calc.set(D=args.D if args.D is not None else dispersion_from_poisson(args.nu), allow_other_D=True)
        with warnings.catch_warnings():  # the report prints its own UNSTABLE line
            warnings.simplefilter("ignore", UnstableTensorWarning)
            result = elastic_tensor(atoms, relaxed=not args.affine, solver=args.solver)
    except ValueError as error:  # a foreign or free network, a singular Jacobian (SolveError), no equilibrium
        reason = getattr(error, "reason", None)
        args.command_parser.error(f"{args.network}: {'' if reason is None else reason + ': '}{error}")
    calc = atoms.calc
    print(f"{args.network}: {len(atoms)} nodes, {len(calc.springs)} springs, D = {calc.D:.6g}, "
          f"V = {result.volume:.6g} Å^3, solver {result.solver}")
    tuned_D = calc.springs.tuned_D
    if tuned_D is not None and tuned_D != calc.D:
        print(f"note: the spring table was tuned for D = {tuned_D:.6g}; --D/--nu use it with D = {calc.D:.6g}")
    print(elastic_report(result))
    if args.json:
        from ..base.atomic import write_atomically
        from ..base.versions import versions

        data = dict(network=args.network, n_nodes=len(atoms), n_springs=len(calc.springs), **result.todict(),
                    input=dict(network=args.network, D=args.D, nu=args.nu, affine=args.affine, D_used=calc.D),
                    versions=versions())
        write_atomically(args.json, lambda handle: json.dump(data, handle, indent=1, default=float),
                         overwrite=args.overwrite)
        print(f"wrote {args.json}")
    if args.db:
        _elastic_row(args, atoms, result)
    return 0


def _elastic_row(args, atoms, result):
    """One ase.db row: the file's network in its state, the tensors as arrays and the moduli as
    key-value pairs (``relaxed_moduli_K``, ``affine_moduli_nu``, ...; ``ase_msm.io.results``)."""
    import numpy as np

    from ..io.results import write_row
    from ..model.network import Network

    metrics = {key: np.asarray(value) if isinstance(value, list) else value
               for key, value in result.todict().items() if key != "D"}  # D: the row's own key
    row = write_row(args.db, Network.load(args.network), atoms.calc.springs, atoms, D=atoms.calc.D,
                    scene="elastic", metrics=metrics)
    print(f"wrote row {row} of {args.db}")


def _subcommand(sub, name, summary, run, outputs=()):
    parser = sub.add_parser(name, help=summary, description=summary.replace("%%", "%"),
                            formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_common_options(parser, outputs=bool(outputs))
    parser.add_argument("--db", type=database, default=None, metavar="FILE",
                        help="append one ase.db row per finished state (SQLite for .db; see ase_msm.io.results)")
    parser.set_defaults(run=run, outputs=("db", *outputs), command_parser=parser)
    return parser


def build_parser() -> argparse.ArgumentParser:
    """The ``ase-msm`` argument parser (every option validated and documented)."""
    parser = argparse.ArgumentParser(prog="ase-msm", description="Disordered mass-spring models (Kot 2021) for ASE",
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = _subcommand(sub, "demo", "expand the paper's cube by 1 %% and relax it (Section 4)", paper.demo, ("output",))
    demo.add_argument("--seed", type=seed, default=1, help="random seed of the network")
    demo.add_argument("--fmax", type=force_tolerance, default=1e-6, help="FIRE force tolerance, eV/Å")
    demo.add_argument("--output", default="cube.traj", help="trajectory of the scaled and relaxed frames")
    cube = _subcommand(sub, "cube", "the Section 4 cube scene: Hardy sigma_22, eps_22 along (x, 5, 5)", paper.cube_table)
    cube.add_argument("--rules", nargs="+", default=["k", "kL"], choices=["k", "kL"], help="Eq. 15 stiffness rules")
    cube.add_argument("--seeds", nargs="+", type=seed, default=[1], help="random seeds of the networks")
    cube.add_argument("--K", type=positive_float, default=100.0, help="bulk modulus, eV/Å^3")
    cube.add_argument("--nu", type=poisson_ratio, default=0.25, help="Poisson ratio, in (-1, 0.5)")
    cube.add_argument("--strain", type=strain, default=0.01, help="uniform expansion (negative: compression)")
    cube.add_argument("--fmax", type=force_tolerance, default=1e-8, help="MSMNewton force tolerance, eV/Å")
    add_executor_options(cube)
    var = _subcommand(sub, "variants", "Figures 11-13: k const, kL const, kL-tune, ikL-tune on the cube",
                      paper.variants_table, ("plot",))
    var.add_argument("--seeds", nargs="+", type=seed, default=[1], help="random seeds of the networks")
    var.add_argument("--plot", default="variants.png", help="bar plot (needs matplotlib); '' for none")
    add_executor_options(var)
    young = _subcommand(sub, "young", "Section 6: E of a compressed block (Eq. 24); --sweep for Figure 14",
                        paper.young_table, ("plot",))
    young.add_argument("--sweep", action="store_true", help="E / E_theory against connectivity <S>")
    young.add_argument("--nu", type=poisson_ratio, default=0.25, help="Poisson ratio, in (-1, 0.5)")
    young.add_argument("--strain", type=strain, default=-0.01, help="strain along x (negative: compression)")
    young.add_argument("--seed", type=seed, default=1, help="random seed of the network")
    young.add_argument("--plot", default="young_sweep.png", help="with --sweep: plot file ('' for none)")
    for parser_ in (cube, var, young):
        parser_.add_argument("--plan", action="store_true", help="print the scenes, their time and peak memory; "
                             "run nothing")
    add_executor_options(young)
    add_scene_commands(sub, _subcommand)  # run SCENE.toml, pareto
    add_network_command(sub)  # network OUT.npz
    elastic = _subcommand(sub, "elastic", "the 6 x 6 elastic tensor of a periodic network, affine and relaxed, "
                          "with K, G, E, nu", _elastic, ("json",))
    elastic.add_argument("network", type=network_file, help="periodic network file (Network.save's .npz)")
    dispersion_of = elastic.add_mutually_exclusive_group()
    dispersion_of.add_argument("--D", type=dispersion, help="dispersion fraction; none given: the file's D, else 0")
    dispersion_of.add_argument("--nu", type=poisson_ratio, help="or set D from this Poisson ratio (Eq. 12)")
    elastic.add_argument("--affine", action="store_true", help="the affine (unrelaxed) tensor only")
    elastic.add_argument("--solver", choices=("auto", "iterative", "direct"), default="auto",
                         help="the relaxation's linear solve: sparse LU, Krylov, or auto (LU for small networks, "
                              "else Krylov with LU as fallback; ase_msm.static.policy)")
    elastic.add_argument("--json", metavar="FILE", help="write the tensors and moduli as JSON")
    return parser


@one_blas_thread  # every command: BLAS pinned to one thread around the numba work (ase_msm.base.threads)
def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "young" and not args.sweep:
        args.plot = ""  # only the sweep draws
    check_outputs(args.command_parser, args, *args.outputs)
    if not (getattr(args, "plan", False) or getattr(args, "from_samples", None)):
        compile_notice(args.quiet)  # a cold numba cache: say so before the first long silence
    try:
        with quiet(args):
            return args.run(args)
    except (KeyboardInterrupt, SystemError) as error:  # files are written atomically: nothing partial is left
        if isinstance(error, SystemError) and not isinstance(error.__context__, KeyboardInterrupt):
            raise  # (numba reports a Ctrl-C inside compiled code as a SystemError over the KeyboardInterrupt)
        print(f"ase-msm {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
