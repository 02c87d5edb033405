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
from .execution import Stream, add_executor_options, finished, open_executor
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
    add_executor_options(run)
    pareto = subcommand(sub, "pareto", "what accuracy costs in time: the grid of knobs, Pareto fronts marked",
                        pareto_command, ("csv", "plot", "samples"))
    pareto.add_argument("--quick", action="store_true", help="a small grid (about a minute)")
    pareto.add_argument("--seeds", type=seed, nargs="+", help="the seeds (default: 1 2; with --quick: 1)")
    pareto.add_argument("--csv", metavar="FILE", help="write the rows as CSV")
    pareto.add_argument("--plot", metavar="FILE", help="plot each measure against time, fronts drawn (PNG)")
    pareto.add_argument("--samples", metavar="FILE", help="write one JSON line per scene run as it finishes")
    pareto.add_argument("--from-samples", metavar="FILE", help="build the table from a samples file; run nothing")
    add_executor_options(pareto)


def write_state(db, report, scene_key=None, extra=None):
    """One ase.db row (``ase_msm.io.results``) for a scene report's final state; ``scene_key``
    (``ase_msm.scenes.executor.scene_key``) for ``--resume``, ``extra`` metrics added."""
    from ..io.results import write_row

    state, scene = report["state"], report["scene"]
    calibrated = state.get("D") is not None  # elastic-tune: the row's calculator has the calibrated D
    write_row(db, state["network"], state["springs"], state["atoms"], material=None if calibrated else state["material"],
              D=state["D"] if calibrated else None, scene=scene,
              variant=report.get("variant"), seed=report.get("seed"), scene_key=scene_key,
              metrics=dict(report["metrics"], **report.get("relaxation", {}), **(extra or {}),
                           times={k.replace(" ", "_").replace("-", "_"): v for k, v in report["times"].items()}))


def run_command(args):
    from ..kernel.calculator import SpringCollapseError
    from ..scenes.run import run_scene
    from ..scenes.spec import SceneError, load_scene, sweep_points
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
            return _run_points(args, raw, scene, log)
        from ..scenes.executor import scene_key

        key = scene_key(scene)
        if key in finished(args):
            print(f"ase-msm run: --resume: {scene.name} is already in {args.db}, not run", file=sys.stderr)
            return 0
        results = [({}, run_scene(scene, log, overwrite=args.overwrite))]
    except (SceneError, FileExistsError) as error:
        parser.error(str(error))
    except (ConvergenceError, SpringCollapseError) as error:  # the physics failed, not the command line
        print(f"ase-msm run: {args.scene}: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    if args.db:
        write_state(args.db, dict(results[0][1], variant=scene.stiffness.variant, seed=scene.network.seed), key)
    return _print_results(args, scene, results)


def _run_points(args, raw, scene, log):
    """A sweep: its points through the executor, a row each as it arrives, the reports in grid order."""
    from ..scenes.spec import SceneError
    from ..scenes.sweep import run_sweep, sweep_grid

    def write(point, report):
        write_state(args.db, dict(report, variant=scene_of(raw, point.values, "stiffness.variant"),
                                  seed=scene_of(raw, point.values, "network.seed")), point.key)

    done = finished(args)
    points = sweep_grid(raw, scene, args.scene)
    skipped = sum(p.key in done for p in points)
    stream = Stream(args, len(points) - skipped, write)
    try:
        with open_executor(args) as executor:
            results = run_sweep(raw, scene, args.scene, log, args.overwrite, executor=executor, on_done=stream,
                                skip=done)
    except (SceneError, FileExistsError) as error:
        args.command_parser.error(str(error))
    code = _print_results(args, scene, results)
    return max(code, stream.exit_code(skipped))


def _print_results(args, scene, results):
    """The reports (and --json); 1 if a relaxation did not converge or a point failed."""
    for point, report in results:
        print(scene_report(report, point))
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
        rows, code = _pareto_run(args)
    print(format_table(rows))
    if args.csv:
        write_csv(rows, args.csv, args.overwrite)
        print(f"wrote {args.csv}")
    if args.plot:
        plot_pareto(rows, args.plot, args.overwrite)
        print(f"wrote {args.plot}")
    return code


def _pareto_run(args):
    """The grid through the executor: a row per scene run as it arrives (its sample kept in the
    row, so that --resume rebuilds the table from the database); (rows, exit code)."""
    from ..scenes.pareto import pareto_points, pareto_rows

    grid = dict(seeds=tuple(args.seeds)) if args.seeds else None
    done = {}
    if args.resume and finished(args):
        from ase.db import connect

        done = {row.scene_key: json.loads(row.pareto_sample) for row in connect(args.db).select("pareto_sample")
                if "failed" not in row}
    points = [p for group in pareto_points(args.quick, grid)[1] for p in group]

    def write(point, report):
        write_state(args.db, dict(report, variant=point.values["knobs"][0], seed=point.values["seed"]), point.key,
                    extra=dict(pareto_sample=json.dumps(report["sample"])))

    skipped = sum(p.key in done for p in points)
    stream = Stream(args, len(points) - skipped, write)
    with open(args.samples, "w") if args.samples else contextlib.nullcontext() as samples, \
            open_executor(args) as executor:
        rows = pareto_rows(quick=args.quick, logfile=None if args.quiet else sys.stdout, samples_file=samples,
                           grid=grid, on_done=stream, executor=executor, done=done)
    return rows, stream.exit_code(skipped)
