"""The fracture checks of docs/fracture.md against known results (measurements, not timed tests).

  bundle   the equal-load-sharing fibre bundle built as a network (parallel springs between
           rigid plates, force control): the burst-size law D(Delta) ~ Delta^-5/2
  size     edge-notched random bars (mode I, a quarter of the width deep, strengths 1 % +- 50 %)
           of three sizes, several seeds: peak stress and the avalanche-size distribution
  figure2  the inclined-notch test on the cubic lattice and the random network (anisotropy,
           kink angle against the MTS prediction), several seeds and two nu
  shrinkage  the shrinkage scene (a slab on a held substrate, a moving front) on the turned
           lattice and the random network, several seeds: crack count and spacing, anisotropy

Prints markdown tables; ``--json`` writes the numbers too.  Run from the repository root:
``python benchmarks/fracture_checks.py bundle --fibres 5000 --seeds 4``.
"""
import argparse
import json
import os
import time

import numpy as np

FIGURE2 = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples", "scenes", "figure2.toml")
SHRINKAGE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples", "scenes", "shrinkage.toml")

from ase_msm.analysis.fracture.cracks import (
    anisotropy,
    burst_exponent,
    crack_normal,
    els_burst_density,
    kink_angle,
    local_normals,
    mts_kink_angle,
)
from ase_msm.analysis.fracture.driver import FractureRun
from ase_msm.analysis.fracture.specimens import fibre_bundle, notched_bar
from ase_msm.model.material import Material
from ase_msm.model.network import cubic_lattice_network, random_network
from ase_msm.model.strengths import Strengths


def bundle(args):
    sizes, peaks, t0 = [], [], time.process_time()
    for seed in range(args.seeds):
        atoms, springs, loading = fibre_bundle(args.fibres)
        strengths = Strengths.draw(springs, 0.5, "uniform", width=1.999, seed=seed)  # ~ uniform on [0, 1]
        result = FractureRun(atoms, springs, strengths, 0.0, loading).run()
        sizes.append(result.avalanche_sizes()[:-1])  # the last burst is the bundle's collapse
        peaks.append(result.peak[0] / args.fibres)
    sizes = np.concatenate(sizes)
    cpu = time.process_time() - t0
    print("| fibres | seeds | bursts (exact mean) | fit range | exponent | exact ELS over the same bins | "
          "peak load per fibre (ELS: 0.25) | CPU s |")
    print("|---|---|---|---|---|---|---|---|")
    exact_total = args.seeds * args.fibres * els_burst_density(np.arange(1, args.fibres)).sum()
    out = dict(bursts=int(sizes.size), exact_bursts=float(exact_total), fits=[])
    N = args.seeds * args.fibres
    for lo in (1, 10):
        slope, error, bins, density = burst_exponent(sizes, lo, args.largest)
        centre = np.sqrt(bins[:, 0] * (bins[:, 1] - 1))
        exact = np.array([els_burst_density(np.arange(a, b)).mean() for a, b in bins])  # per fibre, per unit size
        w = density * sizes.size * np.diff(bins, axis=1)[:, 0]  # the counts: the same weights as the fit
        A = np.stack([np.ones_like(centre), np.log(centre)], axis=1)
        exact_slope = np.linalg.lstsq(A * np.sqrt(w)[:, None], np.log(exact) * np.sqrt(w), rcond=None)[0][1]
        print(f"| {args.fibres} | {args.seeds} | {sizes.size} ({exact_total:.0f}) | {lo}..{args.largest} | "
              f"{slope:.3f} +- {error:.3f} | {exact_slope:.3f} | {np.mean(peaks):.4f} +- {np.std(peaks):.4f} | {cpu:.0f} |")
        out["fits"].append(dict(range=[lo, args.largest], exponent=slope, error=error, exact=float(exact_slope)))
    _, _, bins, density = burst_exponent(sizes, 1, args.largest)
    print("\n| Delta | bursts | D(Delta)/N measured | exact (Hemmer-Hansen) |\n|---|---|---|---|")
    for (a, b), d in zip(bins, density * sizes.size / N):
        exact = els_burst_density(np.arange(a, b)).mean()
        print(f"| {a}..{b - 1} | {d * N * (b - a):.0f} | {d:.3e} | {exact:.3e} |")
    return out


def _bar(kind, size, seed, nu, angle, width=0.5, value=0.01):
    material = Material(K=100.0, nu=nu)
    lx, ly, lz = size
    if kind == "lattice":
        net = cubic_lattice_network((int(2 * lx), int(2 * ly), int(2 * lz)), spacing=0.5)
    else:
        net = random_network(box=(lx, ly, lz), seed=seed)
    springs = net.with_stiffness(material)
    depth = 0.25 * ly
    atoms, table, loading = notched_bar(net, springs, depth, angle)
    strengths = Strengths.draw(table, value, "uniform", width=width, seed=100 + seed)
    run = FractureRun(atoms, table, strengths, material.D, loading, drop_fraction=0.05)
    t0 = time.process_time()
    result = run.run()
    broken = result.broken_p
    x_n3 = run.reference_n3
    pairs = table.pairs_p2[broken]
    mid = 0.5 * (x_n3[pairs[:, 0]] + x_n3[pairs[:, 1]])
    u = np.array([[r["ux"], r["uy"], r["uz"]] for r in result.rows if r["kind"] == "break"])
    t = np.array([np.sin(np.radians(angle)), np.cos(np.radians(angle))])
    tip = np.array([0.5 * lx, 0.0]) + depth * t
    A, dA = anisotropy(u)
    normals = local_normals(mid, 1.0)
    An, dAn = anisotropy(normals) if len(normals) else (float("nan"), float("nan"))
    return dict(kind=kind, seed=seed, nu=nu, springs=len(table), breaks=result.breaks, status=result.status,
                peak=result.peak[0], stress=result.peak[0] / (ly * lz), work=result.work(), anisotropy=A,
                anisotropy_error=dA, normal_anisotropy=An, normal_anisotropy_error=dAn, normal_angle=crack_normal(mid)[1], kink=kink_angle(mid, tip, angle, 0.4 * ly),
                mts=mts_kink_angle(angle), cpu=time.process_time() - t0,
                avalanches=result.avalanche_sizes().tolist())


def figure2(args):
    """The figure2 scene (examples/scenes/figure2.toml) per nu, network kind and seed (the random
    network's and the strengths'), the lattice turned by ``--lattice-angle`` against the load."""
    import tempfile

    from ase_msm.scenes import load_scene, run_scene

    rows, folder = [], tempfile.mkdtemp(prefix="figure2-")
    lx, ly, lz = args.size or (8.0, 4.0, 2.0)
    print(f"lattice turned {args.lattice_angle} degrees about z; notch {args.angle} degrees; box {(lx, ly, lz)}")
    print("| network | nu | seed | springs | breaks | status | peak (eV/Å) | A directions | A local normals | plane normal to axis (deg) | "
          "kink (deg) | MTS (deg) | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for nu in args.nu:
        for kind in ("lattice", "random"):
            for seed in range(1, args.seeds + 1):
                _, scene = load_scene(FIGURE2, ["sweep={}", f"network.kind='{kind}'", f"material.nu={nu}",
                                                f"network.seed={seed}", f"fracture.seed={seed}",
                                                f"network.angle={args.lattice_angle}", f"fracture.notch_angle={args.angle}",
                                                f"network.box=[{lx}, {ly}, {lz}]",
                                                f"network.shape=[{int(2 * lx)}, {int(2 * ly)}, {int(2 * lz)}]",
                                                f"files.prefix='{folder}/{kind}_{nu}_{seed}'", "fracture.frames=0"])
                t0 = time.process_time()
                m = run_scene(scene, overwrite=True)["metrics"]["fracture"]
                r = dict(kind=kind, nu=nu, seed=seed, cpu=time.process_time() - t0,
                         **{k: v for k, v in m.items() if not isinstance(v, (list, dict))})
                rows.append(r)
                print(f"| {kind} | {nu} | {seed} | {r['springs']} | {r['breaks']} | {r['status']} | {r['peak_load']:.3f} | "
                      f"{r['anisotropy']:.3f} +- {r['anisotropy_error']:.3f} | "
                      f"{r['normal_anisotropy']:.3f} +- {r['normal_anisotropy_error']:.3f} | {r['normal_angle']:.1f} | "
                      f"{r['kink_angle']:.1f} | {r['mts_kink_angle']:.1f} | {r['cpu']:.0f} |", flush=True)
    for kind in ("lattice", "random"):
        mine = [r for r in rows if r["kind"] == kind]
        for key in ("anisotropy", "normal_anisotropy", "kink_angle"):
            values = np.array([r[key] for r in mine], float)
            print(f"{kind}: {key} mean {np.nanmean(values):.3f} +- {np.nanstd(values, ddof=1) / np.sqrt(len(values)):.3f} "
                  f"(standard error over {len(values)} runs)")
    return rows


def shrinkage(args):
    """The shrinkage scene (examples/scenes/shrinkage.toml) per network kind and seed (the random
    network's and the strengths'), in its own box and front unless ``--size`` is given."""
    import tempfile

    from ase_msm.scenes import load_scene, run_scene

    rows, folder = [], tempfile.mkdtemp(prefix="shrinkage-")
    box = args.size or "of the scene"
    print(f"scene {os.path.relpath(SHRINKAGE)}; box {box}; pattern PNGs in {folder}")
    print("| network | seed | springs | breaks | status | largest ratio | cracks across | spacing (Å) | spacing / thickness "
          "| A directions | A crack lines (lines) | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for kind in ("lattice", "random"):
        for seed in range(1, args.seeds + 1):
            overrides = ["sweep={}", f"network.kind='{kind}'", f"network.seed={seed}", f"fracture.seed={seed}",
                         f"files.prefix='{folder}/{kind}_{seed}'"]
            if args.size:
                lx, ly, lz = args.size
                overrides += [f"network.box=[{lx}, {ly}, {lz}]", f"network.shape=[{int(2 * lx)}, {int(2 * ly)}, {int(2 * lz)}]"]
            _, scene = load_scene(SHRINKAGE, overrides)
            t0 = time.process_time()
            m = run_scene(scene, overwrite=True)["metrics"]["shrinkage"]
            r = dict(kind=kind, seed=seed, cpu=time.process_time() - t0,
                     **{k: v for k, v in m.items() if not isinstance(v, (list, dict))})
            rows.append(r)

            def num(key, fmt=".3f"):
                return "-" if r.get(key) is None else format(r[key], fmt)

            lines = (f"{num('line_anisotropy')} +- {num('line_anisotropy_error')} ({r['lines']})" if r["lines"]
                     else "no lines")
            print(f"| {kind} | {seed} | {r['springs']} | {r['breaks']} | {r['status']} | {r['max_ratio']:.2f} | "
                  f"{r['crack_count']:.2f} | {num('crack_spacing', '.2f')} | {num('spacing_over_thickness', '.2f')} | "
                  f"{num('anisotropy')} +- {num('anisotropy_error')} | {lines} | {r['cpu']:.0f} |", flush=True)
    return rows


def size(args):
    rows = []
    print("| box | seed | springs | breaks | status | peak stress (eV/Å^3) | largest avalanche | CPU s |")
    print("|---|---|---|---|---|---|---|---|")
    for scale in args.scales:
        box = (2.0 * scale, scale, 0.5 * scale)
        for seed in range(args.seeds):
            r = _bar("random", box, seed, 0.25, 0.0, width=1.0)
            rows.append(dict(r, scale=scale))
            print(f"| {box} | {seed} | {r['springs']} | {r['breaks']} | {r['status']} | {r['stress']:.4f} | "
                  f"{max(r['avalanches'])} | {r['cpu']:.0f} |", flush=True)
    print("\n| box | seeds | peak stress mean +- std (eV/Å^3) | avalanches | avalanche-size exponent (1..largest/2) |")
    print("|---|---|---|---|---|")
    for scale in args.scales:
        mine = [r for r in rows if r["scale"] == scale]
        stress = np.array([r["stress"] for r in mine])
        sizes = np.concatenate([np.asarray(r["avalanches"][:-1], np.int64) for r in mine])  # the last: failure
        fit = burst_exponent(sizes, 1, max(2, sizes.max() // 2)) if sizes.size > 20 else (float("nan"),) * 2
        print(f"| {(2 * scale, scale, scale / 2)} | {len(mine)} | {stress.mean():.4f} +- {stress.std():.4f} | "
              f"{sizes.size} | {fit[0]:.2f} +- {fit[1]:.2f} |")
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("check", choices=("bundle", "size", "figure2", "shrinkage"))
    parser.add_argument("--fibres", type=int, default=5000)
    parser.add_argument("--largest", type=int, default=200, help="the bundle fit's largest burst size")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--nu", type=float, nargs="+", default=[0.25, -0.5])
    parser.add_argument("--angle", type=float, default=30.0, help="notch angle from the mode I orientation (deg)")
    parser.add_argument("--lattice-angle", type=float, default=22.5,
                        help="figure2: the lattice turned about z against the load (deg; the axes of the measures too)")
    parser.add_argument("--size", type=float, nargs=3, default=None,
                        help="the box (figure2: default 8 4 2; shrinkage: default the scene's)")
    parser.add_argument("--scales", type=float, nargs="+", default=[4.0, 5.0, 6.0])
    parser.add_argument("--json", help="also write the numbers to this file (not over an existing one)")
    args = parser.parse_args()
    if args.json and os.path.exists(args.json):
        parser.error(f"--json {args.json} exists")
    print(f"threads: OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, load average {os.getloadavg()[0]:.1f}")
    out = {"bundle": bundle, "size": size, "figure2": figure2, "shrinkage": shrinkage}[args.check](args)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(out, handle, indent=1, default=float)


if __name__ == "__main__":
    main()
