"""Quick start: a disordered cube with nu = 0.3, stretched 1 % along z, relaxed with FIRE.

Run: python examples/quickstart.py   (writes quickstart.traj; open it with `ase gui quickstart.traj`)
"""
import numpy as np
from ase.constraints import FixAtoms
from ase.optimize import FIRE

from ase_msm import Material, MSMCalculator, random_network

net = random_network(box=(6.0, 6.0, 6.0), seed=2)
mat = Material(K=100.0, nu=0.3)
springs = net.with_stiffness(mat, rule="kL")
atoms = net.atoms
z = atoms.positions[:, 2]
clamped = (z < net.cutoff) | (z > net.box[2] - net.cutoff)
atoms.set_constraint(FixAtoms(mask=clamped))       # hold the two z faces only
atoms.positions[:, 2] *= 1.01                       # stretch 1 % along z
atoms.calc = MSMCalculator(springs, material=mat)
FIRE(atoms, trajectory="quickstart.traj", logfile="-").run(fmax=1e-5, steps=5000)

lo, hi = net.bulk_region()
bulk = atoms.calc.region_stress(atoms, net.bulk_springs(), np.prod(hi - lo))
print(f"{net}; nu={mat.nu}, D={mat.D:.4f}")
print("bulk virial stress (xx yy zz yz xz xy):", np.round(bulk, 4))
