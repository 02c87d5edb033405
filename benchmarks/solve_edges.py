"""The solve policy at the model's edges (issue 18): what each solve returns, how long it takes, who answered.

Run: python benchmarks/solve_edges.py [--box 4] [--seed 1]
Periodic random networks (box^3, cutoff 0.885 unless said), kL rule, Material(K=100, nu).
Tables:

  tensor   elastic_tensor(solver="auto") for D near its limits, k spread over 1e3-1e6 (log-uniform
           factors), <S> down to rigidity (smaller cutoffs), the kL-tune table of nu 0.45 at <S> 12,
           and a box just above twice the cutoff jiggled by 0.01 A: stable or UNSTABLE (Born), K / K_set,
           relaxed nu, the solver that answered, CPU seconds; and what solver="iterative" alone returns.
  newton   MSMNewton in a fixed cell after a uniform compression or a simple shear (affine, jiggled
           0.01 A) to fmax 1e-8 eV/A within 300 steps: the result (converged, out of steps, or the
           ConvergenceError's reason and where the atoms were left), steps, the linear solves each
           solver answered, folded springs of the result, CPU seconds.
  --lu     the direct solve's cost: SuperLU of the assembled relaxation Jacobian for boxes 4, 6, 8
           (the measurement behind policy.DIRECT_MAX_UNKNOWNS), CPU seconds and L+U memory.
"""
import argparse
import time
import warnings

import numpy as np
from bench_kernel import machine

from ase_msm import ConvergenceError, Material, MSMCalculator, MSMNewton, random_network
import scipy.sparse.linalg as spla

from ase_msm.analysis.elastic import UnstableTensorWarning, elastic_tensor
from ase_msm.kernel.jacobian import Linearisation
from ase_msm.static.guards import inverted_springs
from ase_msm.tuning import kl_tune


def tensor_row(name, net, springs, material, D=None, jiggle=0.0):
    cells = [f"{name:32s}", f"{net.springs_per_inner_node:5.2f}"]
    for solver in ("auto", "iterative"):
        atoms = net.make_atoms(constrained=False)
        atoms.calc = MSMCalculator(springs, D=material.D if D is None else D, allow_other_D=True)
        t0 = time.process_time()
        if jiggle:  # then relaxed (the relaxed tensor needs equilibrium), in the jiggled state's images
            atoms.positions += np.random.default_rng(0).normal(scale=jiggle, size=atoms.positions.shape)
            MSMNewton(atoms, logfile=None, solver=solver).run(fmax=1e-9)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UnstableTensorWarning)
                result = elastic_tensor(atoms, solver=solver)
            m = result.moduli
            text = (f"{'stable' if result.stable else 'UNSTABLE'} K/Kset {m['K'] / material.K:7.3f} nu {m['nu']:7.4f} "
                    f"by {result.solver}")
        except ValueError as error:
            text = f"{getattr(error, 'reason', 'ValueError')}: {str(error)[:60]}"
        cells.append(f"{text:58s} {time.process_time() - t0:6.2f}")
    print("  ".join(cells), flush=True)


def spread(springs, decades, seed):
    factor = 10.0 ** np.random.default_rng(seed).uniform(0, decades, len(springs))
    return springs.replace(stiffness=springs.stiffness_p * factor / np.mean(factor))


def tensors(box, seed):
    print(f"{'tensor case':32s} {'<S>':>5s}  {'auto: result':58s} {'cpu s':>6s}  {'iterative only: result':58s} {'cpu s':>6s}")
    net = random_network(box=(box,) * 3, seed=seed, pbc=True)
    for nu in (-0.99, -0.9, 0.0, 0.25, 0.45, 0.49, 0.499):
        material = Material(K=100.0, nu=nu)
        tensor_row(f"nu {nu} (D {material.D:.4f})", net, net.with_stiffness(material, "kL"), material)
    material = Material(K=100.0, nu=0.3)
    for D in (0.999, 0.9999, -0.499, -0.4999):
        tensor_row(f"D {D}", net, net.with_stiffness(material, "kL"), material, D)
    for decades in (3, 6):
        tensor_row(f"k spread 1e{decades}, nu 0.3", net, spread(net.with_stiffness(material, "k"), decades, seed), material)
    for cutoff in (0.75, 0.7, 0.65, 0.62, 0.6):
        sparse = random_network(box=(box,) * 3, seed=seed, cutoff=cutoff, pbc=True)
        tensor_row(f"cutoff {cutoff}, nu 0.3", sparse, sparse.with_stiffness(material, "kL"), material)
    sparse = random_network(box=(box,) * 3, seed=seed, cutoff=0.75, pbc=True)
    material = Material(K=100.0, nu=0.45)
    t0 = time.process_time()
    table, report = kl_tune(sparse, sparse.with_stiffness(material, "kL"), material)
    print(f"(kL-tune, nu 0.45, cutoff 0.75: {report.iterations} iterations, {time.process_time() - t0:.1f} s)")
    tensor_row("kL-tune nu 0.45, cutoff 0.75", sparse, table, material)
    tiny = random_network(box=(1.8,) * 3, seed=seed, pbc=True)
    material = Material(K=100.0, nu=0.3)
    tensor_row("box 1.8 (cutoff 0.885), jiggled", tiny, tiny.with_stiffness(material, "kL"), material, jiggle=0.01)


def newton_row(name, net, material, deform):
    atoms = net.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(net.with_stiffness(material, "kL"), material=material)
    atoms.set_cell(atoms.cell.array @ deform, scale_atoms=True)
    atoms.positions += np.random.default_rng(0).normal(scale=0.01, size=atoms.positions.shape)
    start = atoms.get_positions()
    newton = MSMNewton(atoms, logfile=None)
    t0 = time.process_time()
    try:
        result = "converged" if newton.run(fmax=1e-8, steps=300) else "out of steps"
    except ConvergenceError as error:
        result = f"{error.reason}, left at {error.left_at} ({error.folded_p.size} folded there)"
    folded = int(inverted_springs(atoms.calc.springs, start, atoms.positions, atoms.cell.array, atoms.cell.array).sum())
    print(f"{name:28s} {result:44s} {newton.nsteps:5d} {newton.solvers['iterative']:5d} {newton.solvers['direct']:5d} "
          f"{folded:6d} {time.process_time() - t0:7.2f}", flush=True)


def newtons(box, seed):
    print(f"\n{'newton case':28s} {'result':44s} {'steps':>5s} {'iter':>5s} {'LU':>5s} {'folded':>6s} {'cpu s':>7s}")
    net = random_network(box=(box,) * 3, seed=seed, pbc=True)
    for nu in (0.3, 0.49):
        material = Material(K=100.0, nu=nu)
        for strain in (-0.1, -0.3):
            newton_row(f"compress {strain:+.0%}, nu {nu}", net, material, np.eye(3) * (1 + strain))
        for shear in (0.2, 0.5):
            deform = np.eye(3)
            deform[1, 0] = shear
            newton_row(f"shear {shear:.0%}, nu {nu}", net, material, deform)


def lu_cost(seed):
    print(f"{'box':>4s} {'nodes':>6s} {'unknowns':>8s} {'nu':>5s} {'nnz':>9s} {'splu s':>7s} {'LU MB':>7s}")
    for box in (4.0, 6.0, 8.0):
        net = random_network(box=(box,) * 3, seed=seed, pbc=True)
        for nu in (0.25, 0.45):
            material = Material(K=100.0, nu=nu)
            atoms = net.make_atoms(constrained=False)
            atoms.calc = MSMCalculator(net.with_stiffness(material, "kL"), material=material)
            last = atoms.calc.kernel_pass(atoms, springs=True)
            lin = Linearisation(last.positions, atoms.calc.arrays, last.S_p, last.L_p, cell=atoms.cell.array)
            A = lin.hessian()[3:, 3:].tocsc()
            t0 = time.process_time()
            lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A")
            seconds = time.process_time() - t0
            print(f"{box:4.0f} {len(net):6d} {A.shape[0]:8d} {nu:5.2f} {A.nnz:9d} {seconds:7.2f} "
                  f"{(lu.L.nnz + lu.U.nnz) * 12 / 1e6:7.1f}", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--box", type=float, default=4.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--lu", action="store_true", help="only the LU cost table")
    args = parser.parse_args()
    print(f"machine: {machine()}; box {args.box}^3 periodic, seed {args.seed}")
    if args.lu:
        return lu_cost(args.seed)
    tensors(args.box, args.seed)
    newtons(args.box, args.seed)


if __name__ == "__main__":
    main()
