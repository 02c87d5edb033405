"""``ase-msm demo / cube / variants / young``: the paper's experiments (``ase_msm.scenes.paper``)
run by the scene runner, and their printed tables."""
import os
import sys

import numpy as np

from ..scenes.executor import group_points, points_of
from ..scenes.paper import BLOCK, CUTOFFS, block, cube, demo_scene, metric, swept
from ..scenes.run import run_scene
from ..scenes.spec import sweep_points
from ..scenes.sweep import sweep_grid
from ..tuning.registry import PAPER_VARIANTS as VARIANTS
from .execution import Stream, finished, open_executor, stream_sweep
from .plots import VARIANT_METRICS, plot_sweep, plot_variants
from .scene_commands import print_plan

CUBE_COLUMNS = [(("kl_score", "S_kL"), "S_kL"), (("hardy_line", "mean_scaled"), "<s22>s"),
                (("hardy_line", "mean_relaxed"), "<s22>r"), (("strain_line", "Delta_t_relaxed"), "Dt_e22"),
                (("hardy_line", "Delta_t_relaxed"), "Dt_s22"), (("hardy_line", "Delta_relaxed"), "D_s22"),
                (("hardy_line", "Delta_r"), "Dr_s22")]


def _db_row(args, report, variant, seed, key=None):
    if getattr(args, "db", None):
        from .scene_commands import write_state

        write_state(args.db, dict(report, variant=variant, seed=seed), key)


def _run_points(args, items, show):
    """[(values, scene)] through the executor ``args`` ask for, grouped by network; a database
    row per point as it arrives (``values``: its variant and seed) and its table row printed
    (``show(values, report)``); ({index: (values, report)} of the points run, exit code)."""
    points = points_of(items)
    done = finished(args)
    todo = [p for p in points if p.key not in done]
    reports = {}

    def write(point, report):
        _db_row(args, report, point.values["variant"], point.values["seed"], point.key)

    stream = Stream(args, len(todo), write, show=lambda point, report: show(point.values, report))

    def arrived(point, report):
        reports[point.index] = (point.values, report)
        stream(point, report)

    with open_executor(args) as executor:
        executor.run(group_points(todo), arrived)
    return reports, stream.exit_code(len(points) - len(todo))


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
    items = [(dict(rule=rule, variant=f"{rule} const", seed=seed),
              cube(seed, f"{rule} const", args.K, args.nu, args.strain, args.fmax,
                   outputs=("kl_score", "hardy_line", "strain_line"))) for rule in args.rules for seed in args.seeds]
    rows = {rule: [] for rule in args.rules}

    def show(values, report):
        if "failed" not in report:
            rows[values["rule"]].append([metric(report, path) for path, _ in CUBE_COLUMNS])
            print(f"{values['rule']:>4} {values['seed']:4d} " + " ".join(f"{v:8.4f}" for v in rows[values["rule"]][-1])
                  + f" {report['times']['relax']:7.2f}")

    reports, code = _run_points(args, items, show)
    for rule, values in rows.items():
        if len(values) > 1:
            print(f"{rule:>4} mean " + " ".join(f"{v:8.4f}" for v in np.mean(values, 0)))
            print(f"{rule:>4}  std " + " ".join(f"{v:8.4f}" for v in np.std(values, 0, ddof=1)))
    report = next((r for _, r in reports.values() if "failed" not in r), None)
    if report is None:
        return code
    theory = metric(report, ("hardy_line", "theory"))
    print(f"theory: s22 = {theory:.4f} (3 K eps / (1 + eps)^2), e22 = {args.strain}")
    return code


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
    items = [(dict(seed=seed, variant=point.values["stiffness.variant"]), point.scene) for seed in args.seeds
             for point in sweep_grid(*swept(cube(seed, outputs=("kl_score", "hardy_line", "strain_line")),
                                            {"stiffness.variant": list(VARIANTS)}))]
    runs = {seed: {} for seed in args.seeds}

    def show(values, r):
        if "failed" not in r:
            runs[values["seed"]][values["variant"]] = r
            print(f"{values['variant']:>9} {values['seed']:4d} {metric(r, ('kl_score', 'S_kL')):8.5f} "
                  + " ".join(f"{metric(r, m[0]):13.5f}" for m in VARIANT_METRICS)
                  + f" {_tuning_time(r):8.3f} {r['times']['relax']:9.2f}")

    _, code = _run_points(args, items, show)
    # a seed with a failed (named on stderr) or resumed point gets no mean
    by_seed = [{name: runs[seed][name] for name in VARIANTS} for seed in args.seeds if len(runs[seed]) == len(VARIANTS)]
    if len(by_seed) > 1:
        for name in VARIANTS:
            values = np.array([[metric(r[name], m[0]) for m in VARIANT_METRICS] for r in by_seed])
            print(f"{name:>9} mean {'':8} " + " ".join(f"{v:13.5f}" for v in values.mean(0)))
    print("paper: kL const Dt_eps 0.0023, Dr_sigma 0.4, Dt_sigma 0.17; ikL-tune Delta sigma 0.067")
    if args.plot and by_seed:
        plot_variants(by_seed, args.plot, args.overwrite)
        print(f"wrote {args.plot}")
    return code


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
    def write(point, report):
        _db_row(args, report, point.values["stiffness.variant"], args.seed, point.key)

    rows = []

    def show(point, r):
        name = point.values["stiffness.variant"]
        if not args.sweep:
            if "failed" not in r:
                if not rows:
                    net = r["network"]
                    print(f"Network({net['nodes']} nodes, {net['springs']} springs, {net['S']:.2f} springs per inner "
                          f"node)\n{'variant':>9} {'E Eq.24':>8} {'E/E_th':>7} {'F/A E/E_th':>10} {'t s':>6}")
                y = r["metrics"]["young"]
                rows.append(name)
                print(f"{name:>9} {y['E']:8.2f} {y['E_ratio']:7.4f} {y['E_plain_ratio']:10.4f} "
                      f"{_tuning_time(r) + r['times']['relax']:6.2f}")
            return
        cutoff = point.values["network.cutoff"]
        if "failed" in r:
            print(f"{cutoff:6.3f} {'':>6} {name:>9}  failed: {r['failed'][:90]}")
            return
        y, S = r["metrics"]["young"], r["network"]["S"]
        rows.append(dict(S=S, variant=name, ratio=y["E_ratio"]))
        print(f"{cutoff:6.3f} {S:6.2f} {name:>9} {y['E_ratio']:7.4f} {y['E_plain_ratio']:7.4f} "
              f"{_tuning_time(r) + r['times']['relax']:6.2f}" + ("" if r["relaxation"]["converged"] else
                                                                 "  not converged"))

    if args.sweep:
        print(f"{'cutoff':>6} {'<S>':>6} {'variant':>9} {'E/E_th':>7} {'F/A':>7} {'t s':>6}")
    _, code = stream_sweep(args, raw, scene, write, show=show)
    if args.sweep and args.plot and rows:
        plot_sweep(rows, args.plot, args.overwrite, title=f"Figure 14: block {' x '.join(f'{b:g}' for b in BLOCK)} Å, "
                   f"nu = {args.nu:g}, strain {args.strain:g} along x, seed {args.seed}")
        print(f"wrote {args.plot}")
    return code
