"""What accuracy costs in time: a grid of knobs over the cube and block scenes, rows with
mean and spread over seeds, and the Pareto-optimal rows of each measure against time.

Each row is one setting (variant, cutoff, probe radius, solver and tolerance, nu); the
cube measures are set against the cube scene's time, the block measures against the
block scene's, and ``t_total`` is their sum.  A stage's time counts in every row that
uses it, even when a sweep's cache shared it between rows (``report['cached']``).  Times are
the process's CPU seconds (numba is serial and BLAS pinned to one thread, so on a quiet
machine they equal the wall time; on a shared one they are not inflated by the others' load);
the samples keep the wall seconds too.
"""
import csv
import itertools
import json

import numpy as np

from ..base.threads import one_blas_thread
from ..tuning.registry import PAPER_VARIANTS as VARIANTS
from .executor import Point, Serial, scene_key
from .spec import scene_from_dict

BOXES = dict(cube_box=[10.0, 10.0, 10.0], block_box=[35.0, 7.5, 7.5])
FULL = dict(seeds=(1, 2), variants=VARIANTS, cutoffs=(0.80, 0.885, 0.97), radii=(1.0, 1.5, 2.5),
            solvers=(("newton", 1e-8), ("newton", 1e-4), ("fire", 1e-3)), nus=(0.45, 0.25, -0.9))
QUICK = dict(seeds=(1,), variants=VARIANTS, cutoffs=(0.885,), radii=(1.0, 1.5),
             solvers=(("newton", 1e-8), ("fire", 1e-3)), nus=(0.25,))
KNOBS = ("variant", "cutoff", "radius", "solver", "fmax", "nu")
# (column, scene, metric path or callable, error used for the front: value -> >= 0)
MEASURES = [("Dt_e22", "cube", ("strain_line", "Delta_t_relaxed"), abs),
            ("Dr_s22", "cube", ("hardy_line", "Delta_r"), abs),
            ("Dt_s22", "cube", ("hardy_line", "Delta_t_relaxed"), abs),
            ("Dt_s22_rel", "cube", lambda r: r["metrics"]["hardy_line"]["Delta_t_relaxed"]
             / r["metrics"]["hardy_line"]["theory"], abs),
            ("bulk_ratio", "cube", ("bulk_stress", "ratio"), lambda v: abs(v - 1)),
            ("fmax_cube", "cube", lambda r: r["relaxation"]["fmax"], abs),
            ("E_ratio", "block", ("young", "E_ratio"), lambda v: abs(v - 1)),
            ("nu_err", "block", ("poisson", "error"), abs),
            ("fmax_block", "block", lambda r: r["relaxation"]["fmax"], abs)]
# the star of the table: on the front of the paper's headline measure, the cube's Hardy stress error
# against its time (the block's measures repeat over the probe radius, so their fronts hold ties)
HEADLINE = ("Dt_s22",)
STAGES = ("network", "tuning", "relax", "hardy", "measure")


def _scene(kind, box, seed, variant, cutoff, radius, solver, fmax, nu):
    cube = kind == "cube"
    return scene_from_dict(dict(
        name=f"{kind} {variant} c{cutoff} R{radius} {solver} {fmax:g} nu{nu} s{seed}",
        outputs=["bulk_stress", "hardy_line", "strain_line"] if cube else ["young", "poisson"],
        network=dict(box=list(box), min_dist=0.46, cutoff=cutoff, seed=seed),
        material=dict(K=100.0, nu=nu), stiffness=dict(variant=variant), hardy=dict(radius=radius),
        load=dict(kind="expand", strain=0.01) if cube else dict(kind="uniaxial", strain=-0.01),
        solver=dict(name=solver, fmax=fmax, max_steps=1000)))


def _stage_times(report, clock="cpu"):
    """Seconds per stage, the cache's shares included: network, tuning (table and tuning),
    relax (load and relaxation), hardy (bond matrix and line profiles), measure (the rest).
    ``clock``: 'cpu' (the process's CPU time: what the run costs, whatever else the machine
    runs) or 'wall'."""
    times, cached = (report["cpu_times"], report["cached_cpu"]) if clock == "cpu" else (report["times"],
                                                                                     report["cached"])
    cost = {**cached, **{k: v for k, v in times.items() if k != "total"}}
    out = dict.fromkeys(STAGES, 0.0)
    for name, seconds in cost.items():
        stage = ("network" if name == "network" else "tuning" if name == "stiffness" or name.startswith("tuning")
                 else "relax" if name in ("load", "relax") else "hardy" if "line" in name else "measure")
        out[stage] += seconds
    return out


def _value(report, where):
    return where(report) if callable(where) else report["metrics"][where[0]][where[1]]


def pareto_points(quick=False, grid=None):
    """(grid, groups): the grid's settings (FULL / QUICK / BOXES, keys overridden by ``grid``)
    and its scene runs as groups of ``executor.Point`` (one network, material and variant each,
    so a group shares its tuning and relaxations; the serial executor also shares the network
    between consecutive groups); a point's ``values`` are its kind, seed and knobs."""
    grid = {**BOXES, **(QUICK if quick else FULL), **(grid or {})}
    groups, index = [], 0
    for seed, cutoff, nu, kind, variant in itertools.product(grid["seeds"], grid["cutoffs"], grid["nus"],
                                                             ("cube", "block"), grid["variants"]):
        group = []
        for (solver, fmax), radius in itertools.product(grid["solvers"], grid["radii"] if kind == "cube" else [None]):
            scene = _scene(kind, grid[f"{kind}_box"], seed, variant, cutoff, radius or 1.5, solver, fmax, nu)
            values = dict(kind=kind, seed=seed, knobs=[variant, cutoff, radius, solver, fmax, nu])
            group.append(Point(index, values, scene, scene_key(scene), scene.name))
            index += 1
        groups.append(group)
    return grid, groups


@one_blas_thread  # BLAS pinned to one thread around the numba work (ase_msm.base.threads)
def pareto_rows(quick=False, logfile=None, grid=None, samples_file=None, on_done=None, executor=None, done=None):
    """The grid's rows (``grid`` overrides keys of FULL / QUICK / BOXES): knobs, then
    ``<measure>``/``<measure>_sd`` and ``t_<kind>_<stage>`` (mean and spread over seeds),
    ``t_cube``, ``t_block``, ``t_total`` and ``front`` (the measures for which the row is
    Pareto-optimal against its scene's time).

    Parameters
    ----------
    quick : bool
        The small grid (QUICK) instead of FULL.
    logfile : file-like, optional
        One line per failed scene run.
    grid : dict, optional
        Keys of FULL / QUICK / BOXES to override (``seeds``, ``cutoffs``, ...).
    samples_file : file-like, optional
        Gets one JSON line per scene run as it finishes (``rows_from_samples`` reads them back).
    on_done : callable, optional
        ``on_done(point, report)`` for every scene run as it finishes (e.g. a database row);
        ``report["sample"]`` is its sample.
    executor : optional
        ``executor.Serial()`` (default) or a ``cluster.DaskExecutor``.
    done : dict, optional
        {scene_key: sample} of runs already made (``--resume``): not run again, their samples used.
    """
    grid, groups = pareto_points(quick, grid)
    done = done or {}
    samples = [done[p.key] for group in groups for p in group if p.key in done]

    def arrived(point, report):
        if "failed" in report:  # the setting gets no row; the run goes on
            if logfile is not None:
                logfile.write(f"pareto: {point.scene.name}: failed: {report['failed']}\n")
        else:
            report["sample"] = _sample(report, point.values["kind"], point.values["seed"], point.values["knobs"])
            samples.append(report["sample"])
            if samples_file is not None:
                samples_file.write(json.dumps(report["sample"]) + "\n")
                samples_file.flush()
        if on_done is not None:
            on_done(point, report)

    todo = [[p for p in group if p.key not in done] for group in groups]
    (executor or Serial()).run([group for group in todo if group], arrived)
    return rows_from_samples(samples, grid["radii"])


def _sample(report, kind, seed, knobs):
    """One scene run, reduced to its knobs, measures and stage times."""
    values = {name: float(_value(report, where)) for name, k, where, _ in MEASURES if k == kind}
    return dict(kind=kind, seed=seed, knobs=knobs, values=values, stages=_stage_times(report),
                wall=_stage_times(report, "wall"))


def rows_from_samples(samples, radii=None):
    """Rows from samples (dicts or JSON lines): a block sample (no radius) serves every radius;
    settings without both a cube and a block sample (an unfinished run) are left out."""
    samples = [json.loads(s) if isinstance(s, str) else s for s in samples]
    radii = radii or sorted({s["knobs"][2] for s in samples if s["kind"] == "cube"})
    by_knobs = {}
    for s in samples:
        for r in ([s["knobs"][2]] if s["kind"] == "cube" else radii):
            key = tuple(s["knobs"][:2] + [r] + s["knobs"][3:])
            by_knobs.setdefault(key, {}).setdefault(s["kind"], {})[s["seed"]] = s
    rows = [_row(knobs, by_kind) for knobs, by_kind in by_knobs.items() if len(by_kind) == 2]
    mark_fronts(rows)
    return rows


def _row(knobs, by_kind):
    row = dict(zip(KNOBS, knobs))
    seeds = sorted(set(by_kind["cube"]) & set(by_kind["block"]))
    for name, kind, _, _ in MEASURES:
        values = np.array([by_kind[kind][seed]["values"][name] for seed in seeds])
        row[name], row[f"{name}_sd"] = float(values.mean()), float(values.std())
    for kind in ("cube", "block"):
        stages = [by_kind[kind][seed]["stages"] for seed in seeds]
        totals = np.array([sum(s.values()) for s in stages])
        for stage in STAGES:
            values = np.array([s[stage] for s in stages])
            if values.any():
                row[f"t_{kind}_{stage}"] = float(values.mean())
        row[f"t_{kind}"], row[f"t_{kind}_sd"] = float(totals.mean()), float(totals.std())
    row["t_total"] = row["t_cube"] + row["t_block"]
    row["seeds"] = len(seeds)
    return row


def mark_fronts(rows):
    """Set row['front'] to the measures for which no other row is at least as good and as fast
    (and better or faster)."""
    for row in rows:
        row["front"] = []
    for name, kind, _, error in MEASURES:
        points = np.array([(row[f"t_{kind}"], error(row[name])) for row in rows])
        for i, row in enumerate(rows):
            dominated = np.any(np.all(points <= points[i], axis=1) & np.any(points < points[i], axis=1))
            if not dominated:
                row["front"].append(name)


def cheapest(rows, measure, bound, **knobs):
    """The fastest row with ``measure`` <= ``bound`` among rows matching ``knobs`` (None if none)."""
    kind = next(k for n, k, _, _ in MEASURES if n == measure)
    error = next(e for n, _, _, e in MEASURES if n == measure)
    fits = [r for r in rows if all(r[k] == v for k, v in knobs.items()) and error(r[measure]) <= bound]
    return min(fits, key=lambda r: r[f"t_{kind}"]) if fits else None


def write_csv(rows, path, overwrite=False):
    from ..base.atomic import write_atomically

    names = list(rows[0])

    def write(handle):
        writer = csv.DictWriter(handle, names)
        writer.writeheader()
        for row in rows:
            writer.writerow(dict(row, front=" ".join(row["front"])))

    write_atomically(path, write, overwrite=overwrite)
