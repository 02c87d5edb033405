"""Finite bodies beside the periodic cell: E and nu per variant, nu and seed (issue 19).

Bodies (all free, min_dist 0.46, cutoff 0.885, <S> about 17.6; Material(K=100, nu)):

* block    Section 6's 35 x 7.5 x 7.5, compressed 1 % between sliding x-holds
           (``analysis.uniaxial``: x held in x only, minimal pin), E and nu read in the middle third;
* cylinder radius 3 along x, 20 long (carved from a 20 x 6 x 6 block, ``Network.subset``), the same
           load; E over the area pi R^2;
* plate    20 x 6 x 2.5 in pure bending (held x-layers rotated, curvature 0.004/Å), E = M / (I kappa),
           I = W h^3 / 12 (beam theory), kappa fitted in the middle third; its nu is the anticlastic
           ratio (u_y = nu kappa y z), which beam theory needs to be the material's.

Variants: kL const (the material's D), elastic-tune (a periodic 6^3 cell of seed 0 calibrated,
its D and k scale applied to the body), surface-tune (the same bulk calibration plus the
surface grading calibrated on a 16 x 10 x 3 slab of seed 0, ``tuning.surface``).  The
periodic column: the relaxed elastic tensor (``elastic_tensor``) of a 6^3 cell of the body's
seed with kL const.  Prints means and seed spreads (std) and, with ``--markdown``, the tables
of docs/delivers.md; ``--csv`` keeps every row, ``--from-csv`` re-tabulates.

Run: OPENBLAS_NUM_THREADS=1 python benchmarks/surface_delivers.py [--nus ...] [--seeds 1 2 3 4 5]
     [--bodies block cylinder plate] [--csv rows.csv] [--markdown] [--from-csv a.csv ...]
"""
import argparse
import csv
import functools
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from bench_kernel import machine  # noqa: E402

from ase_msm import Material, MSMCalculator, random_network  # noqa: E402
from ase_msm.analysis.elastic import elastic_tensor  # noqa: E402
from ase_msm.analysis.uniaxial import bending_modulus, middle_response, sliding_atoms  # noqa: E402
from ase_msm.scenes.paper import BLOCK  # noqa: E402
from ase_msm.static.newton import MSMNewton  # noqa: E402
from ase_msm.tuning import kl_const  # noqa: E402
from ase_msm.tuning import surface  # noqa: E402
from ase_msm.tuning.surface import surface_tune  # noqa: E402

NUS = (0.45, 0.4, 0.25, 0.0, -0.5, -0.9)
VARIANTS = ("kL const", "elastic-tune", "surface-tune")
BODIES = ("block", "cylinder", "plate")
CURVATURE = 0.004
FIELDS = ("body", "variant", "nu_set", "seed", "E", "nu", "nodes", "seconds", "tune_seconds")


@functools.lru_cache(maxsize=4)
def body(name, seed):
    """(network, area or second moment, kind) of one body."""
    if name == "block":
        net = random_network(box=BLOCK, seed=seed)
        return net, BLOCK[1] * BLOCK[2], "axial"
    if name == "cylinder":
        full = random_network(box=(20.0, 6.0, 6.0), seed=seed)
        r = np.hypot(full.positions[:, 1] - 3.0, full.positions[:, 2] - 3.0)
        return full.subset(r <= 3.0), np.pi * 9.0, "axial"
    net = random_network(box=(20.0, 6.0, 2.5), seed=seed)
    return net, 6.0 * 2.5**3 / 12.0, "bending"


def shared_calibrations(path):
    """Load the calibrations another run saved to ``path`` into ``surface.CACHE``; returns a saver."""
    def load():
        if path and os.path.exists(path):
            with open(path) as handle:
                for key, value in json.load(handle):
                    surface.CACHE.setdefault(tuple(key[:-1]) + (tuple(key[-1]),), tuple(value))

    def save():
        load()
        if path:
            with open(path + ".tmp", "w") as handle:
                json.dump([[list(k), list(v)] for k, v in surface.CACHE.items()], handle)
            os.replace(path + ".tmp", path)
    return load, save


CALIBRATIONS = shared_calibrations(None)


def tables(network, material, variant):
    """(springs, D, tuning seconds) of one variant on a free body."""
    start = kl_const(network, material)[0]
    if variant == "kL const":
        return start, material.D, 0.0
    CALIBRATIONS[0]()
    springs, report = surface_tune(network, start, material)
    if not report.cached:
        CALIBRATIONS[1]()
    if variant == "elastic-tune":  # the same bulk calibration without the surface grading
        springs = start.replace(stiffness=start.stiffness_p * report.scale)
    return springs, report.D, report.seconds


def respond(network, springs, D, geometry, kind):
    """(E, nu) of the relaxed body."""
    atoms = sliding_atoms(network, springs, -0.01 if kind == "axial" else 0.0, D,
                          bending=CURVATURE if kind == "bending" else 0.0)
    MSMNewton(atoms, logfile=None).run(fmax=1e-8, steps=200)
    if kind == "axial":
        r = middle_response(atoms, network.positions, network.box, geometry)
        return r["E"], r["nu"]
    E, _, _, nu_anticlastic = bending_modulus(atoms, network.positions, network.box, geometry)
    return E, nu_anticlastic


def periodic_row(seed, material, side=6.0):
    """The relaxed E / E_set and nu of a periodic cell of ``seed`` with kL const."""
    cell = random_network(box=(side,) * 3, seed=seed, pbc=True)
    atoms = cell.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(kl_const(cell, material)[0], material=material)
    m = elastic_tensor(atoms).moduli
    return m["E"] / material.E, m["nu"]


def rows(args):
    for seed in args.seeds:
        for nu in args.nus:
            material = Material(K=100.0, nu=nu)
            if not args.no_periodic:
                t0 = time.perf_counter()
                E, nu_cell = periodic_row(seed, material)
                yield dict(body="periodic", variant="kL const", nu_set=nu, seed=seed, E=E, nu=nu_cell, nodes=0,
                           seconds=time.perf_counter() - t0, tune_seconds=0.0)
            for name in args.bodies:
                network, geometry, kind = body(name, seed)
                for variant in args.variants:
                    springs, D, tune = tables(network, material, variant)
                    t0 = time.perf_counter()
                    E, nu_body = respond(network, springs, D, geometry, kind)
                    row = dict(body=name, variant=variant, nu_set=nu, seed=seed, E=E / material.E, nu=nu_body,
                               nodes=len(network), seconds=time.perf_counter() - t0, tune_seconds=tune)
                    print("  " + " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                          for k, v in row.items()), flush=True)
                    yield row


def grouped(all_rows):
    keys = sorted({(r["body"], r["variant"], r["nu_set"]) for r in all_rows},
                  key=lambda k: (("periodic",) + BODIES).index(k[0]) * 100 + VARIANTS.index(k[1]) * 10 - k[2])
    for key in keys:
        mine = [r for r in all_rows if (r["body"], r["variant"], r["nu_set"]) == key]
        yield key, mine


def spread(values):
    values = np.asarray(values, dtype=np.float64)
    return float(values.std(ddof=1)) if len(values) > 1 else 0.0


def summary(all_rows):
    print(f"{'body':>9} {'variant':>13} {'nu set':>6} | {'E/E_set':>7} {'+-':>6} {'max|err|':>8} | "
          f"{'nu':>7} {'+-':>6} | seeds | s/relax")
    for (name, variant, nu), mine in grouped(all_rows):
        E = np.array([r["E"] for r in mine])
        n = np.array([r["nu"] for r in mine])
        nu_text = f"{np.mean(n):7.4f} {spread(n):6.4f}" if np.all(np.isfinite(n)) else f"{'-':>7} {'':6}"
        print(f"{name:>9} {variant:>13} {nu:6.2f} | {E.mean():7.4f} {spread(E):6.4f} {np.max(np.abs(E - 1)):8.4f} | "
              f"{nu_text} | {len(mine):5d} | {np.mean([r['seconds'] for r in mine]):.1f}")


def markdown(all_rows):
    """docs/delivers.md's tables: E / E_set (and nu) mean +- seed std, per body, variant and nu."""
    nus = sorted({r["nu_set"] for r in all_rows}, reverse=True)
    print("| body | variant | quantity | " + " | ".join(f"{nu:g}" for nu in nus) + " |")
    print("|---|---|---|" + "---|" * len(nus))
    for name in ("periodic",) + BODIES:
        for variant in VARIANTS:
            mine = [r for r in all_rows if r["body"] == name and r["variant"] == variant]
            if not mine:
                continue
            for quantity in ("E", "nu"):
                cells = []
                for nu in nus:
                    v = np.array([r[quantity] for r in mine if r["nu_set"] == nu])
                    ok = v.size and np.all(np.isfinite(v))
                    cells.append(f"{v.mean():.3f} ± {spread(v):.3f}" if ok else "-")
                if all(c == "-" for c in cells):
                    continue
                label = "E / E_set" if quantity == "E" else "nu"
                print(f"| {name} | {variant} | {label} | " + " | ".join(cells) + " |")


def read_csv(path):
    with open(path, newline="") as handle:
        return [{k: (v if k in ("body", "variant") else float(v)) for k, v in row.items()}
                for row in csv.DictReader(handle)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nus", type=float, nargs="+", default=list(NUS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--bodies", nargs="+", choices=BODIES, default=list(BODIES))
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    parser.add_argument("--csv", help="write every row here")
    parser.add_argument("--from-csv", nargs="+", metavar="CSV", help="tabulate rows written by --csv; compute nothing")
    parser.add_argument("--markdown", action="store_true", help="also print docs/delivers.md's tables")
    parser.add_argument("--calibrations", help="a JSON file of surface-tune calibrations shared between runs")
    parser.add_argument("--no-periodic", action="store_true", help="skip the periodic cell's rows")
    args = parser.parse_args()
    global CALIBRATIONS
    CALIBRATIONS = shared_calibrations(args.calibrations)
    if args.from_csv:
        all_rows = [row for path in args.from_csv for row in read_csv(path)]
    else:
        print(f"machine: {machine()}; nus {args.nus}, seeds {args.seeds}, bodies {args.bodies}")
        t0 = time.perf_counter()
        all_rows = []
        for row in rows(args):
            all_rows.append(row)
            if args.csv:  # every row as it comes: a long run interrupted keeps what it measured
                with open(args.csv, "w", newline="") as handle:
                    writer = csv.DictWriter(handle, FIELDS)
                    writer.writeheader()
                    writer.writerows(all_rows)
        print(f"{len(all_rows)} rows in {time.perf_counter() - t0:.0f} s")
    summary(all_rows)
    if args.markdown:
        markdown(all_rows)


if __name__ == "__main__":
    main()
