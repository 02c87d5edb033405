"""The ``ase-msm`` command line (BLAS pinned to one thread: ``ase_msm.threads``)."""
import argparse
import os
import sys
import time

from .material import Material
from .network import random_network
from .scenes import VARIANT_METRICS, compare_variants, cube_scene, plot_variants, relax_expanded_cube
from .threads import one_blas_thread

CUBE_COLUMNS = [("S_kL", "S_kL"), ("mean_sigma_scaled", "<s22>s"), ("mean_sigma_relaxed", "<s22>r"),
                ("Delta_t_eps_relaxed", "Dt_e22"), ("Delta_t_sigma_relaxed", "Dt_s22"),
                ("Delta_sigma_relaxed", "D_s22"), ("Delta_r_sigma", "Dr_s22")]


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

    if args.plot and os.path.exists(args.plot):
        sys.exit(f"ase-msm: {args.plot} exists; remove it or choose --plot")
    material = Material(K=100.0, nu=0.25)
    print("Figures 11-13: the cube scene for the four variants (K=100, nu=0.25, 1 % expansion)")
    print(f"{'variant':>9} {'seed':>4} {'S_kL':>8} " + " ".join(f"{m[:13]:>13}" for m in VARIANT_METRICS)
          + f" {'t_tune s':>8} {'t_relax s':>9}")
    by_seed = []
    for seed in args.seeds:
        reports = compare_variants(random_network(seed=seed), material)
        by_seed.append(reports)
        for name, r in reports.items():
            print(f"{name:>9} {seed:4d} {r['S_kL']:8.5f} " + " ".join(f"{r[m]:13.5f}" for m in VARIANT_METRICS)
                  + f" {r['t_tuning']:8.3f} {r['times']['relax']:9.2f}")
    if len(by_seed) > 1:
        for name in by_seed[0]:
            values = np.array([[r[name][m] for m in VARIANT_METRICS] for r in by_seed])
            print(f"{name:>9} mean {'':8} " + " ".join(f"{v:13.5f}" for v in values.mean(0)))
    print("paper: kL const Dt_eps 0.0023, Dr_sigma 0.4, Dt_sigma 0.17; ikL-tune Delta sigma 0.067")
    if args.plot:
        plot_variants(by_seed, args.plot)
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
            print(f"{name:>9} {r['E']:8.2f} {r['ratio']:7.4f} {r['ratio_plain']:10.4f} "
                  f"{tuning.seconds + r['t_relax']:6.2f}")
        return 0
    rows = connectivity_sweep(CUTOFFS, material, seed=args.seed, strain=args.strain)
    print(f"{'cutoff':>6} {'<S>':>6} {'variant':>9} {'E/E_th':>7} {'F/A':>7} {'t s':>6}")
    for row in rows:
        if "failed" in row:
            print(f"{row['cutoff']:6.3f} {row['S']:6.2f} {row['variant']:>9}  failed: {row['failed'][:90]}")
            continue
        print(f"{row['cutoff']:6.3f} {row['S']:6.2f} {row['variant']:>9} {row['ratio']:7.4f} "
              f"{row['ratio_plain']:7.4f} {row['seconds']:6.2f}" + ("" if row["converged"] else "  not converged"))
    if args.plot:
        from .young import plot_sweep

        plot_sweep(rows, args.plot)
        print(f"wrote {args.plot}")
    return 0


@one_blas_thread  # every command: BLAS pinned to one thread around the numba work (ase_msm.threads)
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
    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
