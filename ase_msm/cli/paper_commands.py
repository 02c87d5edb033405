"""``ase-msm demo / cube / variants / young``: the paper's experiments (``ase_msm.scenes.paper``)
run by the scene runner, and their printed tables."""
import os
import sys

import numpy as np

from ..scenes.paper import BLOCK, CUTOFFS, block, cube, demo_scene, metric, swept
from ..scenes.run import run_scene
from ..scenes.spec import sweep_points
from ..scenes.sweep import run_sweep
from ..tuning.registry import PAPER_VARIANTS as VARIANTS
from .plots import VARIANT_METRICS, plot_sweep, plot_variants
from .progress import Progress
from .scene_commands import print_plan

CUBE_COLUMNS = [(("kl_score", "S_kL"), "S_kL"), (("hardy_line", "mean_scaled"), "<s22>s"),
                (("hardy_line", "mean_relaxed"), "<s22>r"), (("strain_line", "Delta_t_relaxed"), "Dt_e22"),
                (("hardy_line", "Delta_t_relaxed"), "Dt_s22"), (("hardy_line", "Delta_relaxed"), "D_s22"),
                (("hardy_line", "Delta_r"), "Dr_s22")]


def _db_row(args, report, variant, seed):
    if getattr(args, "db", None):
        from .scene_commands import write_state

        write_state(args.db, dict(report, variant=variant, seed=seed))


def demo(args):
    """``ase-msm demo``: the paper cube expanded 1 % and relaxed by FIRE; prints the bulk stress."""
    prefix, ext = os.path.splitext(args.output)
    if ext != ".traj":
        args.command_parser.error(f"--output {args.output} must end in .traj")
    print(f"paper cube 10 x 10 x 10, minL 0.46, maxL 0.885, seed {args.seed}")
    report = run_scene(demo_scene(args.seed, args.fmax, prefix), logfile=None if args.quiet else sys.stdout,
                       overwrite=args.overwrite)
    _db_row(args, report, "k const", args.seed)
    net, bulk, relax = report["network"], report["metrics"]["bulk_stress"], report["relaxation"]
    print(f"nodes {net['nodes']}  springs {net['springs']}  springs per inner node {net['S']:.2f}")
    print(f"mean diagonal bulk virial stress: scaled {bulk['mean_diagonal_scaled']:.4f}  "
          f"relaxed {bulk['mean_diagonal']:.4f}  (theory {bulk['theory']:.4f}; "
          f"first order 3 K eps = {3 * 100.0 * 0.01:.1f}; paper: about 3.0 -> 2.8)")
    print(f"relaxed in {relax['steps']} FIRE steps to max |F| {relax['fmax']:.2e}; "
          f"trajectory {args.output} ({report['metrics']['trajectory']['frames']} frames); "
          f"wall time {report['times']['total']:.2f} s")
    return 0 if relax["converged"] else 1


def cube_table(args):
    """``ase-msm cube``: Section 4's Hardy profiles per rule and seed, with means and spreads."""
    if args.plan:
        return print_plan([cube(seed, f"{rule} const", args.K, args.nu, args.strain, args.fmax,
                                outputs=("kl_score", "hardy_line", "strain_line"))
                           for rule in args.rules for seed in args.seeds], f": rules {args.rules} x seeds {args.seeds}")
    print(f"cube scene (Section 4): K={args.K}, nu={args.nu}, strain {args.strain}, seeds {args.seeds}")
    print(f"{'rule':>4} {'seed':>4} " + " ".join(f"{label:>8}" for _, label in CUBE_COLUMNS) + f" {'t_relax':>7}")
    progress = Progress(len(args.rules) * len(args.seeds), "ase-msm cube", quiet=args.quiet)
    for rule in args.rules:
        rows = []
        for seed in args.seeds:
            scene = cube(seed, f"{rule} const", args.K, args.nu, args.strain, args.fmax,
                         outputs=("kl_score", "hardy_line", "strain_line"))
            report = run_scene(scene)
            _db_row(args, report, f"{rule} const", seed)
            rows.append([metric(report, path) for path, _ in CUBE_COLUMNS])
            progress.clear()
            print(f"{rule:>4} {seed:4d} " + " ".join(f"{v:8.4f}" for v in rows[-1])
                  + f" {report['times']['relax']:7.2f}", flush=True)
            progress.advance(note=f"{rule} const, seed {seed}")
        progress.clear()  # the means start on a clean line
        if len(rows) > 1:
            rows = np.array(rows)
            print(f"{rule:>4} mean " + " ".join(f"{v:8.4f}" for v in rows.mean(0)))
            print(f"{rule:>4}  std " + " ".join(f"{v:8.4f}" for v in rows.std(0, ddof=1)))
    progress.close()
    theory = metric(report, ("hardy_line", "theory"))
    print(f"theory: s22 = {theory:.4f} (3 K eps / (1 + eps)^2), e22 = {args.strain}")
    return 0


def _tuning_time(report):
    return report["times"].get("stiffness", 0.0) + sum(v for k, v in report["times"].items() if k.startswith("tuning"))


def variants_table(args):
    """``ase-msm variants``: Figures 11-13, the four variants on the cube."""
    if args.plan:
        return print_plan([sub for seed in args.seeds for _, sub in sweep_points(*swept(
            cube(seed, outputs=("kl_score", "hardy_line", "strain_line")), {"stiffness.variant": list(VARIANTS)}))],
            f": {len(VARIANTS)} variants x seeds {args.seeds}")
    print("Figures 11-13: the cube scene for the four variants (K=100, nu=0.25, 1 % expansion)")
    print(f"{'variant':>9} {'seed':>4} {'S_kL':>8} " + " ".join(f"{m[1][:13]:>13}" for m in VARIANT_METRICS)
          + f" {'t_tune s':>8} {'t_relax s':>9}")
    by_seed = []
    with Progress(len(args.seeds) * len(VARIANTS), "ase-msm variants", quiet=args.quiet) as progress:
        for seed in args.seeds:
            raw, scene = swept(cube(seed, outputs=("kl_score", "hardy_line", "strain_line")),
                                {"stiffness.variant": list(VARIANTS)})

            def finished(point, r, done, total, seed=seed):
                name = point["stiffness.variant"]
                _db_row(args, r, name, seed)
                progress.clear()
                print(f"{name:>9} {seed:4d} {metric(r, ('kl_score', 'S_kL')):8.5f} "
                      + " ".join(f"{metric(r, m[0]):13.5f}" for m in VARIANT_METRICS)
                      + f" {_tuning_time(r):8.3f} {r['times']['relax']:9.2f}", flush=True)  # as each finishes
                progress.advance(note=f"{name}, seed {seed}")
            by_seed.append({point["stiffness.variant"]: r for point, r in run_sweep(raw, scene, on_result=finished)})
    if len(by_seed) > 1:
        for name in by_seed[0]:
            values = np.array([[metric(r[name], m[0]) for m in VARIANT_METRICS] for r in by_seed])
            print(f"{name:>9} mean {'':8} " + " ".join(f"{v:13.5f}" for v in values.mean(0)))
    print("paper: kL const Dt_eps 0.0023, Dr_sigma 0.4, Dt_sigma 0.17; ikL-tune Delta sigma 0.067")
    if args.plot:
        plot_variants(by_seed, args.plot, args.overwrite)
        print(f"wrote {args.plot}")
    return 0


def young_table(args):
    """``ase-msm young``: Section 6's E of the block; ``--sweep`` Figure 14."""
    from ..model.material import Material

    print(f"Section 6: block {tuple(BLOCK)} compressed {args.strain} along x, x-borders frozen; "
          f"E_theory = {Material(K=100.0, nu=args.nu).E:.2f}")
    sweep = {"stiffness.variant": list(VARIANTS)}
    if args.sweep:
        sweep = {"network.cutoff": list(CUTOFFS), **sweep}
    raw, scene = swept(block(args.seed, nu=args.nu, strain=args.strain, outputs=("young",)), sweep)
    if args.plan:
        return print_plan([sub for _, sub in sweep_points(raw, scene)], f" over {list(sweep)}")
    n_points = len(CUTOFFS) * len(VARIANTS) if args.sweep else len(VARIANTS)
    if args.sweep:
        print(f"{'cutoff':>6} {'<S>':>6} {'variant':>9} {'E/E_th':>7} {'F/A':>7} {'t s':>6}")
    rows = []

    def finished(point, r, done, total):
        progress.clear()
        name = point["stiffness.variant"]
        if not args.sweep:
            if done == 1:
                net = r["network"]
                print(f"Network({net['nodes']} nodes, {net['springs']} springs, {net['S']:.2f} springs per inner "
                      "node)")
                print(f"{'variant':>9} {'E Eq.24':>8} {'E/E_th':>7} {'F/A E/E_th':>10} {'t s':>6}")
            _db_row(args, r, name, args.seed)
            y = r["metrics"]["young"]
            print(f"{name:>9} {y['E']:8.2f} {y['E_ratio']:7.4f} {y['E_plain_ratio']:10.4f} "
                  f"{_tuning_time(r) + r['times']['relax']:6.2f}", flush=True)
        elif "failed" in r:
            print(f"{point['network.cutoff']:6.3f} {'':>6} {name:>9}  failed: {r['failed'][:90]}", flush=True)
        else:
            _db_row(args, r, name, args.seed)
            y, S = r["metrics"]["young"], r["network"]["S"]
            rows.append(dict(S=S, variant=name, ratio=y["E_ratio"]))
            print(f"{point['network.cutoff']:6.3f} {S:6.2f} {name:>9} {y['E_ratio']:7.4f} {y['E_plain_ratio']:7.4f} "
                  f"{_tuning_time(r) + r['times']['relax']:6.2f}" + ("" if r["relaxation"]["converged"] else
                                                                     "  not converged"), flush=True)
        progress.advance(note=", ".join(f"{k.split('.')[-1]} {v}" for k, v in point.items()))

    with Progress(n_points, "ase-msm young", quiet=args.quiet) as progress:
        run_sweep(raw, scene, on_result=finished)
    if not args.sweep:
        return 0
    if args.plot:
        plot_sweep(rows, args.plot, args.overwrite, title=f"Figure 14: block {' x '.join(f'{b:g}' for b in BLOCK)} Å, "
                   f"nu = {args.nu:g}, strain {args.strain:g} along x, seed {args.seed}")
        print(f"wrote {args.plot}")
    return 0
