"""A sweep: the scene's grid of overrides, its points run by an executor with shared effects."""
from ..io import springview
from . import writers as scene_files
from .executor import Serial, group_points, points_of
from .outputs import paths
from .plan import check_memory
from .spec import sweep_points


def sweep_grid(raw, scene, source="<scene>"):
    """[Point] of the sweep (``executor.Point``), each named and prefixed by its values."""
    items = sweep_points(raw, scene, source)
    for point, sub in items:
        if len(scene.sweep):
            sub.name = f"{scene.name}[" + ", ".join(f"{k}={v}" for k, v in point.items()) + "]"
            sub.files.prefix = scene.files.prefix + "".join(f"_{v}" for v in point.values()).replace(" ", "")
    return points_of(items)


def run_sweep(raw, scene, source="<scene>", logfile=None, overwrite=False, cache=None, executor=None,
              on_done=None, skip=()):
    """[(point values, report)] over the sweep grid, in grid order.

    Networks, tables, tunings and relaxations that several points share are computed once
    (the later reports list them under ``cached``).  A point that raises gives a report with
    ``failed`` (the error's type and message) and the others go on.  With ``spring_forces``
    the points' slabs are also drawn together, one row each (Figure 3:
    ``<prefix>_springs_sweep.png``).

    Parameters
    ----------
    raw, scene, source
        The scene as read (``load_scene``) and its file name for messages.
    logfile : file-like, optional
        Where each effect logs a line (a worker's lines arrive with its point).
    overwrite : bool
        Replace existing output files (every point's are checked before any work).
    cache : dict, optional
        The serial executor's shared effects (default: one cache per network).
    executor : optional
        ``executor.Serial()`` (default) or a ``cluster.DaskExecutor``.
    on_done : callable, optional
        ``on_done(point, report)`` in this process as each point finishes (a database row).
    skip : collection of str
        ``scene_key`` values of points not to run (``--resume``: those already in the database).
    """
    points = sweep_grid(raw, scene, source)
    together = scene.files.prefix + "_springs_sweep.png"
    if "spring_forces" in scene.outputs and len(points) > 1:
        scene_files.fresh(together, overwrite)
    for point in points:
        paths(point.scene, overwrite)  # every point's files and memory are checked before any work
        check_memory(point.scene)
    arrived = {}

    def done(point, report):
        arrived[point.index] = (point.values, report)
        if on_done is not None:
            on_done(point, report)

    todo = [point for point in points if point.key not in set(skip)]
    (executor or Serial()).run(group_points(todo), done, logfile, overwrite, cache)
    results = [arrived[i] for i in sorted(arrived)]
    drawn = [(point, r["state"]["atoms"]) for point, r in results if "spring_forces" in r["metrics"]]
    if len(drawn) > 1:
        path = together
        labels = [scene_files.slab_label(atoms, scene.files.slab, ", ".join(f"{k.split('.')[-1]} = {v}"
                                                                           for k, v in point.items()))
                  for point, atoms in drawn]
        springview.plot_force_parts([atoms for _, atoms in drawn], path, slab=scene.files.slab, labels=labels,
                                    overwrite=overwrite)
        for _, r in results:
            r["files"]["spring_forces_sweep"] = path
    return results
