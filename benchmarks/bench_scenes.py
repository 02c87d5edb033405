"""What a scene's outputs cost: the paper cube scene with and without its Hardy outputs.

Dropping ``hardy_line`` must save at least the time of its own effects (the two line
stress profiles; with ``strain_line`` dropped too, the line's bond matrix), and must not
repeat the network build or the relaxation.  Each scene runs ``REPEAT`` times,
alternating, from scratch (network build included); the table shows the best total,
the best total without the network build (the noisiest effect), and the Hardy effects'
best times in the full scene.

Run: OPENBLAS_NUM_THREADS=1 python benchmarks/bench_scenes.py
"""
import os

from ase_msm.scenes import run_scene
from ase_msm.scenes.paper import cube
from bench_kernel import machine

REPEAT = 7
SCENES = {"full": ("kl_score", "bulk_stress", "hardy_line", "strain_line"),
          "no hardy_line": ("kl_score", "bulk_stress", "strain_line"),
          "no line outputs": ("kl_score", "bulk_stress")}
HARDY_LINE = ("line stress scaled", "line stress")
LINE = HARDY_LINE + ("bonds line", "line strain scaled", "line strain")


def main():
    print(f"machine: {machine()}")
    print("threads: " + " ".join(f"{k}={os.environ.get(k, 'unset')}" for k in
                                 ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "NUMBA_NUM_THREADS")))
    run_scene(cube(outputs=SCENES["full"]))  # compile the numba kernels outside the timing
    reports = {name: [] for name in SCENES}
    for _ in range(REPEAT):
        for name, outputs in SCENES.items():
            reports[name].append(run_scene(cube(outputs=outputs)))
    best = {name: min(r["times"]["total"] for r in rs) for name, rs in reports.items()}
    rest = {name: min(r["times"]["total"] - r["times"]["network"] for r in rs) for name, rs in reports.items()}
    effect = {e: min(r["times"][e] for r in reports["full"]) for e in LINE}
    print(f"{'scene':>16} {'effects':>7} {'relax/build runs':>16} {'best total s':>12} {'without build s':>15}")
    for name, rs in reports.items():
        runs = f"{rs[0]['effects'].count('relax')}/{rs[0]['effects'].count('network')}"
        print(f"{name:>16} {len(rs[0]['effects']):7d} {runs:>16} {best[name]:12.3f} {rest[name]:15.3f}")
    hardy_line = sum(effect[e] for e in HARDY_LINE)
    line = sum(effect.values())
    print("Hardy effects in the full scene (best s): " + ", ".join(f"{e} {t:.3f}" for e, t in effect.items()))
    print(f"dropping hardy_line:        saves {rest['full'] - rest['no hardy_line']:.3f} s (without build), "
          f"{best['full'] - best['no hardy_line']:.3f} s (total); its effects take {hardy_line:.3f} s")
    print(f"dropping both line outputs: saves {rest['full'] - rest['no line outputs']:.3f} s (without build), "
          f"{best['full'] - best['no line outputs']:.3f} s (total); their effects take {line:.3f} s")


if __name__ == "__main__":
    main()
