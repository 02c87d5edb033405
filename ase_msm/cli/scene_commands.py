"""``ase-msm run SCENE.toml`` and ``ase-msm pareto``: argparse wiring and the printed report.

``add_commands(sub, subcommand)`` registers both with ``ase_msm.cli``'s ``subcommand``
factory, which adds ``--quiet``, ``--overwrite`` and ``--db`` and checks the output files
at parse time (``ase_msm.cli.args``).
"""
import contextlib
import json
import sys

from ..scenes.plan import describe, sweep_seconds
from .args import seed
from .tables import scene_report


def add_commands(sub, subcommand):
    """Register ``run`` and ``pareto`` on the ``ase-msm`` subparsers."""
    run = subcommand(sub, "run", "run a scene file (TOML): only the effects its outputs need", run_command,
                     ("json",))
    run.add_argument("scene", help="scene file, e.g. examples/scenes/cube.toml")
    run.add_argument("--json", metavar="FILE", help="write the report (effects, times, metrics) as JSON")
    run.add_argument("--outputs", dest="output_names", metavar="A,B,...",
                     help="comma-separated outputs replacing the scene's list")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a field by its dotted TOML path, e.g. material.nu=0.4 (repeatable)")
    run.add_argument("--plan", action="store_true", help="print what would be computed and its cost; run nothing")
    pareto = subcommand(sub, "pareto", "what accuracy costs in time: the grid of knobs, Pareto fronts marked",
                        pareto_command, ("csv", "plot", "samples"))
    pareto.add_argument("--quick", action="store_true", help="a small grid (about a minute)")
    pareto.add_argument("--seeds", type=seed, nargs="+", help="the seeds (default: 1 2; with --quick: 1)")
    pareto.add_argument("--csv", metavar="FILE", help="write the rows as CSV")
    pareto.add_argument("--plot", metavar="FILE", help="plot each measure against time, fronts drawn (PNG)")
    pareto.add_argument("--samples", metavar="FILE", help="write one JSON line per scene run as it finishes")
    pareto.add_argument("--from-samples", metavar="FILE", help="build the table from a samples file; run nothing")


def write_state(db, report):
    """One ase.db row (``ase_msm.io.results``) for a scene report's final state."""
    from ..io.results import write_row

    state, scene = report["state"], report["scene"]
    calibrated = state.get("D") is not None  # elastic-tune: the row's calculator has the calibrated D
    write_row(db, state["network"], state["springs"], state["atoms"], material=None if calibrated else state["material"],
              D=state["D"] if calibrated else None, scene=scene,
              variant=report.get("variant"), seed=report.get("seed"),
              metrics=dict(report["metrics"], **report.get("relaxation", {}),
                           times={k.replace(" ", "_").replace("-", "_"): v for k, v in report["times"].items()}))


def run_command(args):
    from ..kernel.calculator import SpringCollapseError
    from ..scenes.run import run_scene
    from ..scenes.spec import SceneError, load_scene, sweep_points
    from ..scenes.sweep import run_sweep
    from ..static.newton import ConvergenceError

    parser = args.command_parser
    names = args.output_names
    outputs = None if names is None else [o.strip() for o in names.split(",") if o.strip()]
    if outputs == []:
        parser.error(f"--outputs {names!r} names no output; give at least one, e.g. --outputs bulk_stress")
    if args.plan and args.json:
        parser.error("--plan runs nothing, so --json would have no report to write; drop one of them")
    try:
        raw, scene = load_scene(args.scene, args.set, outputs)
        if args.plan:
            points = sweep_points(raw, scene, args.scene)
            print(f"{len(points)} scene(s)" + (f" over the sweep {list(scene.sweep)}" if scene.sweep else ""))
            for _, sub in points[:3]:
                print(describe(sub))
            if len(points) > 3:
                print(f"... and {len(points) - 3} more like these")
            if len(points) > 1:
                print(f"sweep total ~{sweep_seconds([sub for _, sub in points]):.3f} s (networks, tables, tunings and "
                      "relaxations that points share counted once)")
            return 0
        log = None if args.quiet else sys.stdout
        if scene.sweep:
            results = run_sweep(raw, scene, args.scene, log, args.overwrite)
        else:
            results = [({}, run_scene(scene, log, overwrite=args.overwrite))]
    except (SceneError, FileExistsError) as error:
        parser.error(str(error))
    except (ConvergenceError, SpringCollapseError) as error:  # the physics failed, not the command line
        print(f"ase-msm run: {args.scene}: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    for point, report in results:
        print(scene_report(report, point))
        if args.db and "state" in report:
            write_state(args.db, dict(report, variant=scene_of(raw, point, "stiffness.variant"),
                                      seed=scene_of(raw, point, "network.seed")))
    if args.json:
        from ..base.atomic import write_atomically

        plain = [{k: v for k, v in r.items() if k != "state"} for _, r in results]
        data = plain[0] if not scene.sweep else [dict(point=p, **r) for (p, _), r in zip(results, plain)]
        write_atomically(args.json, lambda handle: json.dump(data, handle, indent=1, default=float),
                         overwrite=args.overwrite)
        print(f"wrote {args.json}")
    return 0 if all(r.get("relaxation", {}).get("converged", True) and "failed" not in r for _, r in results) else 1


def scene_of(raw, point, key):
    """A dotted key's value at a sweep point (the point's, else the file's, else None)."""
    if key in point:
        return point[key]
    section, name = key.split(".")
    return raw.get(section, {}).get(name)


def pareto_command(args):
    from ..scenes.pareto import pareto_rows, rows_from_samples, write_csv
    from .plots import plot_pareto
    from .tables import format_table

    parser = args.command_parser
    if args.from_samples:
        try:
            with open(args.from_samples) as handle:
                rows = rows_from_samples(handle.read().splitlines())
        except (OSError, ValueError, KeyError) as error:
            parser.error(f"--from-samples {args.from_samples}: not a readable samples file ({error})")
        if not rows:
            parser.error(f"--from-samples {args.from_samples}: no setting has both a cube and a block sample")
    else:
        on_report = None if not args.db else lambda report: write_state(args.db, report)
        with open(args.samples, "w") if args.samples else contextlib.nullcontext() as samples:
            rows = pareto_rows(quick=args.quick, logfile=None if args.quiet else sys.stdout, samples_file=samples,
                               grid=dict(seeds=tuple(args.seeds)) if args.seeds else None, on_report=on_report)
    print(format_table(rows))
    if args.csv:
        write_csv(rows, args.csv, args.overwrite)
        print(f"wrote {args.csv}")
    if args.plot:
        plot_pareto(rows, args.plot, args.overwrite)
        print(f"wrote {args.plot}")
    return 0
