"""ase_msm against LAMMPS on the same networks: force evaluation and static relaxation.

Networks random_network(box=(s, s, s), seed=1) for s = 10, 20, 30 (54k, 431k, 1.43M
springs), Material(K=100, nu=0.25) (D = 0), k const (Eq. 15 over the bulk), expanded
by 1 %, non-inner nodes held.  LAMMPS (the `lammps` wheel) set up as a competent user
would (lammps_setup.py): atoms in LAMMPS's own sort-bin order, bonds in atom order, one
bond type per spring numbered in bond-list order, ``newton on``; ``harmonic/omp`` on one
thread (``-sf omp -pk omp 1``), plain ``harmonic`` beside it, and with ``--threads``
``harmonic/omp`` on two threads.  Each instance proves after its first run that its
atom order is the file's and its bond types run 1..P (``LammpsBody.check_order``), and
its forces are compared with ours.

Force rows, interleaved in one process, best of ``--repeat`` batches of ~0.2 s each:
  kernel <backend> D=0 / D=0.3   ase_msm.kernel.forces.KernelPass (forces, energy, virial
                       in one call), as the calculator runs it for forces (springs=False),
                       for each backend in ``--backends``
  get_forces <backend> atoms.get_forces() after moving one node (ASE's change detection,
                       the copy, FixAtoms included)
  threaded rows        (--threads) the same on numba's threads (wall time; the serial rows
                       count the CPU time of the calling thread, which a busy machine's
                       waits do not inflate)
  LAMMPS <style>       `run N pre no post no` with no integrator: one force evaluation a
                       step (CPU time of this process's thread for one thread; wall time for two)
Ratios are to ``LAMMPS harmonic/omp (1 thread)``.  The load average is printed before and
after each size.
Relaxation rows: LAMMPS `minimize` (cg, harmonic/omp one thread) to ftol = tol * F_s
(2-norm of the force vector), then MSMNewton to the max|F| LAMMPS reached; best of
``--relax-repeat``.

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
from ase_msm.kernel.forces import BACKENDS, KernelPass, SpringArrays  # noqa: E402
from ase_msm.scenes import expand  # noqa: E402
from ase_msm.static.newton import MSMNewton  # noqa: E402

BATCH = 0.2  # seconds per timed batch
LAMMPS_STYLES = {"omp1": ("omp", 1), "plain": (None, 1), "omp2": ("omp", 2)}
REFERENCE = "LAMMPS harmonic/omp (1 thread)"


def batch_seconds(function, number, clock=time.thread_time):
    """Seconds per call; serial rows count this thread's CPU time (a busy machine's waits
    do not count), threaded rows the wall time."""
    t = clock()
    for _ in range(number):
        function()
    return (clock() - t) / number


def load():
    return "load average " + " ".join(f"{v:.2f}" for v in os.getloadavg())


class Body:
    """One expanded network, its calculators (one per backend) and its LAMMPS twins."""

    def __init__(self, side, args):
        self.network = random_network(box=(float(side),) * 3, seed=1)
        self.material = Material(K=100.0, nu=0.25)
        self.springs = self.network.with_stiffness(self.material, "k")
        self.backends, self.threads = args.backends, args.threads
        self.atoms = {backend: self.fresh(backend) for backend in self.backends}
        self.x_n3 = self.atoms[self.backends[0]].positions.copy()
        self.arrays = {(b, D): SpringArrays(self.springs, D, b) for b in self.backends for D in (0.0, 0.3)}
        atoms = self.fresh()
        self.force_scale = float(np.mean(np.abs(atoms.calc.spring_tensions(atoms)[0])))
        self.lammps, self.lammps_error = {}, None
        styles = ["omp1", "plain"] + (["omp2"] if args.threads else [])
        try:
            for style in styles:
                suffix, threads = LAMMPS_STYLES[style]
                body = open_lammps(self.springs, self.x_n3, ~self.network.inner, suffix, threads)
                for command in ["thermo_style custom step pe", "thermo 0",
                                "neigh_modify every 1000000 delay 0 check no", "run 0"]:
                    body.command(command)
                body.check_order()
                self.lammps[f"LAMMPS {body.style}"] = body
        except (ImportError, OSError) as error:
            self.lammps_error = error

    def fresh(self, backend="compiled"):
        atoms = self.network.atoms
        atoms.calc = MSMCalculator(self.springs, material=self.material)
        atoms.calc.backend = backend
        expand(atoms, 0.01)
        return atoms

    def get_forces(self, backend):
        atoms = self.atoms[backend]
        atoms.positions[0, 0] += 1e-12  # a change ASE must see: every call recomputes
        return atoms.get_forces()

    def agreement(self):
        """max |f_LAMMPS - f_ours| / max |f_ours| of every LAMMPS instance (FixAtoms on both)."""
        ours = self.fresh().get_forces()
        return {name: float(np.abs(body.gather_forces() - ours).max() / np.abs(ours).max())
                for name, body in self.lammps.items()}

    def force_rows(self):
        """{row: best seconds per evaluation}, the rows interleaved."""
        rows, clocks = {}, {}
        for backend in self.backends:
            for D in (0.0, 0.3):
                rows[f"kernel {backend} D={D:g}"] = (lambda a: lambda: KernelPass(self.x_n3, a, springs=False))(
                    self.arrays[backend, D])
            rows[f"get_forces {backend} D=0"] = (lambda b: lambda: self.get_forces(b))(backend)
            if self.threads:
                for D in (0.0, 0.3):
                    rows[f"kernel {backend} D={D:g} {numba.get_num_threads()} threads (wall)"] = (
                        lambda a: lambda: KernelPass(self.x_n3, a, threaded=True, springs=False))(
                        self.arrays[backend, D])
        for name in rows:
            clocks[name] = time.perf_counter if "threads" in name else time.thread_time
        numbers = {name: max(1, int(BATCH / batch_seconds(f, 2, clocks[name]))) for name, f in rows.items()}
        steps = {}
        for name, body in self.lammps.items():
            body.command("run 10 pre no post no")
            t = time.perf_counter()
            body.command("run 10 pre no post no")
            steps[name] = max(10, int(BATCH / ((time.perf_counter() - t) / 10)))
            rows[name] = (lambda body, n: lambda: body.command(f"run {n} pre no post no"))(body, steps[name])
            numbers[name] = 1
            clocks[name] = time.thread_time if body.threads == 1 else time.perf_counter
        best = dict.fromkeys(rows, np.inf)
        for _ in range(self.repeat):
            for name, function in rows.items():
                best[name] = min(best[name], batch_seconds(function, numbers[name], clocks[name]))
        for name in steps:
            best[name] /= steps[name]
        return best

    def max_force(self, atoms):
        return float(np.linalg.norm(atoms.get_forces(), axis=1).max()) / self.force_scale

    def lammps_minimize(self, ftol):
        """(seconds, max|F|/F_s, iterations) of LAMMPS CG from the expanded state."""
        body = self.lammps[REFERENCE]
        body.scatter_positions(self.x_n3)
        body.command("reset_timestep 0")
        body.command("min_style cg")
        t = time.perf_counter()
        body.command(f"minimize 0.0 {ftol * self.force_scale:g} 100000 1000000")
        seconds = time.perf_counter() - t
        atoms = self.fresh()
        atoms.positions = body.gather_positions()
        return seconds, self.max_force(atoms), int(body.lmp.extract_global("ntimestep"))

    def newton(self, fmax_rel, backend="compiled"):
        atoms = self.fresh(backend)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            opt = MSMNewton(atoms, logfile=None)
            t = time.perf_counter()
            opt.run(fmax=fmax_rel * self.force_scale, steps=100)
        return time.perf_counter() - t, self.max_force(atoms), opt.nsteps, opt.linear_iterations

    def close(self):
        for body in self.lammps.values():
            body.close()


def print_rows(body, best):
    ref = best.get(REFERENCE)
    print(f"  {'force evaluation':<44} {'ms':>8} {'ns/spring':>9} {'/ LAMMPS omp 1':>14}")
    for name, seconds in best.items():
        ratio = f"{seconds / ref:14.2f}" if ref else f"{'-':>14}"
        print(f"  {name:<44} {1e3 * seconds:8.3f} {1e9 * seconds / len(body.springs):9.2f} {ratio}", flush=True)


def main():
    parser = argument_parser(__doc__)
    parser.add_argument("--sides", nargs="+", type=int, default=[10, 20, 30])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--relax-repeat", type=int, default=3)
    parser.add_argument("--ftol", type=float, default=1e-6, help="LAMMPS ftol in units of F_s")
    parser.add_argument("--backends", nargs="+", default=["compiled", "simd"], choices=sorted(BACKENDS))
    parser.add_argument("--threads", action="store_true", help="add the threaded rows (ours and harmonic/omp 2)")
    parser.add_argument("--no-relax", action="store_true", help="force rows only")
    args = parser.parse_args()
    print(f"machine: {machine()}; OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')} "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')} numba threads {numba.get_num_threads()}")
    relax = []
    for side in args.sides:
        print(f"\nbox {side}: building ({load()})", flush=True)
        body = Body(side, args)
        body.repeat = args.repeat
        print(f"box {side}: {body.network}; best of {args.repeat} interleaved batches ({load()})")
        if body.lammps_error is not None:
            print(f"  LAMMPS rows skipped: the lammps package does not load here ({body.lammps_error}); "
                  f"pip install lammps mpich (see benchmarks/lammps_setup.py)")
        else:
            agreement = body.agreement()
            print("  LAMMPS order checked (atoms as in the file, bond types 1..P in bond-list order); forces vs ours: "
                  + ", ".join(f"{name} {err:.1e}" for name, err in agreement.items()))
            for name, err in agreement.items():
                if not err < 1e-10:  # harmonic/omp on 2 threads in the lammps 2025.7 wheel: 1.4 (docs/performance.md)
                    print(f"  {name} not timed: its forces are wrong")
                    body.lammps.pop(name).close()
        best = body.force_rows()
        print_rows(body, best)
        print(f"  ({load()})")
        if REFERENCE not in body.lammps or args.no_relax:
            body.close()
            continue
        body.newton(1e-4)  # compile outside the timings
        lammps = [body.lammps_minimize(args.ftol) for _ in range(args.relax_repeat)]
        reached = max(run[1] for run in lammps)
        newton = [body.newton(reached) for _ in range(args.relax_repeat)]
        t_lammps, t_newton = min(run[0] for run in lammps), min(run[0] for run in newton)
        relax.append((side, len(body.springs), t_lammps, lammps[0][2], reached, t_newton, newton[0][2],
                      newton[0][3], max(run[1] for run in newton)))
        body.close()
    if relax:
        print(f"\nstatic relaxation (D=0): LAMMPS minimize cg (harmonic/omp, 1 thread) to ftol {args.ftol:g} F_s, "
              f"then MSMNewton to the max|F| LAMMPS reached; best of {args.relax_repeat} ({load()})")
        print(f"{'springs':>8} {'LAMMPS s':>9} {'iters':>6} {'max|F|/F_s':>10} {'Newton s':>9} {'steps':>5} "
              f"{'Krylov':>6} {'max|F|/F_s':>10} {'Newton/LAMMPS':>13}")
        for side, P, t_l, it_l, f_l, t_n, steps, krylov, f_n in relax:
            print(f"{P:8d} {t_l:9.3f} {it_l:6d} {f_l:10.1e} {t_n:9.3f} {steps:5d} {krylov:6d} {f_n:10.1e} "
                  f"{t_n / t_l:13.2f}")


if __name__ == "__main__":
    main()
