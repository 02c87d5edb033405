"""Tuning of the paper cube (Section 5): iterations, S_kL, stop reason and seconds per variant.

Run: python benchmarks/bench_tuning.py [--relax] [--updates] [--seed 1] [--repeat 3]
  (default)  speed table; the paper's single-threaded reference: kL-tune 1 s, ikL-tune 10 s
  --relax    expand 1 %, relax with FIRE: RMS inner-node displacement, bulk virial stress and
             Hardy sigma_22 at the node probes, scaled vs relaxed (Delta_r) and vs theory (Delta_t)
  --updates  ikL-tune stress stage: gradient (force weights) vs the paper's Eq. 23 (steps)
"""
import time

import numpy as np
from ase.optimize import FIRE
from common import argument_parser, machine

from ase_msm import Material, MSMCalculator, random_network, tuning
from ase_msm.analysis.hardy import HardyProbes, bond_matrix, default_radius
from ase_msm.scenes import expand, uniform_expansion_theory

MATERIAL = Material(K=100.0, nu=0.25)
STRAIN = 0.01


def best(function, repeat):
    """(result of the fastest run, its seconds)."""
    runs = []
    for _ in range(repeat):
        t = time.perf_counter()
        result = function()
        runs.append((time.perf_counter() - t, result))
    seconds, result = min(runs, key=lambda run: run[0])
    return result, seconds


def speed(network, repeat):
    kl, _ = tuning.kl_const(network, MATERIAL)
    runs = {"k const": lambda: (network.with_stiffness(MATERIAL, "k"), None),
            "kL const": lambda: tuning.kl_const(network, MATERIAL),
            "kL-tune": lambda: tuning.kl_tune(network, kl, MATERIAL),
            "kL-tune descent": lambda: tuning.kl_tune(network, kl, MATERIAL, method="descent"),
            "ikL-tune": lambda: tuning.ikl_tune(network, kl, MATERIAL)}
    tuning.ikl_tune(network, kl, MATERIAL, max_iter=1)  # compile
    print(f"{'variant':>16} {'iterations':>10} {'S_kL':>10} {'stress err':>10} {'stop':>12} {'seconds':>8}")
    for name, run in runs.items():
        (springs, report), seconds = best(run, repeat)
        iterations = "-" if report is None else report.iterations + sum(s.iterations for s in report.stages)
        stop = "closed form" if report is None else report.stop_reason
        error = f"{report.stress_error[-1]:10.4f}" if report is not None and name == "ikL-tune" else f"{'':>10}"
        print(f"{name:>16} {iterations:>10} {tuning.kl_score(network, springs):10.2e} {error} {stop:>12} {seconds:8.3f}")
    radius = default_radius(kl.rest_length_p)
    probe = tuning.probe_nodes(network, radius)
    _, seconds = best(lambda: bond_matrix(network.positions[probe], network.positions, kl.pairs_p2, radius), repeat)
    print(f"  of ikL-tune: bond matrix of {probe.sum()} node probes (hardy.bond_matrix) {seconds:.3f} s")


def relax(network, springs, probes, fmax=1e-6):
    """Expand by STRAIN, relax the inner nodes with FIRE; what moved and what changed."""
    atoms = network.atoms
    atoms.calc = MSMCalculator(springs, material=MATERIAL)
    expand(atoms, STRAIN)
    x0 = atoms.positions.copy()
    bulk = network.bulk_springs()
    lo, hi = network.bulk_region()
    volume = np.prod(hi - lo) * (1 + STRAIN) ** 3
    scaled = atoms.calc.region_stress(atoms, bulk, volume)[:3].mean(), probes.stress(atoms)[:, 1]
    optimizer = FIRE(atoms, logfile=None)
    optimizer.run(fmax=fmax, steps=100_000)
    relaxed = atoms.calc.region_stress(atoms, bulk, volume)[:3].mean(), probes.stress(atoms)[:, 1]
    shift = np.linalg.norm(atoms.positions - x0, axis=1)[network.inner]
    theory = uniform_expansion_theory(MATERIAL, STRAIN)
    return dict(steps=optimizer.nsteps, rms_shift=np.sqrt(np.mean(shift**2)), bulk_scaled=scaled[0],
                bulk_relaxed=relaxed[0], delta_r=np.sqrt(np.mean((relaxed[1] - scaled[1]) ** 2)),
                delta_t=np.sqrt(np.mean((relaxed[1] - theory) ** 2)))


def relaxation(network):
    radius = default_radius(network.springs.rest_length_p)
    probe = tuning.probe_nodes(network, radius)
    probes = HardyProbes(network.positions[probe], network.positions, network.springs.pairs_p2, radius)
    print(f"theory (scenes.uniform_expansion_theory, 1 %): {uniform_expansion_theory(MATERIAL, STRAIN):.4f}; "
          f"Hardy sigma_22 at {probe.sum()} node probes, radius {radius:.3f}")
    print(f"{'variant':>22} {'S_kL':>9} {'FIRE':>5} {'RMS shift':>10} {'bulk scaled':>11} {'relaxed':>8} "
          f"{'D_r s22':>8} {'D_t s22':>8}")
    out = tuning.variants(network, MATERIAL)
    out["kL-tune, keep_modulus=False"] = tuning.kl_tune(network, out["kL const"][0], MATERIAL, keep_modulus=False)
    for name, (springs, _) in out.items():
        m = relax(network, springs, probes)
        print(f"{name:>22} {tuning.kl_score(network, springs):9.2e} {m['steps']:5d} {m['rms_shift']:10.2e} "
              f"{m['bulk_scaled']:11.4f} {m['bulk_relaxed']:8.4f} {m['delta_r']:8.4f} {m['delta_t']:8.4f}")


def updates(network):
    kl, _ = tuning.kl_const(network, MATERIAL)
    print(f"{'ikL stress stage':>28} {'err start':>9} {'best':>7} {'final':>7} {'S_kL':>9} {'clamped':>7} {'seconds':>7}")
    for label, kwargs in [("gradient, force_weight 1", dict(force_weight=1.0)),
                          ("gradient, force_weight 10", {}),
                          ("gradient, force_weight 100", dict(force_weight=100.0)),
                          ("gradient, 30 iterations", dict(max_iter=30)),
                          ("paper Eq. 23, t = 1/b", dict(update="paper")),
                          ("paper Eq. 23, t = 0.1/b", dict(update="paper", step=0.1)),
                          ("paper Eq. 23, t = 0.03/b", dict(update="paper", step=0.03, max_iter=30))]:
        springs, report = tuning.ikl_tune(network, kl, MATERIAL, **kwargs)
        errors = report.stress_error
        print(f"{label:>28} {errors[0]:9.4f} {np.nanmin(errors):7.4f} {errors[-1]:7.4f} {report.s_kl[-1]:9.2e} "
              f"{report.clamped:7d} {report.seconds:7.2f}")


def main():
    parser = argument_parser(__doc__)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--relax", action="store_true")
    parser.add_argument("--updates", action="store_true")
    args = parser.parse_args()
    network = random_network(seed=args.seed)
    print(f"machine: {machine()}")
    print(f"paper cube, seed {args.seed}: {network}; K = 100, nu = 0.25 (D = 0); best of {args.repeat}")
    speed(network, args.repeat)
    if args.relax:
        relaxation(network)
    if args.updates:
        updates(network)


if __name__ == "__main__":
    main()
