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

import numpy as np
from common import argument_parser, best_s, machine

from ase_msm import Material, MSMCalculator, random_network
from ase_msm.analysis.hardy import HardyProbes, default_radius
from ase_msm.analysis.loads import expand
from ase_msm.kernel.forces import spring_virials
from ase_msm.scenes import line_points, run_scene
from ase_msm.scenes.paper import cube

REPEAT = 7
SCENES = {"full": ("kl_score", "bulk_stress", "hardy_line", "strain_line"),
          "no hardy_line": ("kl_score", "bulk_stress", "strain_line"),
          "no line outputs": ("kl_score", "bulk_stress")}
HARDY_LINE = ("line stress scaled", "line stress")
LINE = HARDY_LINE + ("bonds line", "line strain scaled", "line strain")


def main():
    argument_parser(__doc__).parse_args()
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
    touched_vs_all()
    print(f"dropping both line outputs: saves {rest['full'] - rest['no line outputs']:.3f} s (without build), "
          f"{best['full'] - best['no line outputs']:.3f} s (total); their effects take {line:.3f} s")


def touched_vs_all():
    """The line's Hardy stress over the touched springs against the same sum over all springs."""
    network, material = random_network(seed=1), Material(K=100.0, nu=0.25)
    atoms = network.atoms
    atoms.calc = MSMCalculator(network.with_stiffness(material, "k"), material=material)
    expand(atoms, 0.01)
    radius = default_radius(network.springs.rest_length_p)
    probes = HardyProbes(line_points(network, radius), network.positions, network.springs.pairs_p2, radius)
    atoms.calc.spring_tensions(atoms)  # the kernel once, outside both timings

    def all_springs():
        S_p, L_p = atoms.calc.spring_tensions(atoms)
        virial_m6 = probes.bonds @ spring_virials(atoms.positions, atoms.calc.arrays, S_p, L_p)
        return virial_m6 / (probes.volume * np.linalg.det(probes.deformation_gradient(atoms.positions)))[:, None]

    touched, fast = best_s(lambda: probes.stress(atoms), 7)
    full, slow = best_s(all_springs, 7)
    print(f"line stress, 61 probes: {touched * 1e3:.1f} ms over the {probes.touched_p.size} touched springs, "
          f"{full * 1e3:.1f} ms over all {len(network.springs)} (same values to {np.abs(fast - slow).max():.1e})")


if __name__ == "__main__":
    main()
