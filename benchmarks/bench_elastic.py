"""The elastic tensor of periodic random networks: ase_msm.analysis.elastic against matscipy and finite strains.

Run: OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/bench_elastic.py [--quick]

Per box: nodes, springs; at D = 0 the CPU time of ``elastic_tensor`` (best of 3, warm) and of matscipy's
``fit_elastic_constants`` (triclinic, FIRE to fmax 1e-6, delta 1e-3, 5 steps per pattern; one run,
same process) with their ratio, and the largest |C_ours - C_matscipy| over matscipy's fitting error and
over max |C|; at D != 0 (nu = 0.4) the largest relative difference to central finite strain differences
of get_stress (h = 1e-5; affine, and relaxed with MSMNewton to fmax 1e-11) and the relaxed tensor's
asymmetry; K / K_set (Hill) affine and relaxed at nu = 0.25 (K0) and 0.4, and the relaxed nu at 0.4
(k const, Eq. 15 over the cell).
"""
import os
import time

import numpy as np
from ase import Atoms
from ase.optimize import FIRE
from common import argument_parser, machine
from scipy.spatial import cKDTree

from ase_msm import Material, MSMCalculator
from ase_msm.analysis.elastic import elastic_tensor, moduli, strain_differences
from ase_msm.model.network import random_points
from ase_msm.model.springs import SpringTable


def periodic_network(side, seed, min_dist=0.46, cutoff=0.885):
    """RSA points in a cubic cell, thinned to min_dist across the boundary; minimum-image springs."""
    box = np.full(3, side)
    x_n3 = random_points(box, min_dist, seed)
    close = cKDTree(x_n3, boxsize=box).query_pairs(min_dist, output_type="ndarray")
    x_n3 = np.delete(x_n3, np.unique(close.max(axis=1)), axis=0) if len(close) else x_n3
    i, j = cKDTree(x_n3, boxsize=box).query_pairs(cutoff, output_type="ndarray").T
    d = x_n3[j] - x_n3[i]
    shift = -np.round(d / box).astype(np.int64)
    table = SpringTable(np.stack([i, j], 1), 1.0, np.linalg.norm(d + shift * box, axis=1), n_nodes=len(x_n3),
                        shifts=shift, periodic=True)
    return Atoms(["X"] * len(x_n3), positions=x_n3, cell=box, pbc=True), table


def timed(function, repeat=1):
    """(best CPU seconds of this process, result): CPU time, which the other jobs of a shared
    machine do not inflate as they do wall time (one thread each way)."""
    best, result = np.inf, None
    for _ in range(repeat):
        t = time.process_time()
        result = function()
        best = min(best, time.process_time() - t)
    return best, result


def main():
    from matscipy.elasticity import fit_elastic_constants

    options = argument_parser(__doc__)
    options.add_argument("--quick", action="store_true", help="the 3^3 box only")
    quick = options.parse_args().quick
    threads = {k: os.environ.get(k, "unset") for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "NUMBA_NUM_THREADS")}
    print(f"machine: {machine()}; threads: {threads}")
    print(f"{'side':>5} {'nodes':>6} {'springs':>8} {'ours cpu s':>10} {'matscipy':>8} {'ratio':>6} "
          f"{'|dC|/err':>8} {'|dC|/C':>8} {'FD aff':>8} {'FD rel':>8} {'asym':>7} {'K0 aff':>7} {'K0 rel':>7} {'K aff':>7} {'K rel':>7} {'nu rel':>6}")
    for side in ((3.0,) if quick else (3.0, 4.5, 6.0, 10.0)):
        atoms, table = periodic_network(side, seed=1)
        material = Material(K=100.0, nu=0.25)
        atoms.calc = MSMCalculator(table.with_stiffness(material, "k", atoms.get_volume()), D=0.0)
        elastic_tensor(atoms)  # compile outside the timing
        ours, result = timed(lambda: elastic_tensor(atoms), repeat=3)
        theirs, (C, C_err) = timed(lambda: fit_elastic_constants(atoms, symmetry="triclinic", optimizer=FIRE,
                                                                  fmax=1e-6, delta=1e-3, verbose=False))
        diff = np.abs(C - result.relaxed)
        K0_affine, K0_relaxed = moduli(result.affine)["K"] / material.K, result.K / material.K
        # D != 0: nu = 0.4, k const (non-conservative: k L0^2 varies per node)
        material = Material(K=100.0, nu=0.4)
        atoms.calc = MSMCalculator(table.with_stiffness(material, "k", atoms.get_volume()), material=material)
        tensor = elastic_tensor(atoms)
        scale = np.abs(tensor.affine).max()
        fd_affine = np.abs(strain_differences(atoms, False) - tensor.affine).max() / scale
        fd_relaxed = np.abs(strain_differences(atoms, True) - tensor.relaxed).max() / scale
        asymmetry = np.abs(tensor.relaxed - tensor.relaxed.T).max() / scale
        print(f"{side:5.1f} {len(atoms):6d} {len(table):8d} {ours:10.3f} {theirs:8.2f} {theirs / ours:6.0f} "
              f"{np.max(diff / np.maximum(C_err, 1e-300)):8.2f} {diff.max() / np.abs(C).max():8.1e} "
              f"{fd_affine:8.1e} {fd_relaxed:8.1e} {asymmetry:7.1e} {K0_affine:7.3f} {K0_relaxed:7.3f} "
              f"{moduli(tensor.affine)['K'] / material.K:7.3f} {tensor.K / material.K:7.3f} {tensor.nu:6.3f}")


if __name__ == "__main__":
    main()
