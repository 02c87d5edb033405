"""Relaxation accuracy versus time on the paper cube (Section 4): ASE optimizers, MSMNewton, LAMMPS.

The scene: random_network(seed=1), Material(K=100, nu), k constant (Eq. 15 over the
bulk), expanded by 1 %, non-inner nodes held.  Force tolerances are relative to the
typical spring force F_s = mean |S_p| in the scaled state.  The reference is
MSMNewton to 1e-10 F_s; the error column is that of the bulk virial sigma_22.

Run: python benchmarks/bench_relax.py [--quick]   (prints tables; LAMMPS rows need the
`lammps` package, see lammps_setup.py, and are skipped with a message otherwise)
"""
import os
import time
import warnings

# every method single-threaded (LAMMPS runs serial): multi-threaded BLAS level-1 calls in ASE's
# optimizers stall for milliseconds when the other core is busy
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from ase.optimize import FIRE, LBFGS  # noqa: E402
from ase.optimize.ode import ODE12r  # noqa: E402
from common import argument_parser, machine  # noqa: E402
from lammps_setup import open_lammps  # noqa: E402

from ase_msm import Material, MSMCalculator, random_network  # noqa: E402
from ase_msm.scenes import expand  # noqa: E402
from ase_msm.static.newton import MSMNewton, curvature_scale  # noqa: E402

STRAIN = 0.01


class Scene:
    """The expanded paper cube for one material; ``fresh()`` gives new scaled atoms."""

    def __init__(self, network, nu, rule="k"):
        self.network = network
        self.material = Material(K=100.0, nu=nu)
        self.springs = network.with_stiffness(self.material, rule)
        self.bulk_p = network.bulk_springs()
        lo, hi = network.bulk_region()
        self.bulk_volume = np.prod(hi - lo) * (1.0 + STRAIN) ** 3
        atoms = self.fresh()
        self.force_scale = float(np.mean(np.abs(atoms.calc.spring_tensions(atoms)[0])))

    def fresh(self):
        atoms = self.network.atoms
        atoms.calc = MSMCalculator(self.springs, material=self.material)
        expand(atoms, STRAIN)
        return atoms

    def sigma22(self, atoms):
        return float(atoms.calc.region_stress(atoms, self.bulk_p, self.bulk_volume)[1])

    def max_force(self, atoms):
        return float(np.linalg.norm(atoms.get_forces(), axis=1).max()) / self.force_scale


def run_ase(scene, optimizer, fmax_rel, max_steps, repeat=1, **kwargs):
    """Best-of-``repeat`` wall time of optimizer(...).run to fmax_rel * F_s; returns (atoms, opt, seconds)."""
    best = np.inf
    for _ in range(repeat):
        atoms = scene.fresh()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            opt = optimizer(atoms, logfile=None, **({k: v(atoms) for k, v in kwargs.items()}))
            t = time.perf_counter()
            opt.run(fmax=fmax_rel * scene.force_scale, steps=max_steps)
            best = min(best, time.perf_counter() - t)
    return atoms, opt, best


def lammps_relax(scene, ftol):
    """The D = 0 scene in LAMMPS: harmonic bonds, one bond type per spring (K = k/2), CG.

    Returns (positions, seconds of `minimize`, iterations) or raises ImportError/OSError.
    """
    atoms = scene.fresh()
    lmp = open_lammps(scene.springs, atoms.positions, ~scene.network.inner)
    try:
        for command in ["min_style cg", "thermo 0"]:
            lmp.command(command)
        t = time.perf_counter()
        lmp.command(f"minimize 0.0 {ftol:g} 100000 1000000")
        seconds = time.perf_counter() - t
        positions = lmp.gather_positions()
        iterations = int(lmp.lmp.extract_global("ntimestep"))
    finally:
        lmp.close()
    return positions, seconds, iterations


def relaxation_table(scene, quick):
    reference = scene.fresh()
    MSMNewton(reference, logfile=None).run(fmax=1e-10 * scene.force_scale)
    sigma_ref = scene.sigma22(reference)
    print(f"\nnu={scene.material.nu:.2f} D={scene.material.D:.3f}: F_s = mean|S_p| = {scene.force_scale:.4f} eV/Å, "
          f"sigma_22: scaled {scene.sigma22(scene.fresh()):.6f}, reference {sigma_ref:.10f} eV/Å^3")
    print(f"{'method':>22} {'target':>7} {'time s':>8} {'steps':>6} {'max|F|/F_s':>10} {'|d sigma_22|':>12}")

    def row(name, fmax_rel, atoms, seconds, steps, note=""):
        print(f"{name:>22} {fmax_rel:7.0e} {seconds:8.3f} {steps:6d} {scene.max_force(atoms):10.1e} "
              f"{abs(scene.sigma22(atoms) - sigma_ref):12.1e} {note}", flush=True)

    MSMNewton(scene.fresh(), logfile=None).run(fmax=1e-6)  # compile outside the timings
    newton_times = {}  # target: (best seconds, max|F| reached)
    for fmax_rel in (1e-4, 1e-6, 1e-8, 1e-10):
        atoms, opt, seconds = run_ase(scene, MSMNewton, fmax_rel, 50, repeat=5)
        newton_times[fmax_rel] = (seconds, scene.max_force(atoms))
        row("MSMNewton", fmax_rel, atoms, seconds, opt.nsteps, f"{opt.linear_iterations} Krylov iterations")
    levels = (1e-4, 1e-6) if quick else (1e-4, 1e-6, 1e-8)
    for name, optimizer, kwargs, max_steps in [("FIRE", FIRE, {}, 20000),
                                               ("LBFGS(alpha=curv.)", LBFGS, {"alpha": curvature_scale}, 20000),
                                               ("ODE12r", ODE12r, {}, 1000)]:
        for fmax_rel in levels:
            atoms, opt, seconds = run_ase(scene, optimizer, fmax_rel, max_steps, **kwargs)
            converged = scene.max_force(atoms) < fmax_rel
            row(name, fmax_rel, atoms, seconds, opt.nsteps, "" if converged else "NOT converged: step limit")
            if not converged:
                break
    if scene.material.D == 0.0:
        lammps_rows(scene, row, newton_times)


def lammps_rows(scene, row, newton_times):
    for ftol in (1e-6, 1e-8):
        try:  # best of 3, like the Newton rows
            runs = [lammps_relax(scene, ftol * scene.force_scale) for _ in range(3)]
            positions, _, iterations = runs[0]
            seconds = min(run[1] for run in runs)
        except (ImportError, OSError) as error:
            print(f"{'LAMMPS CG':>22}  skipped: the lammps package is not usable here ({error}); "
                  f"pip install lammps (its wheel needs MPICH's libmpi.so.12)")
            return
        atoms = scene.fresh()
        atoms.positions = positions
        fmax_rel = scene.max_force(atoms)
        row("LAMMPS CG (ftol 2-norm)", ftol, atoms, seconds, iterations)
        matched = [t for t, reached in newton_times.values() if reached <= fmax_rel]
        if matched:
            print(f"{'':>22} LAMMPS / MSMNewton time, Newton at max|F| <= {fmax_rel:.1e} F_s: "
                  f"{seconds / min(matched):.2f}")


def asymmetry_table(network):
    """||H - H^T|| / ||H|| (Frobenius) of the free-node block in the scaled state."""
    print("\nJacobian asymmetry ||H - H^T||_F / ||H||_F on the free nodes, scaled state")
    print(f"{'nu':>6} {'D':>7} {'rule':>5} {'asymmetry':>10}")
    free = np.repeat(network.inner, 3)
    for nu in (0.25, 0.3, 0.0, 0.45):
        for rule in ("k", "kL"):
            scene = Scene(network, nu, rule)
            atoms = scene.fresh()
            H = atoms.calc.get_hessian(atoms)[free][:, free]
            asym = np.sqrt(((H - H.T).power(2)).sum() / H.power(2).sum())
            print(f"{nu:6.2f} {scene.material.D:7.3f} {rule:>5} {asym:10.2e}", flush=True)


def main():
    options = argument_parser(__doc__)
    options.add_argument("--quick", action="store_true", help="fewer tolerances, smaller reference")
    quick = options.parse_args().quick
    print(f"machine: {machine()}; OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    network = random_network(seed=1)
    print(f"paper cube: {network}, {int(network.inner.sum())} free (inner) nodes")
    asymmetry_table(network)
    for nu in (0.25, 0.3):
        relaxation_table(Scene(network, nu), quick)


if __name__ == "__main__":
    main()
