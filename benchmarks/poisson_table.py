"""The block's measured Poisson ratio against the nu set (Eq. 12), with the seed-to-seed spread.

The Section 6 block (35 x 7.5 x 7.5, compressed 1 % along x, x-borders frozen) for each
nu and seed; nu is measured from the lateral strain in the block's middle third
(``measures.lateral_poisson``), E by Eq. 24.  One sweep: the scene file's grid.

Run: OPENBLAS_NUM_THREADS=1 python benchmarks/poisson_table.py [variant]
"""
import numpy as np
from common import argument_parser, machine

from ase_msm.scenes import run_sweep, scene_from_dict
from ase_msm.scenes.paper import block

NUS = (0.45, 0.4, 0.25, 0.0, -0.5, -0.9)
SEEDS = (1, 2, 3)


def main(variant="kL const"):
    print(f"machine: {machine()}; variant {variant}; seeds {SEEDS}")
    raw = block(variant=variant).to_dict()
    raw["sweep"] = {"material.nu": list(NUS), "network.seed": list(SEEDS)}
    results = run_sweep(raw, scene_from_dict(raw))
    print(f"{'nu set':>6} {'nu measured':>11} {'spread':>7} {'error':>7} {'E/E_th':>7} {'spread':>7} "
          f"{'eps_xx mid':>10} {'s/scene':>7}")
    for nu in NUS:
        mine = [r for point, r in results if point["material.nu"] == nu]
        measured = np.array([r["metrics"]["poisson"]["nu"] for r in mine])
        ratio = np.array([r["metrics"]["young"]["E_ratio"] for r in mine])
        axial = np.mean([r["metrics"]["poisson"]["eps_axial"] for r in mine])
        seconds = np.mean([r["times"]["total"] for r in mine])
        print(f"{nu:6.2f} {measured.mean():11.4f} {measured.std(ddof=1):7.4f} {measured.mean() - nu:+7.4f} "
              f"{ratio.mean():7.4f} {ratio.std(ddof=1):7.4f} {axial:10.5f} {seconds:7.2f}")


if __name__ == "__main__":
    options = argument_parser(__doc__)
    options.add_argument("variant", nargs="?", default="kL const", help="the tuning variant (default: kL const)")
    main(options.parse_args().variant)
