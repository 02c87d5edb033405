"""MD and optimizer figures for docs/ase.md: stable VelocityVerlet time step, energy drift, BFGS's cost.

The scene: the paper cube (random_network(seed=1)), Material(K=100, nu), k constant,
expanded by 1 %, non-inner nodes held, started at rest from the scaled state (so it
rings).  Nodes are "X" with ASE's mass 1 amu.  The stability limit of velocity Verlet
is dt < 2 / omega_max, omega_max^2 the largest eigenvalue of H / m (H = -df/dx over
the free coordinates; for D != 0 the largest real part).

Run: python benchmarks/bench_md.py [--quick]
"""
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from ase import units  # noqa: E402
from ase.md.verlet import VelocityVerlet  # noqa: E402
from ase.optimize import BFGS, FIRE, LBFGS  # noqa: E402
from ase.optimize.ode import ODE12r  # noqa: E402
from common import argument_parser, machine  # noqa: E402
from scipy.sparse.linalg import eigs  # noqa: E402

from ase_msm import Material, MSMCalculator, random_network  # noqa: E402
from ase_msm.scenes import expand  # noqa: E402
from ase_msm.static.newton import MSMNewton, curvature_scale  # noqa: E402


def scene(network, nu):
    material = Material(K=100.0, nu=nu)
    atoms = network.atoms
    atoms.calc = MSMCalculator(network.with_stiffness(material, "k"), material=material)
    expand(atoms, 0.01)
    return atoms


def largest_stable_dt(atoms):
    """2 / omega_max in fs, from the largest |eigenvalue| of H / m over the free coordinates."""
    H = atoms.calc.get_hessian(atoms).tocsr()
    free = np.repeat(atoms.get_array("inner").astype(bool), 3)
    H = H[free][:, free] / atoms.get_masses()[0]
    lam = eigs(H, k=1, which="LM", return_eigenvectors=False, tol=1e-6)[0]
    return 2.0 / np.sqrt(abs(lam)) / units.fs


def ring(network, nu, dt_fs, total_fs):
    """Velocity Verlet from rest: (max |E - E0|, E(end) - E0, max kinetic energy); inf if it blew up."""
    atoms = scene(network, nu)
    e0 = atoms.get_potential_energy()
    dyn = VelocityVerlet(atoms, timestep=dt_fs * units.fs)
    worst, kin_max = 0.0, 0.0
    steps = int(round(total_fs / dt_fs))
    for _ in range(steps):
        dyn.run(1)
        e = atoms.get_potential_energy() + atoms.get_kinetic_energy()
        if not np.isfinite(e) or abs(e - e0) > 1e3:
            return np.inf, np.nan, kin_max
        worst = max(worst, abs(e - e0))
        kin_max = max(kin_max, atoms.get_kinetic_energy())
    return worst, e - e0, kin_max


def main(quick=False):
    print(f"machine: {machine()}; OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    network = random_network(seed=1)
    print(f"paper cube: {network}; masses 1 amu (ASE's mass of 'X')")
    total = 20.0 if quick else 100.0
    print(f"\nVelocity Verlet from the 1 % expanded state at rest, {total:g} fs")
    print(f"{'nu':>5} {'D':>7} {'2/omega_max fs':>14} {'dt fs':>6} {'max|dE| eV':>11} "
          f"{'E(end)-E0 eV':>15} {'max KE eV':>10}")
    for nu in (0.25, 0.35):
        atoms = scene(network, nu)
        dt_max = largest_stable_dt(atoms)
        for dt in ((0.1, 1.0) if quick else (0.05, 0.1, 0.2, 0.5, 0.8, 1.0, 1.2, 1.5)):
            worst, final, kin = ring(network, nu, dt, total)
            print(f"{nu:5.2f} {atoms.calc.D:7.4f} {dt_max:14.3f} {dt:6.2f} {worst:11.3g} {final:15.3g} {kin:10.3g}")
    print("\nOptimizers and BFGS's cost (a dense 3N x 3N eigendecomposition per step), same scene, nu = 0.25")
    print(f"{'optimizer':>28} {'nodes':>6} {'steps':>6} {'s':>7} {'s/step':>7}   (fmax 1e-6 eV/Å, <= 3000 steps)")
    for side in ((4.0,) if quick else (5.0, 10.0)):
        small = random_network(box=(side,) * 3, seed=1)
        for optimizer, scaled in ((FIRE, False), (LBFGS, True), (BFGS, True), (ODE12r, False), (MSMNewton, False)):
            if optimizer is BFGS and side > 5.0:
                continue  # a dense (3N)^2 matrix: 3.4 GB on the paper cube
            atoms = scene(small, 0.25)
            kwargs = {"alpha": curvature_scale(atoms)} if scaled else {}
            name = optimizer.__name__ + ("(alpha=curvature_scale)" if scaled else "")
            t0 = time.perf_counter()
            opt = optimizer(atoms, logfile=None, **kwargs)
            converged = opt.run(fmax=1e-6, steps=3000)
            seconds = time.perf_counter() - t0
            print(f"{name:>28} {len(small):6d} {opt.nsteps:6d} {seconds:7.2f} {seconds / max(opt.nsteps, 1):7.4f}"
                  + ("" if converged else "  not converged"))


if __name__ == "__main__":
    options = argument_parser(__doc__)
    options.add_argument("--quick", action="store_true", help="20 fs, two time steps, a 4^3 box for the optimizers")
    main(quick=options.parse_args().quick)
