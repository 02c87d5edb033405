"""Where the static solver stays stable: residuals, iterations and condition estimates at the edges.

Run: python benchmarks/stability_table.py [--box 10] [--seed 1]
(the paper's cube by default; --box 4 for a quick look).  Each row is one MSMNewton
run to fmax = 1e-9 max|f0| (relative to the starting forces), at most 1000 steps; a
failure prints the exception's name and its reason.  If Newton fails, the row is run
again after FIRE to 1e-3 max|f0| and says so.  Tables:

  nu       Figure 3 (x compressed 10 %, x-borders frozen) and Section 4 (1 % uniform
           expansion, non-inner nodes frozen) at E = 100 for nu towards 0.5 and -1;
           dx = max change of the relaxed positions from the previous nu of the row's
           branch (the approach to the limit), eps_yy = lateral strain of the middle slab.
  <S>      Section 4's expansion, nu = 0.25 and 0.4, cutoffs from 0.885 down to 0.6.
  strain   Figure 3's set-up from -30 % to +30 %, with the shortest spring and the
           inverted springs (ase_msm.static.guards) of the result.
  scale    K from 1e-6 to 1e6 and every length times 1e-3..1e3: the relaxed bulk stress
           over 3 K eps, which should not depend on either.
  shift    the cube translated by up to 1e8 Angstrom: stress error of the scaled and the
           relaxed state against the untranslated run, and the force floor at rest.
cond1 is guards.condition_estimate (LU-based, 1-norm) of the constrained Jacobian at the result.
"""
import time

import numpy as np
from ase.constraints import FixAtoms
from ase.optimize import FIRE
from common import argument_parser, machine

from ase_msm import Material, MSMCalculator, Network, random_network
from ase_msm.scenes import expand, uniaxial_atoms, uniform_expansion_theory
from ase_msm.static.guards import condition_estimate, inverted_springs, local_deformation
from ase_msm.static.newton import ConvergenceError, MSMNewton

RTOL = 1e-9


def free_nodes(atoms):
    fixed = np.zeros(len(atoms), bool)
    for constraint in atoms.constraints:
        fixed[constraint.index] = True
    return np.flatnonzero(~fixed)


MAX_STEPS = 1000


def newton(atoms, f0, max_steps=MAX_STEPS):
    """MSMNewton to RTOL f0: its result string, steps and linear iterations."""
    opt = MSMNewton(atoms, logfile=None)
    try:
        result = "ok" if opt.run(fmax=RTOL * f0, steps=max_steps) else f"{max_steps} steps"
    except ConvergenceError as error:
        reasons = {"network is floppy": "floppy node", "linear solve": "linear solve", "no step": "no decrease",
                   "no progress": "rounding floor"}
        result = "ConvergenceError (" + next((v for k, v in reasons.items() if k in str(error)), str(error)[:20]) + ")"
    return result, opt.nsteps, getattr(opt, "linear_iterations", -1)


def relax(make_atoms, fire_steps=20_000):
    """MSMNewton from the start ``make_atoms()``; if it fails, again after FIRE to 1e-3 max|f0|."""
    atoms = make_atoms()
    free = free_nodes(atoms)
    f0 = np.abs(atoms.get_forces()[free]).max()
    t = time.perf_counter()
    result, steps, lin = newton(atoms, f0)
    fire = ""
    if result != "ok" and "floppy node" not in result:  # FIRE cannot hold a loose node
        first, atoms = result, make_atoms()
        opt = FIRE(atoms, logfile=None)
        opt.run(fmax=1e-3 * f0, steps=fire_steps)
        result, steps, lin = newton(atoms, f0)
        fire = f"(Newton alone: {first}) FIRE {opt.nsteps} + {result}"
    f = np.abs(atoms.get_forces()[free]).max()
    assert np.isfinite(f), "non-finite forces after relaxation"
    row = dict(result=result, steps=steps, lin=lin, f0=f0, f=f, rel=f / f0, t=time.perf_counter() - t, fire=fire)
    row["cond1"] = condition_estimate(atoms) if result == "ok" else np.nan
    return atoms, row


def line(label, row, extra=""):
    return (f"{label} {row['result'][:32]:32} {row['steps']:5d} {row['lin']:6d} {row['f0']:9.2e} {row['rel']:9.1e} "
            f"{row['cond1']:9.2e} {row['t']:6.2f} {extra} {row['fire']}")


HEAD = f"{'result':32} {'steps':>5} {'lin':>6} {'max|f0|':>9} {'f/f0':>9} {'cond1':>9} {'t s':>6}"


def strained(network, springs, material, strain=0.01):
    atoms = network.atoms
    atoms.calc = MSMCalculator(springs, material=material)
    expand(atoms, strain)
    return atoms


def bulk_stress(atoms, network, strain):
    lo, hi = network.bulk_region()
    volume = np.prod(hi - lo) * (1.0 + strain) ** 3
    return float(np.mean(atoms.calc.region_stress(atoms, network.bulk_springs(), volume)[:3]))


def middle_lateral_strain(atoms, network):
    """eps_yy of the free nodes in the middle third along x (width of their y range)."""
    x0 = network.positions
    mid = (np.abs(x0[:, 0] - network.box[0] / 2) < network.box[0] / 6) & network.inner
    return np.ptp(atoms.positions[mid, 1]) / np.ptp(x0[mid, 1]) - 1.0


def nu_table(network):
    print(f"\n{'scene':8} {'nu':>7} {'D':>9} {HEAD} {'dx':>9} extra")
    for scene in ("compress", "expand"):
        for branch in ((0.25, 0.45, 0.49, 0.499, 0.4999), (0.25, -0.5, -0.9, -0.99, -0.999)):
            previous = None
            for nu in branch:
                material = Material.from_E_nu(100.0, nu)
                springs = network.with_stiffness(material, "k")
                if scene == "compress":
                    atoms, row = relax(lambda: uniaxial_atoms(network, springs, material, -0.1))
                    extra = f"eps_yy {middle_lateral_strain(atoms, network):+.5f}"
                else:
                    atoms, row = relax(lambda: strained(network, springs, material))
                    extra = f"sigma/3Ke {bulk_stress(atoms, network, 0.01) / uniform_expansion_theory(material, 0.01):.4f}"
                dx = np.nan if previous is None or row["result"] != "ok" else np.abs(atoms.positions - previous).max()
                previous = atoms.positions.copy() if row["result"] == "ok" else None
                print(line(f"{scene:8} {nu:7.4f} {material.D:9.6f}", row, f"{dx:9.2e} {extra}"))


def weak_nodes(network):
    """Nodes with at most 3 springs or springs that do not span 3D: loose now or once flattened."""
    spans = local_deformation(network.springs, network.positions, network.positions)[1]
    return (network.springs.degree_n <= 3) | ~spans


def connectivity_table(box, seed):
    """weak: inner nodes that are weak_nodes; the 'weak frozen' rows hold them fixed too."""
    print(f"\n{'cutoff':>6} {'<S>':>6} {'weak':>4} {'nu':>5} {HEAD} sigma/3Ke")
    for cutoff in (0.885, 0.75, 0.7, 0.65, 0.62, 0.6):
        network = random_network(box=(box,) * 3, cutoff=cutoff, seed=seed)
        weak_n = weak_nodes(network) & network.inner
        for nu in (0.25, 0.4):
            material = Material(K=100.0, nu=nu)
            springs = network.with_stiffness(material, "k")
            for frozen in (False, True) if weak_n.any() else (False,):
                def make_atoms():
                    atoms = strained(network, springs, material)
                    if frozen:
                        atoms.set_constraint(FixAtoms(mask=~network.inner | weak_n))
                    return atoms
                atoms, row = relax(make_atoms)
                ratio = bulk_stress(atoms, network, 0.01) / uniform_expansion_theory(material, 0.01)
                print(line(f"{cutoff:6.3f} {network.springs_per_inner_node:6.2f} {weak_n.sum():4d} {nu:5.2f}", row,
                           f"{ratio:.4f}{' weak frozen' if frozen else ''}"))


def strain_table(network):
    print(f"\n{'strain':>6} {'nu':>5} {HEAD} {'min L/L0':>8} inverted")
    for nu in (0.25, 0.45, -0.5):
        material = Material(K=100.0, nu=nu)
        springs = network.with_stiffness(material, "k")
        for strain in (-0.3, -0.2, -0.1, 0.1, 0.2, 0.3):
            atoms, row = relax(lambda: uniaxial_atoms(network, springs, material, strain))
            L_p = atoms.calc.spring_tensions(atoms)[1]
            inverted = int(inverted_springs(springs, network.positions, atoms.positions).sum())
            print(line(f"{strain:6.2f} {nu:5.2f}", row, f"{np.min(L_p / springs.rest_length_p):8.4f} {inverted}"))


def scaled(network, s):
    springs = network.springs.replace(rest_length=network.springs.rest_length_p * s)
    return Network(network.positions * s, springs, network.box * s, network.cutoff * s)


def scale_table(network):
    print(f"\n{'K':>7} {'length':>7} {HEAD} sigma/3Ke")
    for K, s in ((1e-6, 1.0), (1.0, 1.0), (1e6, 1.0), (100.0, 1e-3), (100.0, 1e3)):
        net = scaled(network, s)
        material = Material(K=K, nu=0.3)
        springs = net.with_stiffness(material, "k")
        atoms, row = relax(lambda: strained(net, springs, material))
        ratio = bulk_stress(atoms, net, 0.01) / uniform_expansion_theory(material, 0.01)
        print(line(f"{K:7.0e} {s:7.0e}", row, f"{ratio:.12f}"))


def shift_table(network):
    print(f"\n{'shift':>7} {HEAD} {'scaled err':>10} {'relaxed err':>11} {'|f| at rest':>11}")
    material = Material(K=100.0, nu=0.3)
    springs = network.with_stiffness(material, "k")
    reference = None
    for shift in (0.0, 1e3, 1e6, 1e8):
        def make_atoms():
            atoms = strained(network, springs, material)
            atoms.positions += shift
            return atoms
        scaled_stress = make_atoms().get_stress()
        atoms, row = relax(make_atoms)
        relaxed_stress = atoms.get_stress()
        if reference is None:
            reference = scaled_stress, relaxed_stress
        errors = [np.abs(a - b).max() / np.abs(b).max() for a, b in zip((scaled_stress, relaxed_stress), reference)]
        rest = strained(network, springs, material, 0.0)
        rest.positions += shift
        print(line(f"{shift:7.0e}", row, f"{errors[0]:10.1e} {errors[1]:11.1e} {np.abs(rest.get_forces()).max():11.1e}"))


def main():
    parser = argument_parser(__doc__)
    parser.add_argument("--box", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    network = random_network(box=(args.box,) * 3, seed=args.seed)
    print(f"machine: {machine()}")
    print(f"network: box {args.box}^3, seed {args.seed}: {network}; MSMNewton to fmax = {RTOL:g} max|f0|")
    nu_table(network)
    connectivity_table(args.box, args.seed)
    strain_table(network)
    scale_table(network)
    shift_table(network)


if __name__ == "__main__":
    main()
