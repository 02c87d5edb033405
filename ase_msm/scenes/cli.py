"""``ase-msm run SCENE.toml`` and ``ase-msm pareto``: argparse wiring and the printed report."""
import contextlib
import json
import os
import sys

from .plan import describe


def add_commands(sub):
    """Register ``run`` and ``pareto`` on the ``ase-msm`` subparsers."""
    run = sub.add_parser("run", help="run a scene file (TOML): only the effects its outputs need")
    run.add_argument("scene", help="scene file, e.g. examples/scenes/cube.toml")
    run.add_argument("--json", metavar="FILE", help="write the report (effects, times, metrics) as JSON")
    run.add_argument("--outputs", help="comma-separated outputs replacing the scene's list")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a field by its dotted TOML path, e.g. material.nu=0.4 (repeatable)")
    run.add_argument("--plan", action="store_true", help="print what would be computed and its cost; run nothing")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.add_argument("--overwrite", action="store_true", help="replace existing output files")
    run.set_defaults(run=run_command, subparser=run)
    pareto = sub.add_parser("pareto", help="what accuracy costs in time: the grid of knobs, Pareto fronts marked")
    pareto.add_argument("--quick", action="store_true", help="a small grid (about a minute)")
    pareto.add_argument("--csv", metavar="FILE", help="write the rows as CSV")
    pareto.add_argument("--plot", metavar="FILE", help="plot each measure against time, fronts drawn (PNG)")
    pareto.add_argument("--seeds", type=int, nargs="+", help="the seeds (default: 1 2; --quick: 1)")
    pareto.add_argument("--samples", metavar="FILE", help="append one JSON line per scene run as it finishes")
    pareto.add_argument("--from-samples", metavar="FILE", help="build the table from a samples file; run nothing")
    pareto.add_argument("--quiet", action="store_true", help="no progress lines")
    pareto.add_argument("--overwrite", action="store_true", help="replace existing --csv / --plot files")
    pareto.set_defaults(run=pareto_command, subparser=pareto)


def one_blas_thread():
    """A context pinning BLAS to one thread (its spinning threads stall numba work on shared cores)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


def _refuse_existing(parser, path, overwrite, option):
    if path and os.path.exists(path) and not overwrite:
        parser.error(f"{option} {path} exists; pass --overwrite or choose another name")


def run_command(args):
    from .run import run_scene
    from .spec import SceneError, load_scene
    from .sweep import run_sweep

    parser = args.subparser
    outputs = None if args.outputs is None else [o.strip() for o in args.outputs.split(",") if o.strip()]
    try:
        raw, scene = load_scene(args.scene, args.set, outputs)
    except SceneError as error:
        parser.error(str(error))
    _refuse_existing(parser, args.json, args.overwrite, "--json")
    if args.plan:
        from .spec import sweep_points

        points = sweep_points(raw, scene, args.scene)
        print(f"{len(points)} scene(s)" + (f" over the sweep {list(scene.sweep)}" if scene.sweep else ""))
        for _, sub in points[:3]:
            print(describe(sub))
        if len(points) > 3:
            print(f"... and {len(points) - 3} more like these (a sweep shares networks, tables and tunings)")
        return 0
    log = None if args.quiet else sys.stdout
    try:
        if scene.sweep:
            results = run_sweep(raw, scene, args.scene, log, args.overwrite)
        else:
            results = [({}, run_scene(scene, log, overwrite=args.overwrite))]
    except FileExistsError as error:
        parser.error(str(error))
    for point, report in results:
        print(format_report(report, point))
    if args.json:
        from ..files import write_atomically

        plain = [{k: v for k, v in r.items() if k != "atoms"} for _, r in results]
        data = plain[0] if not scene.sweep else [dict(point=p, **r) for (p, _), r in zip(results, plain)]
        write_atomically(args.json, lambda handle: json.dump(data, handle, indent=1, default=float),
                         overwrite=args.overwrite)
        print(f"wrote {args.json}")
    return 0 if all(r.get("relaxation", {}).get("converged", True) and "failed" not in r for _, r in results) else 1


def format_report(report, point=None):
    """The readable report: effects with times, then each output's scalar metrics."""
    lines = [f"== {report['scene']}"]
    if "failed" in report:
        return "\n".join(lines + [f"   failed: {report['failed']}"])
    net = report.get("network", {})
    if net:
        lines.append(f"   network {net['nodes']} nodes, {net['springs']} springs, <S> {net['S']:.2f}")
    if "relaxation" in report:
        r = report["relaxation"]
        lines.append(f"   relaxation {r['steps']} steps, max |F| {r['fmax']:.2e}"
                     + ("" if r["converged"] else "  NOT CONVERGED"))
    times = report["times"]
    lines.append("   effects: " + ", ".join(f"{name} {times[name]:.3f} s" for name in report["effects"]))
    if report.get("cached"):
        lines.append("   reused: " + ", ".join(report["cached"]))
    lines.append(f"   total {times['total']:.3f} s")
    for output, values in report["metrics"].items():
        scalars = {k: v for k, v in values.items() if isinstance(v, (int, float, str)) and not isinstance(v, bool)}
        lines.append(f"   {output:<13} " + "  ".join(
            f"{k} {v:.6g}" if isinstance(v, float) else f"{k} {v}" for k, v in scalars.items()))
    return "\n".join(lines)


def pareto_command(args):
    from .pareto import format_table, pareto_rows, plot_pareto, rows_from_samples, write_csv

    parser = args.subparser
    _refuse_existing(parser, args.csv, args.overwrite, "--csv")
    _refuse_existing(parser, args.plot, args.overwrite, "--plot")
    if args.from_samples:
        try:
            with open(args.from_samples) as handle:
                rows = rows_from_samples(handle.read().splitlines())
        except (OSError, ValueError, KeyError) as error:
            parser.error(f"--from-samples {args.from_samples}: not a readable samples file ({error})")
        if not rows:
            parser.error(f"--from-samples {args.from_samples}: no setting has both a cube and a block sample")
    else:
        _refuse_existing(parser, args.samples, False, "--samples")
        with open(args.samples, "x") if args.samples else contextlib.nullcontext() as samples:
            rows = pareto_rows(quick=args.quick, logfile=None if args.quiet else sys.stdout, samples_file=samples,
                               grid=dict(seeds=tuple(args.seeds)) if args.seeds else None)
    print(format_table(rows))
    if args.csv:
        write_csv(rows, args.csv, args.overwrite)
        print(f"wrote {args.csv}")
    if args.plot:
        plot_pareto(rows, args.plot, args.overwrite)
        print(f"wrote {args.plot}")
    return 0
