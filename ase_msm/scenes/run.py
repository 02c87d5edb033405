"""Run a scene: exactly the planned effects (``plan.effects``), each timed and logged, into a report.

A report holds ``effects`` (the names of the computations that ran, in order), ``times``
(wall seconds per effect and ``total``), ``cpu_times`` (this process's CPU seconds, the
measure that a shared machine's load does not inflate), ``metrics`` (keyed by output name,
each filed when its last effect has run), ``cached`` / ``cached_cpu`` (the seconds of
effects a sweep's cache supplied instead), ``counts``, ``files``, ``scene_spec``, ``seeds`` and
``versions`` (``provenance.stamp``: what reruns it) and ``state`` (the network, table, D, final
atoms and material: Python objects, left out of the JSON).
"""
import time
from collections import Counter

from ..base.counters import count
from ..base.threads import one_blas_thread
from .effects import EFFECTS, Context, line_points  # noqa: F401  (line_points: the runner's probe line)
from .outputs import OUTPUTS, paths
from .plan import cache_keys, check_memory, effects, estimate, size
from .provenance import stamp
from .sections import Scene


class _Log:
    def __init__(self, name, logfile):
        self.name, self.out = name, logfile

    def __call__(self, text):
        if self.out is not None:
            self.out.write(f"{self.name}: {time.strftime('%H:%M:%S')} {text}\n")
            self.out.flush()


class Runner:
    """One scene's run: ``effect(name, fn)`` times fn, records it and logs a line."""

    def __init__(self, scene, logfile=None, cache=None):
        self.scene, self.log = scene, _Log(scene.name, logfile)
        self.cache = {} if cache is None else cache
        self.report = dict(scene=scene.name, effects=[], times={}, cpu_times={}, metrics={}, cached={},
                           cached_cpu={}, counts=Counter(), files={})

    def effect(self, name, fn, key=None, counter=None):
        """fn() as effect ``name``; with a ``key`` a sweep's earlier result is reused;
        ``counter`` names the counter that a computed (not reused) result increments."""
        if key is not None and key in self.cache:
            value, seconds, cpu = self.cache[key]
            self.report["cached"][name], self.report["cached_cpu"][name] = seconds, cpu
            self.log(f"{name:<22} cached")
            return value
        t0, c0 = time.perf_counter(), time.process_time()
        value = fn()
        seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
        self.report["effects"].append(name)
        self.report["times"][name], self.report["cpu_times"][name] = seconds, cpu
        self.log(f"{name:<22} {seconds:8.3f} s")
        if counter is not None:
            count(counter)
            self.report["counts"][counter] += 1
        if key is not None:
            self.cache[key] = (value, seconds, cpu)
        return value


@one_blas_thread  # BLAS pinned to one thread around the numba work (ase_msm.base.threads)
def run_scene(scene, logfile=None, cache=None, overwrite=False):
    """Run a scene: only the effects its outputs need.

    Parameters
    ----------
    scene : Scene
        A validated scene (``load_scene``, ``scene_from_dict``).
    logfile : file-like, optional
        Where each effect logs a timed line (None: silent).
    cache : dict, optional
        A sweep's shared results: an effect whose key (``plan.cache_keys``) is in it is
        taken from it instead of computed.
    overwrite : bool
        Replace the scene's output files if they exist (default: refuse, FileExistsError).

    Returns
    -------
    dict
        The report (module docstring).

    Raises
    ------
    TypeError
        ``scene`` is not a Scene (``load_scene`` returns ``(raw, scene)``: pass the second).
    SceneError
        The scene cannot run as written (its network cannot be built, a periodic file with
        loaded outputs, a tuning option the method refuses, ...); ``plan.MemoryLimitError``
        (a SceneError), before any work, when its estimated peak memory exceeds the free
        memory or ``limits.memory_gb``.
    """
    if not isinstance(scene, Scene):
        hint = " (load_scene returns (raw, scene): pass the scene)" if isinstance(scene, tuple) else ""
        raise TypeError(f"run_scene takes a Scene, got a {type(scene).__name__}{hint}")
    peak = check_memory(scene)
    run = Runner(scene, logfile, cache)
    nodes, springs = size(scene)
    run.log(f"~{nodes} nodes, ~{springs} springs: estimated ~{sum(t for _, t in estimate(scene, set(run.cache))):.2g} s "
            f"and ~{peak / 1e9:.2g} GB at the peak (--plan for the breakdown)")
    report = run.report
    t_start = time.perf_counter()
    ctx = Context(scene, report, paths(scene, overwrite), overwrite)
    keys, pending = cache_keys(scene), list(dict.fromkeys(scene.outputs))
    for name in effects(scene):
        effect = EFFECTS[name]
        value = run.effect(name, lambda: effect.compute(ctx), key=keys.get(name), counter=effect.count)
        ctx.values[name] = value
        if effect.then is not None:
            effect.then(ctx, value)
        for output in [o for o in OUTPUTS if o in pending and all(e in ctx.values for e in OUTPUTS[o].effects)]:
            report["metrics"][output] = OUTPUTS[output].metric(ctx)
            pending.remove(output)
    report["files"] = dict(ctx.paths)
    # the final state, for a database row or a sweep's Figure 3 (not written to the JSON)
    report["state"] = dict(network=ctx.network, springs=ctx.springs, atoms=ctx.network.atoms if ctx.atoms is None else ctx.atoms,
                           material=ctx.material, D=ctx.D)
    report["times"]["total"] = time.perf_counter() - t_start
    report["counts"] = dict(report["counts"])
    return stamp(report, scene)  # the resolved scene, seeds and versions: the report reruns itself


def failed_report(scene, message):
    """The report of a point that did not finish: ``failed`` holds the reason."""
    return dict(scene=scene.name, failed=message, effects=[], times={}, cpu_times={}, metrics={}, cached={},
                cached_cpu={}, counts={}, files={})


def run_group(scenes, logfile=None, overwrite=False, cache=None):
    """Run ``scenes`` in order with one cache of shared effects; [report], one per scene.

    A scene that raises (an Exception) gets ``failed_report`` with the error's type and
    message; the others still run.  The task function of every executor."""
    cache = {} if cache is None else cache
    reports = []
    for scene in scenes:
        try:
            reports.append(run_scene(scene, logfile, cache, overwrite))
        except Exception as error:  # noqa: BLE001 - recorded in the point's report and row, the run goes on
            reports.append(failed_report(scene, f"{type(error).__name__}: {error}"))
    return reports
