"""The execution seam: a multi-point run's points as tasks, in this process or on a Dask cluster.

A *point* is one resolved scene of a sweep, a Pareto grid or an ensemble (``Point``: its
index, its sweep values, the scene and ``scene_key``, the stable hash a database row keeps
so that ``--resume`` can skip it).  Points are run in *groups*, one cache of shared effects
per group (``run.run_scene``'s ``cache``); ``group_points`` groups by network, and every
shared effect's cache key contains the network's, so the grouping loses no sharing.

``Serial()`` runs the groups one after another in this process (the default; it writes
each scene's files as it goes).  ``DaskExecutor(workers=N)`` starts a ``LocalCluster`` of N
single-threaded worker processes (numba, BLAS and OpenMP pinned to one thread in their
environment, a memory limit each); ``DaskExecutor(scheduler=ADDRESS)`` uses a running
cluster.  A group is one Dask task: a worker runs it into a temporary folder and sends the
files back; only the client writes files and calls ``on_done(point, report)``, once per
point, as each group arrives.  A point that raises gets a report with ``failed`` (the
error's type and message) and the others go on; a group whose workers die more often than
``distributed.scheduler.allowed-failures`` fails by name (``KilledWorker``, and the memory
limit when the nanny's memory monitor killed them).  Dask is an optional extra:
``pip install 'ase_msm[distributed]'`` (``MissingDask`` otherwise).
"""
import hashlib
import json
from dataclasses import dataclass

from .cluster import INSTALL, PINNED, DaskExecutor, MissingDask  # noqa: F401  (the seam's names)
from .plan import cache_keys
from .run import run_group


@dataclass
class Point:
    """One point of a multi-point run: ``index`` in the run, the sweep ``values`` that made
    it, the resolved ``scene`` and its ``key`` (``scene_key``)."""

    index: int
    values: dict
    scene: object
    key: str
    name: str = ""  # how messages name it (default: the scene's name, with the values unless it shows them)

    @property
    def label(self):
        if self.name:
            return self.name
        if not self.values or self.scene.name.endswith("]"):
            return self.scene.name
        return f"{self.scene.name}[" + ", ".join(f"{k}={v}" for k, v in self.values.items()) + "]"


def scene_key(scene) -> str:
    """A stable key of a resolved scene: the SHA-256 (first 16 hex digits) of its canonical
    JSON (every field, keys sorted), the same in every process and session."""
    text = json.dumps(scene.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def points_of(items):
    """[Point] from [(values, scene)] (``spec.sweep_points``), indexed in order."""
    return [Point(i, dict(values), scene, scene_key(scene)) for i, (values, scene) in enumerate(items)]


def group_points(points):
    """The points grouped by network (first appearance first, order kept within a group)."""
    groups = {}
    for point in points:
        groups.setdefault(cache_keys(point.scene)["network"], []).append(point)
    return list(groups.values())


def executor(workers=None, scheduler=None, memory_limit="auto"):
    """The executor a run asks for: ``Serial()`` without ``workers`` and ``scheduler``, else a
    ``cluster.DaskExecutor`` (MissingDask if dask is not installed).

    Parameters
    ----------
    workers : int, optional
        A LocalCluster of this many single-threaded worker processes.
    scheduler : str, optional
        The address of a running Dask scheduler.
    memory_limit : str or int
        Per LocalCluster worker ("auto": the machine's memory / workers).
    """
    if workers is None and scheduler is None:
        return Serial()
    return DaskExecutor(workers, scheduler, memory_limit)


class Serial:
    """The points one after another in this process (the default executor)."""

    name = "serial"
    dashboard = None
    workers = 1

    def run(self, groups, on_done, logfile=None, overwrite=False, cache=None):
        """Run each group with ``cache`` (default: a fresh one per network; consecutive groups
        on one network share it); ``on_done(point, report)`` after each point."""
        shared, network = cache, None
        for group in groups:
            key = cache_keys(group[0].scene)["network"]
            if cache is None and key != network:
                shared = {}
            network = key
            for point in group:
                on_done(point, run_group([point.scene], logfile, overwrite, shared)[0])

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
