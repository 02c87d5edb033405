"""How far from the held faces must E and nu be read?  The Section 6 block's window study.

The block (35 x 7.5 x 7.5, seed 1) at nu = -0.9, where the held faces matter most, with
elastic-tune's calibration (a periodic 6^3 cell of seed 0), compressed 1 %, frozen and
sliding x-holds; ``analysis.uniaxial.window_study``: E / E_set and nu read in central windows
of 10 % to 90 % of the length.

Run: OPENBLAS_NUM_THREADS=1 python benchmarks/window_study.py [--nu -0.9] [--seed 1]
"""
import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from bench_kernel import machine  # noqa: E402

from ase_msm import Material, MSMCalculator, random_network  # noqa: E402
from ase_msm.analysis.loads import uniaxial_atoms  # noqa: E402
from ase_msm.analysis.uniaxial import window_study  # noqa: E402
from ase_msm.scenes.paper import BLOCK  # noqa: E402
from ase_msm.static.newton import MSMNewton  # noqa: E402
from ase_msm.tuning import elastic_tune, kl_const  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nu", type=float, default=-0.9)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    material = Material(K=100.0, nu=args.nu)
    cell = random_network(box=(6.0,) * 3, seed=0, pbc=True)
    _, bulk = elastic_tune(cell, kl_const(cell, material)[0], material)
    block = random_network(box=BLOCK, seed=args.seed)
    start = kl_const(block, material)[0]
    springs = start.replace(stiffness=start.stiffness_p * bulk.scale)
    print(f"machine: {machine()}; block {BLOCK}, seed {args.seed}, nu {args.nu}, D {bulk.D:.4f}, k x {bulk.scale:.4f}")
    for borders in ("frozen", "sliding"):
        atoms = uniaxial_atoms(block, springs, material, -0.01, borders)
        atoms.calc = MSMCalculator(springs, D=bulk.D)
        MSMNewton(atoms, logfile=None).run(fmax=1e-8, steps=200)
        study = window_study(atoms, block.positions, block.box)
        print(f"{borders:>8}: " + "  ".join(f"{m:.2f}: E/E_set {E / material.E:.4f} nu {nu:.4f}"
                                            for m, (E, nu) in study.items()), flush=True)


if __name__ == "__main__":
    main()
