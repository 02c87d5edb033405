"""A sweep: the scene's grid of overrides, run point by point with shared effects."""
from ..solve import ConvergenceError
from .run import run_scene
from .spec import sweep_points


def run_sweep(raw, scene, source="<scene>", logfile=None, overwrite=False, cache=None):
    """[(point, report)] over the sweep grid; networks, tables, tunings and relaxations that
    several points share are computed once (the later reports list them under ``cached``).
    A point whose relaxation fails gives a report with ``failed`` (the solver's message)."""
    cache = {} if cache is None else cache
    results = []
    for point, sub in sweep_points(raw, scene, source):
        if len(scene.sweep):
            sub.name = f"{scene.name}[" + ", ".join(f"{k}={v}" for k, v in point.items()) + "]"
            sub.files.prefix = scene.files.prefix + "".join(f"_{v}" for v in point.values()).replace(" ", "")
        try:
            report = run_scene(sub, logfile, cache, overwrite)
        except ConvergenceError as error:
            report = dict(scene=sub.name, failed=str(error), effects=[], times={}, metrics={})
        results.append((point, report))
    return results
