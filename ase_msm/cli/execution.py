"""The options of every multi-point command (``run`` with a sweep, ``pareto``, ``young --sweep``,
``cube --seeds``, ``variants --seeds``) and the client's side of a run as its points arrive.

``--workers N`` runs the points on a Dask LocalCluster of N single-threaded worker
processes, ``--scheduler ADDRESS`` on a running Dask cluster (``ase_msm.scenes.executor``);
``--resume`` (with ``--db``) skips the points whose scene already has a finished row;
``--progress`` shows the progress lines even when stderr is not a terminal.  ``Stream`` is
the ``on_done(point, report)`` of a command: one database row per point, in its own
transaction, written as the point arrives (a failure's row holds its reason), a progress
line, and the failed points named at the end.
"""
import sys

from .args import positive_int
from .progress import Progress


def add_executor_options(parser):
    """``--workers`` / ``--scheduler``, ``--worker-memory``, ``--resume`` and ``--progress``."""
    group = parser.add_argument_group("execution (Dask: pip install 'ase_msm[distributed]')")
    where = group.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, metavar="N",
                       help="run the points on a Dask LocalCluster of N single-threaded worker processes")
    where.add_argument("--scheduler", metavar="ADDRESS", help="run the points on a running Dask cluster "
                       "(tcp://host:8786)")
    group.add_argument("--worker-memory", default="auto", metavar="SIZE",
                       help="per LocalCluster worker, e.g. 2GB ('auto': the machine's memory / N)")
    group.add_argument("--resume", action="store_true",
                       help="with --db: skip the points whose scene already has a finished row in the database")
    group.add_argument("--progress", action="store_true", help="show progress on stderr even if it is not a terminal")


def open_executor(args):
    """The executor ``args`` ask for; a missing dask or an unreachable scheduler is an
    argparse error (exit 2).  Prints the dashboard's address on stderr for a cluster."""
    from ..scenes.executor import MissingDask, executor

    parser = args.command_parser
    finished(args)
    try:
        chosen = executor(args.workers, args.scheduler, args.worker_memory)
    except MissingDask as error:
        parser.error(f"--workers / --scheduler: {error}")
    except ValueError as error:  # an unreachable scheduler, a memory limit that is not a size
        parser.error(str(error).replace("scheduler=", "--scheduler ").replace("memory_limit=", "--worker-memory "))
    if chosen.dashboard and not args.quiet:
        print(f"ase-msm {args.command}: Dask cluster of {chosen.workers} worker(s), dashboard {chosen.dashboard}",
              file=sys.stderr)
    return chosen


def finished(args):
    """The ``scene_key`` of the finished rows in ``--db`` with ``--resume`` (else none);
    ``--resume`` without ``--db`` is an argparse error."""
    if not getattr(args, "resume", False):
        return set()
    if not args.db:
        args.command_parser.error("--resume skips the points already in the database: give it with --db FILE")
    from ..io.results import finished_keys

    return finished_keys(args.db)


class Stream:
    """``on_done(point, report)`` of a command: a database row per point as it arrives
    (``write(point, report)`` for a finished one, ``results.write_failure`` for a failed
    one), its table row printed (``show(point, report)``, the progress line cleared first),
    a progress line, and the failures kept for ``exit_code``."""

    def __init__(self, args, total, write=None, label=None, show=None):
        self.args, self.write, self.show, self.failed = args, write, show, []
        self.progress = Progress(total, label or args.command, quiet=args.quiet, force=args.progress)

    def __call__(self, point, report):
        db = getattr(self.args, "db", None)
        if "failed" in report:
            self.failed.append((point.label, report["failed"]))
            if db:
                from ..io.results import write_failure

                write_failure(db, point.label, report["failed"], point.key)
        elif db and self.write is not None:
            self.write(point, report)
        if self.show is not None:
            self.progress.clear()
            self.show(point, report)
            sys.stdout.flush()
        self.progress.advance(note=point.label + (" FAILED" if "failed" in report else ""))

    def exit_code(self, skipped=0):
        """0, or 1 after naming the failed points on stderr; says how many were skipped."""
        self.progress.close()
        if skipped and not self.args.quiet:
            print(f"ase-msm {self.args.command}: --resume: {skipped} point(s) already in {self.args.db}, not run",
                  file=sys.stderr)
        for label, reason in self.failed:
            print(f"ase-msm {self.args.command}: {label}: failed: {reason}", file=sys.stderr)
        if self.failed:
            print(f"ase-msm {self.args.command}: {len(self.failed)} point(s) failed: "
                  + "; ".join(label for label, _ in self.failed), file=sys.stderr)
        return 1 if self.failed else 0


def stream_sweep(args, raw, scene, write, source="<scene>", logfile=None, overwrite=False, show=None):
    """A sweep through the executor ``args`` ask for, a database row per point as it arrives
    (``write(point, report)``) and its table row printed (``show(point, report)``), the points
    already in ``--db`` skipped with ``--resume``; ([(point values, report)] in grid order,
    exit code of the stream)."""
    from ..scenes.sweep import run_sweep, sweep_grid

    done = finished(args)
    points = sweep_grid(raw, scene, source)
    skipped = sum(p.key in done for p in points)
    stream = Stream(args, len(points) - skipped, write, show=show)
    with open_executor(args) as executor:
        results = run_sweep(raw, scene, source, logfile, overwrite, executor=executor, on_done=stream, skip=done)
    return results, stream.exit_code(skipped)

