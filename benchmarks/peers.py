"""ase_msm against LAMMPS on the same networks: force evaluation and static relaxation.

Networks random_network(box=(s, s, s), seed=1) for s = 10, 20, 30 (54k, 431k, 1.43M
springs), Material(K=100, nu=0.25) (D = 0), k const (Eq. 15 over the bulk), expanded
by 1 %, non-inner nodes held.  LAMMPS (the `lammps` wheel, serial): bond_style harmonic,
one bond type per spring, atoms in the network's order (see lammps_setup.py).

Force rows, interleaved in one process, best of ``--repeat`` batches of ~0.2 s each:
  kernel D=0 / D=0.3   ase_msm.kernel.forces.KernelPass (forces, energy, virial in one call), as the
                       calculator runs it for forces (springs=False); "with S_p, L_p" also
                       writes the spring tensions and lengths (the pass spring_tensions() runs)
  get_forces           atoms.get_forces() after moving one node (ASE's change detection,
                       the copy, FixAtoms included); likewise get_stress(), get_forces()
                       then get_stress() (one kernel call), and get_stresses()
  threaded kernel      (--threads) the same on numba's threads (wall time; the others
                       count the CPU time of the calling thread, which a busy machine's
                       waits do not inflate)
  LAMMPS               `run N pre no post no` with no integrator: one force evaluation a
                       step; "with energy, virial": thermo (pe, press) every step
Relaxation rows: LAMMPS `minimize` (cg) to ftol = tol * F_s (2-norm of the force vector),
then MSMNewton to the max|F| LAMMPS reached; best of ``--relax-repeat``.

Run: python benchmarks/peers.py [--sides 10 20 30] [--repeat 7] [--relax-repeat 3] [--threads] [--no-relax]
"""
import os
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # every method single-threaded unless --threads

import numba  # noqa: E402
import numpy as np  # noqa: E402
from common import argument_parser, machine  # noqa: E402
from lammps_setup import open_lammps  # noqa: E402

from ase_msm import Material, MSMCalculator, random_network  # noqa: E402
from ase_msm.kernel.forces import KernelPass, SpringArrays  # noqa: E402
from ase_msm.scenes import expand  # noqa: E402
from ase_msm.static.newton import MSMNewton  # noqa: E402

BATCH = 0.2  # seconds per timed batch


def batch_seconds(function, number, clock=time.thread_time):
    """Seconds per call; serial rows count this thread's CPU time (a busy machine's waits
    do not count), threaded rows the wall time."""
    t = clock()
    for _ in range(number):
        function()
    return (clock() - t) / number


class Body:
    """One expanded network, its calculator and (if it loads) its LAMMPS twin."""

    def __init__(self, side, threads):
        self.network = random_network(box=(float(side),) * 3, seed=1)
        self.material = Material(K=100.0, nu=0.25)
        self.springs = self.network.with_stiffness(self.material, "k")
        self.atoms = self.fresh()
        self.x_n3 = self.atoms.positions.copy()
        self.arrays = {D: SpringArrays(self.springs, D) for D in (0.0, 0.3)}
        self.force_scale = float(np.mean(np.abs(self.atoms.calc.spring_tensions(self.atoms)[0])))
        self.threads = threads
        try:
            self.lmp = open_lammps(self.springs, self.x_n3, ~self.network.inner)
            for command in ["thermo_style custom step pe press", "thermo 0",
                            "neigh_modify every 1000000 delay 0 check no",
                            "run 0"]:
                self.lmp.command(command)
            self.lammps_error = None
        except (ImportError, OSError) as error:
            self.lmp, self.lammps_error = None, error

    def fresh(self):
        atoms = self.network.atoms
        atoms.calc = MSMCalculator(self.springs, material=self.material)
        expand(atoms, 0.01)
        return atoms

    def get_forces(self, method="get_forces"):
        self.atoms.positions[0, 0] += 1e-12  # a change ASE must see: every call recomputes
        return getattr(self.atoms, method)()

    def force_rows(self):
        """{row: best seconds per evaluation}, the rows interleaved."""
        rows = {"kernel D=0": lambda: KernelPass(self.x_n3, self.arrays[0.0], springs=False),
                "kernel D=0.3": lambda: KernelPass(self.x_n3, self.arrays[0.3], springs=False),
                "kernel D=0 with S_p, L_p": lambda: KernelPass(self.x_n3, self.arrays[0.0]),
                "kernel D=0.3 with S_p, L_p": lambda: KernelPass(self.x_n3, self.arrays[0.3]),
                "atoms.get_forces() D=0": self.get_forces,
                "atoms.get_stress() D=0": lambda: self.get_forces("get_stress"),
                "get_forces() + get_stress() D=0": lambda: (self.get_forces(), self.atoms.get_stress()),
                "atoms.get_stresses() D=0": lambda: self.get_forces("get_stresses")}
        clocks = dict.fromkeys(rows, time.thread_time)
        if self.threads:
            for D in (0.0, 0.3):
                name = f"threaded kernel D={D:g} ({numba.get_num_threads()} threads, wall)"
                rows[name] = (lambda D: lambda: KernelPass(self.x_n3, self.arrays[D], threaded=True))(D)
                clocks[name] = time.perf_counter
        numbers = {name: max(1, int(BATCH / batch_seconds(f, 2))) for name, f in rows.items()}
        if self.lmp is not None:
            self.lmp.command("run 10 pre no post no")
            t = time.perf_counter()
            self.lmp.command("run 10 pre no post no")
            steps = max(10, int(BATCH / ((time.perf_counter() - t) / 10)))
            for name, every in (("LAMMPS", 0), ("LAMMPS with energy, virial", 1)):
                rows[name] = (lambda every: lambda: self.lammps_run(every, steps))(every)
                numbers[name], clocks[name] = 1, time.thread_time
        best = dict.fromkeys(rows, np.inf)
        for _ in range(self.repeat):
            for name, function in rows.items():
                best[name] = min(best[name], batch_seconds(function, numbers[name], clocks[name]))
        for name in best:
            if name.startswith("LAMMPS"):
                best[name] /= steps
        return best

    def lammps_run(self, thermo_every, steps):
        """``steps`` force evaluations; with thermo every step LAMMPS also tallies energy and virial."""
        self.lmp.command(f"thermo {thermo_every}")
        self.lmp.command(f"run {steps} pre no post no")

    def max_force(self, atoms):
        return float(np.linalg.norm(atoms.get_forces(), axis=1).max()) / self.force_scale

    def lammps_minimize(self, ftol):
        """(seconds, max|F|/F_s, iterations) of LAMMPS CG from the expanded state."""
        n = len(self.x_n3)
        self.lmp.scatter_atoms("x", 1, 3, np.ctypeslib.as_ctypes(self.x_n3.ravel().copy()))
        self.lmp.command("reset_timestep 0")
        self.lmp.command("min_style cg")
        t = time.perf_counter()
        self.lmp.command(f"minimize 0.0 {ftol * self.force_scale:g} 100000 1000000")
        seconds = time.perf_counter() - t
        atoms = self.fresh()
        atoms.positions = np.ctypeslib.as_array(self.lmp.gather_atoms("x", 1, 3)).reshape(n, 3)
        return seconds, self.max_force(atoms), int(self.lmp.extract_global("ntimestep"))

    def newton(self, fmax_rel, threaded=False):
        atoms = self.fresh()
        atoms.calc.threaded = threaded
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            opt = MSMNewton(atoms, logfile=None)
            t = time.perf_counter()
            opt.run(fmax=fmax_rel * self.force_scale, steps=100)
        return time.perf_counter() - t, self.max_force(atoms), opt.nsteps, opt.linear_iterations


def main():
    parser = argument_parser(__doc__)
    parser.add_argument("--sides", nargs="+", type=int, default=[10, 20, 30])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--relax-repeat", type=int, default=3)
    parser.add_argument("--ftol", type=float, default=1e-6, help="LAMMPS ftol in units of F_s")
    parser.add_argument("--threads", action="store_true", help="add the threaded kernel rows")
    parser.add_argument("--no-relax", action="store_true", help="force rows only")
    args = parser.parse_args()
    print(f"machine: {machine()}; OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')} "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')} numba threads {numba.get_num_threads()}")
    relax = []
    for side in args.sides:
        body = Body(side, args.threads)
        body.repeat = args.repeat
        print(f"\nbox {side}: {body.network}; best of {args.repeat} interleaved batches")
        if body.lmp is None:
            print(f"  LAMMPS rows skipped: the lammps package does not load here ({body.lammps_error}); "
                  f"pip install lammps mpich (see benchmarks/lammps_setup.py)")
        best = body.force_rows()
        print(f"  {'force evaluation':<34} {'ms':>8} {'ns/spring':>9} {'/ LAMMPS':>8} {'/ kernel':>8} {'/ get_forces':>12}")
        for name, seconds in best.items():
            ratio = f"{seconds / best['LAMMPS']:8.2f}" if "LAMMPS" in best else f"{'-':>8}"
            print(f"  {name:<34} {1e3 * seconds:8.3f} {1e9 * seconds / len(body.springs):9.2f} {ratio} "
                  f"{seconds / best['kernel D=0']:8.2f} {seconds / best['atoms.get_forces() D=0']:12.2f}", flush=True)
        if body.lmp is None or args.no_relax:
            continue
        body.newton(1e-4)  # compile outside the timings
        lammps = [body.lammps_minimize(args.ftol) for _ in range(args.relax_repeat)]
        reached = max(run[1] for run in lammps)
        newton = [body.newton(reached) for _ in range(args.relax_repeat)]
        t_lammps, t_newton = min(run[0] for run in lammps), min(run[0] for run in newton)
        relax.append((side, len(body.springs), t_lammps, lammps[0][2], reached, t_newton, newton[0][2],
                      newton[0][3], max(run[1] for run in newton)))
        if args.threads:
            body.newton(1e-4, threaded=True)
            serial, threaded = [], []
            for _ in range(args.relax_repeat):
                serial.append(body.newton(reached)[0])
                threaded.append(body.newton(reached, threaded=True)[0])
            print(f"  whole MSMNewton relaxation, forces serial {min(serial):.3f} s, threaded {min(threaded):.3f} s "
                  f"(threaded / serial {min(threaded) / min(serial):.2f})")
        body.lmp.close()
    if relax:
        print(f"\nstatic relaxation (D=0): LAMMPS minimize cg to ftol {args.ftol:g} F_s, then MSMNewton to the "
              f"max|F| LAMMPS reached; best of {args.relax_repeat}")
        print(f"{'springs':>8} {'LAMMPS s':>9} {'iters':>6} {'max|F|/F_s':>10} {'Newton s':>9} {'steps':>5} "
              f"{'Krylov':>6} {'max|F|/F_s':>10} {'Newton/LAMMPS':>13}")
        for side, P, t_l, it_l, f_l, t_n, steps, krylov, f_n in relax:
            print(f"{P:8d} {t_l:9.3f} {it_l:6d} {f_l:10.1e} {t_n:9.3f} {steps:5d} {krylov:6d} {f_n:10.1e} "
                  f"{t_n / t_l:13.2f}")


if __name__ == "__main__":
    main()
