"""The local (Hardy) stress against depth below a free surface, before and after surface-tune.

A free slab (16 x 10 x 4, seed 7, min_dist 0.46, cutoff 0.885) compressed 1 % along x between
sliding x-holds (``analysis.uniaxial``) and relaxed: a uniform uniaxial strain in its middle.
Hardy sigma_xx (Eq. 16, probe radius ``--radius`` Å) on a grid in the middle third, y within
[3, 7] (far from the y faces), binned by the depth below the nearer z face and divided by the
probe's fraction inside the slab (a probe near the face sticks out of it), over E_set times
the window's strain: 1 is the material.  Variants kL const, elastic-tune (bulk calibrated on a
periodic cell) and surface-tune.  Writes the PNG (``--plot``) and prints the profile.

Run: OPENBLAS_NUM_THREADS=1 python benchmarks/surface_profile.py [--nus 0.25 -0.9]
     [--plot docs/images/surface_profile.png]
"""
import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from bench_kernel import machine  # noqa: E402

from ase_msm import Material, random_network  # noqa: E402
from ase_msm.analysis.hardy import HardyProbes  # noqa: E402
from ase_msm.analysis.uniaxial import middle_response, sliding_atoms  # noqa: E402
from ase_msm.static.newton import MSMNewton  # noqa: E402
from surface_delivers import VARIANTS, tables  # noqa: E402

SLAB = (16.0, 10.0, 4.0)
EDGES = np.concatenate([np.arange(0.0, 1.0, 0.1), np.arange(1.0, 2.01, 0.25)])


def inside_fraction(depth, radius):
    """The fraction of a sphere of ``radius`` centred ``depth`` below a plane that lies below it."""
    h = np.clip(radius - depth, 0.0, 2 * radius)  # the cap beyond the plane
    return 1.0 - np.pi * h**2 * (3 * radius - h) / 3.0 / (4.0 / 3.0 * np.pi * radius**3)


def profile(network, springs, D, material, radius):
    atoms = sliding_atoms(network, springs, -0.01, D)
    MSMNewton(atoms, logfile=None).run(fmax=1e-8, steps=200)
    eps = middle_response(atoms, network.positions, network.box)["eps_xx"]
    x, y, z = np.meshgrid(np.linspace(16 / 3, 32 / 3, 6), np.linspace(3, 7, 5), np.arange(0.0, 4.0001, 0.05),
                          indexing="ij")
    points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    probes = HardyProbes(points, network.positions, springs.pairs_p2, radius)
    depth = np.minimum(points[:, 2], SLAB[2] - points[:, 2])
    sigma = probes.stress(atoms)[:, 0] / inside_fraction(depth, radius) / (material.E * eps)
    which = np.digitize(depth, EDGES) - 1
    return np.array([sigma[which == i].mean() for i in range(len(EDGES) - 1)])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nus", type=float, nargs="+", default=[0.25, -0.9])
    parser.add_argument("--radius", type=float, default=0.5, help="Hardy probe radius, Å")
    parser.add_argument("--plot", help="write the profile plot here (PNG)")
    args = parser.parse_args()
    print(f"machine: {machine()}; slab {SLAB}, probe radius {args.radius} Å")
    network = random_network(box=SLAB, seed=7)
    centres = 0.5 * (EDGES[1:] + EDGES[:-1])
    out = {}
    for nu in args.nus:
        material = Material(K=100.0, nu=nu)
        for variant in VARIANTS:
            springs, D, _ = tables(network, material, variant)
            out[nu, variant] = profile(network, springs, D, material, args.radius)
            print(f"nu {nu:5.2f} {variant:>13}: " + " ".join(f"{v:.3f}" for v in out[nu, variant]), flush=True)
    print("depth bins (centres, Å): " + " ".join(f"{c:.3f}" for c in centres))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(args.nus), figsize=(5 * len(args.nus), 4), sharey=True, squeeze=False)
        for ax, nu in zip(axes[0], args.nus):
            for variant in VARIANTS:
                ax.plot(centres, out[nu, variant], marker="o", ms=3, label=variant)
            ax.axhline(1.0, color="k", lw=0.5)
            ax.set_title(f"nu = {nu:g}: sigma_xx / (E_set eps_xx), slab middle")
            ax.set_xlabel("depth below the free z face, Å")
        axes[0, 0].set_ylabel("local Hardy stress / material's")
        axes[0, 0].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)


if __name__ == "__main__":
    main()
