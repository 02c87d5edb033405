"""Does a calibration on a periodic network carry over to the finite block of Section 6?

For each nu and seed: elastic-tune (``ase_msm.tuning.calibrate``) a periodic 7^3 network (kL const
start) to the material's relaxed K and nu, giving a kernel D and a common k scale; then the
Section 6 block (35 x 7.5 x 7.5, kL const, 1 % compression along x, x-borders frozen, MSMNewton)
of the same seed, once as the paper builds it (the material's D, Eq. 15 stiffness) and once
with the calibration (that D, k times that scale).  Prints E / E_set (Eq. 24) and the measured
nu of both blocks: what is left after the calibration is the surface's share.

Run: OPENBLAS_NUM_THREADS=1 python benchmarks/calibration_transfer.py [--seeds 1 2 3]
"""
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import argument_parser, machine  # noqa: E402
from network_delivers import NUS  # noqa: E402

from ase_msm import Material, random_network  # noqa: E402
from ase_msm.analysis import measures  # noqa: E402
from ase_msm.analysis.loads import uniaxial_atoms  # noqa: E402
from ase_msm.scenes.paper import BLOCK  # noqa: E402
from ase_msm.static.newton import MSMNewton  # noqa: E402
from ase_msm.tuning import (
    elastic_tune,  # noqa: E402
    kl_const,  # noqa: E402
)

STRAIN = -0.01


def block_response(network, springs, material, D):
    """(E / E_set by Eq. 24, nu from the lateral strain) of the relaxed block run with dispersion D."""
    kernel_material = Material(C=material.C, D=D)  # the calculator reads only D; k is in the table
    atoms = uniaxial_atoms(network, springs, kernel_material, STRAIN, "frozen")
    MSMNewton(atoms, logfile=None).run(fmax=1e-8, steps=1000)
    E = measures.young_modulus(measures.plane_forces(atoms), network.box, STRAIN, material.nu)
    nu = measures.lateral_poisson(network.positions, atoms.positions, network.box)[0]
    return E / material.E, nu


def main():
    parser = argument_parser(__doc__)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--side", type=float, default=7.0, help="the periodic calibration cell")
    args = parser.parse_args()
    print(f"machine: {machine()}; calibration on periodic {args.side:g}^3, block {BLOCK}, seeds {args.seeds}")
    print(f"{'nu set':>6} {'D set':>7} {'D cal':>7} {'k scale':>7} | {'E/E_set':>7} {'nu':>7} (paper block) | "
          f"{'E/E_set':>7} {'nu':>7} (calibrated block) | s")
    for nu in NUS:
        material = Material(K=100.0, nu=nu)
        rows = []
        t0 = time.perf_counter()
        for seed in args.seeds:
            cell = random_network(box=(args.side,) * 3, seed=seed, pbc=True)
            _, report = elastic_tune(cell, kl_const(cell, material)[0], material)
            block = random_network(box=BLOCK, seed=seed)
            springs = kl_const(block, material)[0]
            plain = block_response(block, springs, material, material.D)
            tuned = block_response(block, springs.replace(stiffness=springs.stiffness_p * report.scale), material,
                                   report.D)
            rows.append((report.D, report.scale, *plain, *tuned))
        mean = np.mean(rows, axis=0)
        print(f"{nu:6.2f} {material.D:7.4f} {mean[0]:7.4f} {mean[1]:7.4f} | {mean[2]:7.4f} {mean[3]:7.4f}               | "
              f"{mean[4]:7.4f} {mean[5]:7.4f}                    | {time.perf_counter() - t0:.0f}")


if __name__ == "__main__":
    main()
