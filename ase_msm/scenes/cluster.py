"""The Dask executor: a ``LocalCluster`` of single-threaded workers, or a running cluster.

``DaskExecutor(workers=N)`` starts N worker processes on this machine, one thread each, with
numba, OpenMP and BLAS pinned to one thread in their environment (``PINNED``) and a
memory limit each (``memory_limit``: bytes or a string such as "2GB"; "auto" splits the
machine's memory between the workers).  ``DaskExecutor(scheduler="tcp://host:8786")``
connects to a cluster someone started (``dask scheduler`` / ``dask worker``, an SSH or
SLURM cluster: docs/distributed.md); each task pins its own threads there.  ``run`` has
the interface of ``executor.Serial.run``: every group is one task (``run_group_remote``),
its reports handed to ``on_done`` in the client as the task finishes, its files written by
the client (``receive``).
"""
import dataclasses
import functools
import io
import os
import shutil
import tempfile

from ..base.atomic import write_atomically
from .outputs import OUTPUTS
from .plan import cache_keys
from .run import failed_report, run_group

INSTALL = "pip install 'ase_msm[distributed]'  (dask and distributed)"
PINNED = {name: "1" for name in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                 "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")}


# the worker's statistical profiler samples the task's thread every 10 ms (for the dashboard's
# profile page): off, so that it takes neither the GIL nor CPU seconds from the scenes
QUIET_WORKER = {"DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}


def _spawn_environ():
    """distributed's nanny sets ``MALLOC_TRIM_THRESHOLD_=65536`` in every worker it spawns
    (``distributed.nanny.pre-spawn-environ``): glibc then gives memory back at once and stops
    raising its mmap threshold, so each of a scene's array temporaries is a fresh mmap that
    page-faults on first touch (9x the page faults, 1.3x the CPU of a cube scene, measured
    in docs/distributed.md).  Our workers keep glibc's defaults; the thread pins stay."""
    import dask

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    return dict(environ, **PINNED)


class MissingDask(ImportError):
    """dask / distributed are not installed; the message says how to install them."""


def _pin_threads():
    import numba
    from threadpoolctl import threadpool_limits

    numba.set_num_threads(1)
    threadpool_limits(limits=1)


# the worker's shared effects of the last network it ran (as ``executor.Serial`` keeps them between
# consecutive groups): a network and what depends on it only, so a worker holds one network at a time
_LAST = {"network": None, "cache": {}}


def _worker_cache(scenes):
    """The cache for a group on this worker: the last group's when it ran on the same network
    (every shared effect's key contains the network's, so sharing changes no number), else a
    fresh one that replaces it."""
    key = cache_keys(scenes[0])["network"] if scenes else None
    if key != _LAST["network"]:
        _LAST["network"], _LAST["cache"] = key, {}
    return _LAST["cache"]


def forget_network():
    """Drop this worker's shared effects (``DaskExecutor.run`` has every worker do it when the
    run ends): the next task builds its network again."""
    _LAST["network"], _LAST["cache"] = None, {}


def run_group_remote(scenes, logged=True):
    """``run_group`` on a worker: threads pinned, files written into a temporary folder and
    returned as bytes ({path as the scene names it: bytes}, under ``report["payload"]``),
    the log captured (``report["log"]``); the client writes both (``receive``).  Consecutive
    groups on one network share its effects (``_worker_cache``)."""
    _pin_threads()
    folder = tempfile.mkdtemp(prefix="ase_msm-")
    cache, reports = _worker_cache(scenes), []
    try:
        for i, scene in enumerate(scenes):
            tmp = os.path.join(folder, f"{i}_" + os.path.basename(scene.files.prefix or "scene"))
            moved = dataclasses.replace(scene, files=dataclasses.replace(scene.files, prefix=tmp))
            log = io.StringIO() if logged else None
            report = run_group([moved], log, cache=cache)[0]
            payload = {}
            for output in scene.outputs:
                for suffix in OUTPUTS[output].files:
                    if os.path.exists(tmp + suffix):
                        with open(tmp + suffix, "rb") as handle:
                            payload[scene.files.prefix + suffix] = handle.read()
            report = _renamed(report, tmp, scene.files.prefix)
            report["scene"], report["payload"], report["log"] = scene.name, payload, log.getvalue() if logged else ""
            reports.append(report)
        return reports
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _renamed(value, tmp, prefix):
    """``value`` with every string that starts with ``tmp`` starting with ``prefix`` instead."""
    if isinstance(value, str):
        return prefix + value[len(tmp):] if value.startswith(tmp) else value
    if isinstance(value, dict):
        return {k: _renamed(v, tmp, prefix) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_renamed(v, tmp, prefix) for v in value)
    return value


def receive(report, logfile=None, overwrite=False):
    """In the client: write a worker report's files (atomically) and its log; the report
    without them."""
    payload = report.pop("payload", {})
    text = report.pop("log", "")
    for path, data in payload.items():
        write_atomically(path, lambda handle, data=data: handle.write(data), overwrite, binary=True)
    if logfile is not None and text:
        logfile.write(text)
        logfile.flush()
    return report


def _distributed():
    try:
        import distributed
    except ImportError as error:
        raise MissingDask(f"the Dask executor needs dask and distributed: {INSTALL}") from error
    return distributed


class DaskExecutor:
    """Points as Dask tasks; ``close()`` (or ``with``) stops a cluster it started.

    Parameters
    ----------
    workers : int, optional
        Start a LocalCluster of this many single-threaded worker processes.
    scheduler : str, optional
        The address of a running Dask scheduler instead (``tcp://host:8786``).
    memory_limit : str or int
        Per worker, for a LocalCluster ("auto": the machine's memory / workers).  A worker
        past 95 % of it is restarted by its nanny; a task whose workers die that way more
        than ``distributed.scheduler.allowed-failures`` times fails, named as over the limit.
    """

    name = "dask"

    def __init__(self, workers=None, scheduler=None, memory_limit="auto"):
        distributed = _distributed()
        if (workers is None) == (scheduler is None):
            raise ValueError(f"give workers or scheduler, not both or neither (workers={workers!r}, "
                             f"scheduler={scheduler!r})")
        self.memory_limit, self.cluster = memory_limit, None
        if memory_limit != "auto":
            from dask.utils import parse_bytes

            try:
                parse_bytes(memory_limit) if isinstance(memory_limit, str) else int(memory_limit)
            except (ValueError, TypeError) as error:
                raise ValueError(f"memory_limit={memory_limit!r}: not a size such as 2GB or 'auto' ({error})") from None
        if workers is not None:
            if not isinstance(workers, int) or workers < 1:
                raise ValueError(f"workers={workers!r}: must be an integer >= 1")
            import dask

            with dask.config.set({"distributed.nanny.pre-spawn-environ": _spawn_environ()}):
                self.cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                        memory_limit=memory_limit, env=dict(PINNED, **QUIET_WORKER),
                                                        dashboard_address=":0", silence_logs=40)
            self.client = distributed.Client(self.cluster, set_as_default=False)
        else:
            try:
                self.client = distributed.Client(scheduler, timeout="10s", set_as_default=False)
            except (OSError, TimeoutError) as error:
                raise ValueError(f"scheduler={scheduler!r}: cannot connect ({error})") from error
        self.workers = len(self.client.scheduler_info(n_workers=-1)["workers"]) if workers is None else workers

    @property
    def dashboard(self):
        """The Dask dashboard's address (None if the scheduler serves none)."""
        return self.client.dashboard_link

    def run(self, groups, on_done, logfile=None, overwrite=False, cache=None):
        """Each group as one task; ``on_done(point, report)`` for its points when it arrives.
        The groups are submitted network by network (first appearance first), so that a
        worker's consecutive tasks share their network (``_worker_cache``), which the workers
        drop when the run ends (a long-lived cluster holds no network between runs); ``cache``
        is the serial executor's and is not used here."""
        first = {}
        for group in groups:
            first.setdefault(cache_keys(group[0].scene)["network"], len(first))
        groups = sorted(groups, key=lambda group: first[cache_keys(group[0].scene)["network"]])
        task = functools.partial(run_group_remote, logged=logfile is not None)
        for i, result in self._finished(task, [[p.scene for p in group] for group in groups]):
            self._arrived(groups[i], result, on_done, logfile, overwrite)
        self.client.run(forget_network)

    def _arrived(self, group, result, on_done, logfile, overwrite):
        if isinstance(result, BaseException):
            result = [failed_report(p.scene, self.failure(result)) for p in group]
        for point, report in zip(group, result):
            on_done(point, receive(report, logfile, overwrite))

    def failure(self, error):
        """A task's failure in words: a KilledWorker names the memory limit when the nanny's
        memory monitor restarted its worker."""
        distributed = _distributed()
        if not isinstance(error, distributed.KilledWorker):
            return f"{type(error).__name__}: {error}"
        events = self.client.get_events("worker-restart-memory")
        last = getattr(error, "last_worker", None)
        address = getattr(last, "address", last)
        memory = [e for _, e in events if address is None or e.get("worker") == address] or [e for _, e in events]
        if memory:
            rss = max(e.get("rss", 0) for e in memory) / 2**20
            return (f"KilledWorker: over its memory limit ({self.memory_limit} per worker; {rss:.0f} MiB in use when "
                    "the nanny restarted it), on every retry: give the workers more memory (--worker-memory) or "
                    "fewer workers")
        return f"KilledWorker: every worker that ran it died ({error})"

    def map(self, function, items, on_done):
        """``on_done(item, result)`` for each item as its task finishes (``result`` is the
        exception if it failed); the tasks run ``function(item)``."""
        for i, result in self._finished(function, items):
            on_done(items[i], result)

    def _finished(self, function, items):
        """(index, result or exception) of ``function(item)`` for each item, as each finishes;
        an interrupted loop cancels the tasks still pending."""
        distributed = _distributed()
        futures = {self.client.submit(function, item, pure=False): i for i, item in enumerate(items)}
        try:
            for future in distributed.as_completed(futures, loop=self.client.loop):
                try:
                    result = future.result()
                except Exception as error:  # noqa: BLE001 - handed to the caller, the others go on
                    result = error
                yield futures[future], result
                future.release()
        finally:
            for future in futures:
                future.cancel()

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def worker_pids(executor):
    """{worker address: pid} of a DaskExecutor's workers."""
    return executor.client.run(os.getpid)
