"""``ase-msm run SCENE.toml`` and ``ase-msm pareto``: argparse wiring and the printed report.

``add_commands(sub, subcommand)`` registers both with ``ase_msm.cli``'s ``subcommand``
factory, which adds ``--quiet``, ``--overwrite`` and ``--db`` and checks the output files
at parse time (``ase_msm.cli.args``).
"""
import contextlib
import json
import sys

from ..scenes.plan import describe, peak_memory, sweep_seconds, wall_seconds
from .args import positive_float, seed
from .execution import Stream, add_executor_options, finished, open_executor, stream_sweep
from .tables import scene_report


def add_commands(sub, subcommand):
    """Register ``run`` and ``pareto`` on the ``ase-msm`` subparsers."""
    run = subcommand(sub, "run", "run a scene file (TOML): only the effects its outputs need", run_command,
                     ("json",))
    run.add_argument("scene", help="scene file, e.g. examples/scenes/cube.toml; or a JSON report (REPORT.json) or "
                     "a database row (results.db@ID) to rerun the scene it holds")
    run.add_argument("--json", metavar="FILE", help="write the report (effects, times, metrics, the resolved scene, "
                     "overrides, seeds, versions) as JSON; `ase-msm run FILE` reruns it")
    run.add_argument("--outputs", dest="output_names", metavar="A,B,...",
                     help="comma-separated outputs replacing the scene's list")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a field by its dotted TOML path, e.g. material.nu=0.4 (repeatable)")
    run.add_argument("--plan", action="store_true", help="print what would be computed, its time and peak memory; "
                     "run nothing")
    add_memory_limit(run)
    add_executor_options(run)
    pareto = subcommand(sub, "pareto", "what accuracy costs in time: the grid of knobs, Pareto fronts marked",
                        pareto_command, ("csv", "plot", "samples"))
    pareto.add_argument("--quick", action="store_true", help="a small grid (about a minute)")
    pareto.add_argument("--seeds", type=seed, nargs="+", help="the seeds (default: 1 2; with --quick: 1)")
    pareto.add_argument("--csv", metavar="FILE", help="write the rows as CSV")
    pareto.add_argument("--plot", metavar="FILE", help="plot each measure against time, fronts drawn (PNG)")
    pareto.add_argument("--samples", metavar="FILE", help="write one JSON line per scene run as it finishes")
    pareto.add_argument("--from-samples", metavar="FILE", help="build the table from a samples file; run nothing")
    pareto.add_argument("--plan", action="store_true", help="print the grid's size, time and peak memory; run nothing")
    add_executor_options(pareto)


def add_memory_limit(parser):
    """``--memory-limit GB``: the scene key ``limits.memory_gb`` (a run is refused when its
    estimated peak exceeds the free memory, or this limit when given)."""
    parser.add_argument("--memory-limit", type=positive_float, metavar="GB",
                        help="run even if the estimated peak memory exceeds the free memory, up to GB "
                             "(the scene key limits.memory_gb)")


def write_state(db, report, scene_key=None, extra=None):
    """One ase.db row (``ase_msm.io.results``) for a scene report's final state; ``scene_key``
    (``ase_msm.scenes.executor.scene_key``) for ``--resume``, ``extra`` metrics added."""
    from ..io.results import write_row
    from ..scenes.provenance import for_row

    state, scene = report["state"], report["scene"]
    calibrated = state.get("D") is not None  # elastic-tune: the row's calculator has the calibrated D
    write_row(db, state["network"], state["springs"], state["atoms"], material=None if calibrated else state["material"],
              D=state["D"] if calibrated else None, scene=scene,
              variant=report.get("variant"), seed=report.get("seed"), scene_key=scene_key, provenance=for_row(report),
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
    sets = list(args.set) + ([f"limits.memory_gb={args.memory_limit}"] if args.memory_limit else [])
    try:
        raw, scene = load_scene(args.scene, sets, outputs)
        if args.plan:
            return print_plan([sub for _, sub in sweep_points(raw, scene, args.scene)],
                              f" over the sweep {list(scene.sweep)}" if scene.sweep else "")
        log = None if args.quiet else sys.stdout
        given = dict(source=args.scene, overrides=list(args.set), outputs=outputs, memory_limit=args.memory_limit,
                     scene=scene.to_dict())
        if scene.sweep:
            return _run_points(args, raw, scene, log, given)
        from ..scenes.executor import scene_key

        key = scene_key(scene)
        if key in finished(args):
            print(f"ase-msm run: --resume: {scene.name} is already in {args.db}, not run", file=sys.stderr)
            return 0
        results = [({}, dict(run_scene(scene, log, overwrite=args.overwrite), input=given))]
    except (SceneError, FileExistsError) as error:
        parser.error(str(error))
    except (ConvergenceError, SpringCollapseError) as error:  # the physics failed, not the command line
        print(f"ase-msm run: {args.scene}: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    if args.db:
        write_state(args.db, dict(results[0][1], variant=scene.stiffness.variant, seed=scene.network.seed), key)
    return _print_results(args, scene, results)


def _run_points(args, raw, scene, log, given):
    """A sweep: its points through the executor, a row each as it arrives, the reports in grid order
    (each holding ``input``, the command's ``given`` source and overrides)."""
    from ..scenes.spec import SceneError

    def write(point, report):
        report["input"] = given
        write_state(args.db, dict(report, variant=scene_of(raw, point.values, "stiffness.variant"),
                                  seed=scene_of(raw, point.values, "network.seed")), point.key)

    def show(point, report):
        print(scene_report(report, point.values))

    try:
        results, streamed = stream_sweep(args, raw, scene, write, args.scene, log, args.overwrite, show)
    except (SceneError, FileExistsError) as error:
        args.command_parser.error(str(error))
    for _, report in results:
        report["input"] = given
    return max(_print_results(args, scene, results, shown=True), streamed)


def _print_results(args, scene, results, shown=False):
    """The reports (unless ``shown`` as they arrived) and --json; 1 if a relaxation did not
    converge or a point failed."""
    for point, report in results if not shown else ():
        print(scene_report(report, point))
    if args.json:
        from ..base.atomic import write_atomically

        plain = [{k: v for k, v in r.items() if k != "state"} for _, r in results]
        data = plain[0] if not scene.sweep else [dict(point=p, **r) for (p, _), r in zip(results, plain)]
        write_atomically(args.json, lambda handle: json.dump(data, handle, indent=1, default=float),
                         overwrite=args.overwrite)
        print(f"wrote {args.json}")
    return 0 if all(r.get("relaxation", {}).get("converged", True) and "failed" not in r for _, r in results) else 1


def print_plan(scenes, what=""):
    """``--plan``: the first scenes' effects, time and memory (``plan.describe``), and for several
    the total (shared effects counted once), its wall time at the current load and the peak."""
    print(f"{len(scenes)} scene(s){what}")
    for sub in scenes[:3]:
        print(describe(sub))
    if len(scenes) > 3:
        print(f"... and {len(scenes) - 3} more like these")
    if len(scenes) > 1:
        total = sweep_seconds(scenes)
        print(f"all {len(scenes)}: ~{total:.3f} s (networks, tables, tunings and relaxations that scenes share counted "
              f"once; ~{wall_seconds(total):.1f} s of wall time at the current load); peak memory "
              f"~{max(peak_memory(sub) for sub in scenes) / 1e9:.3f} GB")
    return 0


def scene_of(raw, point, key):
    """A dotted key's value at a sweep point (the point's, else the file's, else None)."""
    if key in point:
        return point[key]
    section, name = key.split(".")
    return raw.get(section, {}).get(name)


def pareto_command(args):
    from ..scenes.pareto import rows_from_samples, write_csv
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
        code = 0
    else:
        if args.plan:
            return pareto_plan(args)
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


def pareto_plan(args):
    """``pareto --plan``: the grid's size, its estimated time (shared effects counted once
    per task: one network, material and variant, as the run shares them) and peak memory."""
    from ..base.memory import free_memory, gigabytes
    from ..scenes.pareto import pareto_points
    from ..scenes.plan import estimate

    groups = pareto_points(args.quick, dict(seeds=tuple(args.seeds)) if args.seeds else None)[1]
    seconds = 0.0
    for group in groups:
        seen = set()
        seconds += sum(t for p in group for _, t in estimate(p.scene, seen))
    scenes = [p for group in groups for p in group]
    peak = max(peak_memory(p.scene) for p in scenes)
    cubes = sum(p.values["kind"] == "cube" for p in scenes)
    print(f"pareto grid: {len(scenes)} scene runs ({cubes} cube, {len(scenes) - cubes} block) in {len(groups)} "
          "tasks (one network, material and variant each)")
    print(f"estimated time ~{seconds:.0f} s ({seconds / 60:.1f} min; networks, tunings and relaxations shared within a "
          f"task counted once), ~{wall_seconds(seconds) / 60:.1f} min of wall time at the current load; peak memory "
          f"~{peak / 1e9:.2f} GB ({gigabytes(free_memory())} free now)")
    return 0
