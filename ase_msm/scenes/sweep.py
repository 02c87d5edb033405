"""A sweep: the scene's grid of overrides, run point by point with shared effects."""
from ..io import springview
from ..static.newton import ConvergenceError
from . import writers as scene_files
from .outputs import paths
from .plan import check_memory
from .run import run_scene
from .spec import sweep_points


def run_sweep(raw, scene, source="<scene>", logfile=None, overwrite=False, cache=None, on_result=None):
    """[(point, report)] over the sweep grid; networks, tables, tunings and relaxations that
    several points share are computed once (the later reports list them under ``cached``).
    A point whose relaxation fails gives a report with ``failed`` (the solver's message).
    With ``spring_forces`` the points' slabs are also drawn together, one row each
    (Figure 3: ``<prefix>_springs_sweep.png``).  ``on_result(point, report, done, total)`` is
    called as each point finishes (the command line prints its row then)."""
    cache = {} if cache is None else cache
    points = sweep_points(raw, scene, source)
    together = scene.files.prefix + "_springs_sweep.png"
    if "spring_forces" in scene.outputs and len(points) > 1:
        scene_files.fresh(together, overwrite)
    for point, sub in points:
        if len(scene.sweep):
            sub.name = f"{scene.name}[" + ", ".join(f"{k}={v}" for k, v in point.items()) + "]"
            sub.files.prefix = scene.files.prefix + "".join(f"_{v}" for v in point.values()).replace(" ", "")
        paths(sub, overwrite)  # every point's files and memory are checked before any work
        check_memory(sub)
    results = []
    for point, sub in points:
        try:
            report = run_scene(sub, logfile, cache, overwrite)
        except ConvergenceError as error:
            report = dict(scene=sub.name, failed=str(error), effects=[], times={}, metrics={})
        results.append((point, report))
        if on_result is not None:
            on_result(point, report, len(results), len(points))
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
