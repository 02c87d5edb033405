"""The ``ase-msm`` command line (BLAS pinned to one thread: ``ase_msm.threads``).

Every physical argument is checked at parse time (``ase_msm.cli_args``): a bad value is an
argparse error (exit code 2, no traceback).  Output files are refused if they exist
(``--overwrite`` replaces them) and are written under a temporary name, renamed only when
the run succeeds.  ``--db FILE`` appends one ase.db row per finished state
(``ase_msm.results``); ``--quiet`` prints nothing but errors.
"""
import argparse
import sys
import time

from .cli_args import (add_common_options, atomic_output, check_outputs, database, poisson_ratio, positive_float,
                       quiet, seed, strain)
from .material import Material
from .network import random_network
from .scenes import VARIANT_METRICS, compare_variants, cube_scene, plot_variants, relax_expanded_cube
from .threads import one_blas_thread

CUBE_COLUMNS = [("S_kL", "S_kL"), ("mean_sigma_scaled", "<s22>s"), ("mean_sigma_relaxed", "<s22>r"),
                ("Delta_t_eps_relaxed", "Dt_e22"), ("Delta_t_sigma_relaxed", "Dt_s22"),
                ("Delta_sigma_relaxed", "D_s22"), ("Delta_r_sigma", "Dr_s22")]


def _write_state(args, network, atoms, material, **keys):
    """One results row for a finished state when --db is given."""
    if args.db:
        from .results import write_row

        write_row(args.db, network, atoms.calc.springs, atoms, material=material, **keys)


def _demo(args):
    t0 = time.perf_counter()
    network = random_network(seed=args.seed)
    print(f"paper cube 10 x 10 x 10, minL 0.46, maxL 0.885, seed {args.seed}: {network}")
    material = Material(K=100.0, nu=0.25)
    with atomic_output(args.output) as trajectory:
        report = relax_expanded_cube(network, material, rule="k", strain=0.01, fmax=args.fmax,
                                     trajectory=trajectory, logfile=None if args.quiet else "-")
    _write_state(args, network, report["atoms"], material, scene="demo", variant="k const", seed=args.seed,
                 metrics=report)
    print(f"nodes {report['nodes']}  springs {report['springs']}  "
          f"springs per inner node {report['springs_per_inner_node']:.2f}")
    print(f"mean diagonal bulk virial stress: scaled {report['sigma_scaled']:.4f}  "
          f"relaxed {report['sigma_relaxed']:.4f}  (theory {report['theory']:.4f}; "
          f"first order 3 K eps = {report['first_order']:.1f}; paper: about 3.0 -> 2.8)")
    print(f"relaxed in {report['steps']} FIRE steps to max |F| {report['fmax']:.2e}; "
          f"trajectory {args.output}; wall time {time.perf_counter() - t0:.2f} s")
    return 0 if report["converged"] else 1


def _cube(args):
    import numpy as np

    material = Material(K=args.K, nu=args.nu)
    print(f"cube scene (Section 4): K={args.K}, nu={args.nu}, strain {args.strain}, seeds {args.seeds}")
    header = f"{'rule':>4} {'seed':>4} " + " ".join(f"{label:>8}" for _, label in CUBE_COLUMNS) + f" {'t_relax':>7}"
    print(header)
    for rule in args.rules:
        rows = []
        for seed in args.seeds:
            network = random_network(seed=seed)
            report = cube_scene(network, material, rule=rule, strain=args.strain, fmax=args.fmax)
            _write_state(args, network, report["atoms"], material, scene="cube", variant=f"{rule} const",
                         seed=seed, metrics=report)
            rows.append([report[key] for key, _ in CUBE_COLUMNS])
            print(f"{rule:>4} {seed:4d} " + " ".join(f"{v:8.4f}" for v in rows[-1]) + f" {report['times']['relax']:7.2f}")
        if len(rows) > 1:
            rows = np.array(rows)
            print(f"{rule:>4} mean " + " ".join(f"{v:8.4f}" for v in rows.mean(0)))
            print(f"{rule:>4}  std " + " ".join(f"{v:8.4f}" for v in rows.std(0, ddof=1)))
    print(f"theory: s22 = {report['theory_sigma']:.4f} (3 K eps / (1 + eps)^2), e22 = {report['theory_eps']}")
    return 0


def _variants(args):
    import numpy as np

    material = Material(K=100.0, nu=0.25)
    print("Figures 11-13: the cube scene for the four variants (K=100, nu=0.25, 1 % expansion)")
    print(f"{'variant':>9} {'seed':>4} {'S_kL':>8} " + " ".join(f"{m[:13]:>13}" for m in VARIANT_METRICS)
          + f" {'t_tune s':>8} {'t_relax s':>9}")
    by_seed = []
    for seed in args.seeds:
        network = random_network(seed=seed)
        reports = compare_variants(network, material)
        by_seed.append(reports)
        for name, r in reports.items():
            _write_state(args, network, r["atoms"], material, scene="cube", variant=name, seed=seed, metrics=r)
            print(f"{name:>9} {seed:4d} {r['S_kL']:8.5f} " + " ".join(f"{r[m]:13.5f}" for m in VARIANT_METRICS)
                  + f" {r['t_tuning']:8.3f} {r['times']['relax']:9.2f}")
    if len(by_seed) > 1:
        for name in by_seed[0]:
            values = np.array([[r[name][m] for m in VARIANT_METRICS] for r in by_seed])
            print(f"{name:>9} mean {'':8} " + " ".join(f"{v:13.5f}" for v in values.mean(0)))
    print("paper: kL const Dt_eps 0.0023, Dr_sigma 0.4, Dt_sigma 0.17; ikL-tune Delta sigma 0.067")
    if args.plot:
        with atomic_output(args.plot) as path:
            plot_variants(by_seed, path)
        print(f"wrote {args.plot}")
    return 0


def _young(args):
    from .young import BLOCK, CUTOFFS, block_compression, connectivity_sweep
    from .tuning import variants

    material = Material(K=100.0, nu=args.nu)
    print(f"Section 6: block {BLOCK} compressed {args.strain} along x, x-borders frozen; "
          f"E_theory = {material.E:.2f}")
    if not args.sweep:
        network = random_network(box=BLOCK, seed=args.seed)
        print(network)
        print(f"{'variant':>9} {'E Eq.24':>8} {'E/E_th':>7} {'F/A E/E_th':>10} {'t s':>6}")
        for name, (springs, tuning) in variants(network, material).items():
            r = block_compression(network, material, springs=springs, strain=args.strain)
            _write_state(args, network, r["atoms"], material, scene="young", variant=name, seed=args.seed,
                         metrics=r)
            print(f"{name:>9} {r['E']:8.2f} {r['ratio']:7.4f} {r['ratio_plain']:10.4f} "
                  f"{tuning.seconds + r['t_relax']:6.2f}")
        return 0
    def on_state(network, springs, row, report):
        _write_state(args, network, report["atoms"], material, scene="young-sweep", variant=row["variant"],
                     seed=args.seed, metrics=row | report)

    rows = connectivity_sweep(CUTOFFS, material, seed=args.seed, strain=args.strain, on_state=on_state)
    print(f"{'cutoff':>6} {'<S>':>6} {'variant':>9} {'E/E_th':>7} {'F/A':>7} {'t s':>6}")
    for row in rows:
        if "failed" in row:
            print(f"{row['cutoff']:6.3f} {row['S']:6.2f} {row['variant']:>9}  failed: {row['failed'][:90]}")
            continue
        print(f"{row['cutoff']:6.3f} {row['S']:6.2f} {row['variant']:>9} {row['ratio']:7.4f} "
              f"{row['ratio_plain']:7.4f} {row['seconds']:6.2f}" + ("" if row["converged"] else "  not converged"))
    if args.plot:
        from .young import plot_sweep

        with atomic_output(args.plot) as path:
            plot_sweep(rows, path)
        print(f"wrote {args.plot}")
    return 0


def _subcommand(sub, name, help, run, outputs=()):
    parser = sub.add_parser(name, help=help, description=help, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_common_options(parser, outputs=bool(outputs))
    parser.add_argument("--db", type=database, default=None, metavar="FILE",
                        help="append one ase.db row per finished state (SQLite for .db; see ase_msm.results)")
    parser.set_defaults(run=run, outputs=("db", *outputs), command_parser=parser)
    return parser


def build_parser() -> argparse.ArgumentParser:
    """The ``ase-msm`` argument parser (every option validated and documented)."""
    parser = argparse.ArgumentParser(prog="ase-msm", description="Disordered mass-spring models (Kot 2021) for ASE",
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = _subcommand(sub, "demo", "expand the paper's cube by 1 %% and relax it (Section 4)", _demo, ("output",))
    demo.add_argument("--seed", type=seed, default=1, help="random seed of the network")
    demo.add_argument("--fmax", type=positive_float, default=1e-6, help="FIRE force tolerance, eV/Å")
    demo.add_argument("--output", default="cube.traj", help="trajectory of the scaled and relaxed frames")
    cube = _subcommand(sub, "cube", "the Section 4 cube scene: Hardy sigma_22, eps_22 along (x, 5, 5)", _cube)
    cube.add_argument("--rules", nargs="+", default=["k", "kL"], choices=["k", "kL"], help="Eq. 15 stiffness rules")
    cube.add_argument("--seeds", nargs="+", type=seed, default=[1], help="random seeds of the networks")
    cube.add_argument("--K", type=positive_float, default=100.0, help="bulk modulus, eV/Å^3")
    cube.add_argument("--nu", type=poisson_ratio, default=0.25, help="Poisson ratio, in (-1, 0.5)")
    cube.add_argument("--strain", type=strain, default=0.01, help="uniform expansion (negative: compression)")
    cube.add_argument("--fmax", type=positive_float, default=1e-8, help="MSMNewton force tolerance, eV/Å")
    var = _subcommand(sub, "variants", "Figures 11-13: k const, kL const, kL-tune, ikL-tune on the cube",
                      _variants, ("plot",))
    var.add_argument("--seeds", nargs="+", type=seed, default=[1], help="random seeds of the networks")
    var.add_argument("--plot", default="variants.png", help="bar plot (needs matplotlib); '' for none")
    young = _subcommand(sub, "young", "Section 6: E of a compressed block (Eq. 24); --sweep for Figure 14",
                        _young, ("plot",))
    young.add_argument("--sweep", action="store_true", help="E / E_theory against connectivity <S>")
    young.add_argument("--nu", type=poisson_ratio, default=0.25, help="Poisson ratio, in (-1, 0.5)")
    young.add_argument("--strain", type=strain, default=-0.01, help="strain along x (negative: compression)")
    young.add_argument("--seed", type=seed, default=1, help="random seed of the network")
    young.add_argument("--plot", default="young_sweep.png", help="with --sweep: plot file ('' for none)")
    return parser


def _version():
    from . import __version__

    return __version__


@one_blas_thread  # every command: BLAS pinned to one thread around the numba work (ase_msm.threads)
def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "young" and not args.sweep:
        args.plot = ""  # only the sweep draws
    check_outputs(args.command_parser, args, *args.outputs)
    with quiet(args):
        return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
