"""The paper's experiments as functions that return a report (Section 4)."""
import os
import time

import numpy as np
from ase.constraints import FixAtoms
from ase.io import Trajectory
from ase.optimize import FIRE

from .calculator import MSMCalculator
from .material import Material
from .network import random_network


def uniform_expansion_theory(material, strain):
    """Cauchy stress of a uniform expansion by ``strain`` of an isotropic MSM.

    sigma = 3 K eps (1 + eps) / (1 + eps)^3: the spring forces grow with the rest
    length (factor 1 + eps), the volume with (1 + eps)^3.  First order: 3 K eps.
    """
    return 3.0 * material.K * strain / (1.0 + strain) ** 2


def expand(atoms, strain):
    """Scale positions and cell uniformly about the origin by 1 + strain."""
    atoms.set_cell(atoms.cell * (1.0 + strain), scale_atoms=True)


def uniaxial_atoms(network, springs, material, strain):
    """Figure 3's set-up: the body scaled along x by 1 + strain, its x-borders frozen.

    The nodes within ``network.cutoff`` of either x face carry FixAtoms (they hold the
    imposed strain); all others, the y and z faces included, are free.
    """
    atoms = network.atoms
    x = atoms.positions[:, 0]
    atoms.set_constraint(FixAtoms(mask=(x < network.cutoff) | (x > network.box[0] - network.cutoff)))
    atoms.calc = MSMCalculator(springs, material=material)
    atoms.positions[:, 0] *= 1.0 + strain
    return atoms


def relax_expanded_cube(network=None, material=None, rule="k", strain=0.01, fmax=1e-6,
                        trajectory=None, logfile="-", optimizer=FIRE, max_steps=100_000):
    """Section 4: expand the cube uniformly, hold the non-inner nodes, relax.

    Returns a dict with the network size, the mean diagonal virial stress of the bulk
    (springs with midpoints in the bulk region, over its volume) before and after
    relaxation, the theory value and the time of each step.
    """
    report = {}
    t0 = time.perf_counter()
    network = random_network(seed=1) if network is None else network
    material = Material(K=100.0, nu=0.25) if material is None else material
    report["t_network"] = time.perf_counter() - t0
    springs = network.with_stiffness(material, rule)
    atoms = network.atoms
    atoms.calc = MSMCalculator(springs, material=material)
    expand(atoms, strain)
    bulk_p = network.bulk_springs()
    lo, hi = network.bulk_region()
    bulk_volume = np.prod(hi - lo) * (1.0 + strain) ** 3

    def bulk_stress():
        return float(np.mean(atoms.calc.region_stress(atoms, bulk_p, bulk_volume)[:3]))

    report.update(nodes=len(network), springs=len(springs), springs_per_inner_node=network.springs_per_inner_node,
                  inner_nodes=int(network.inner.sum()), theory=uniform_expansion_theory(material, strain),
                  first_order=3.0 * material.K * strain, sigma_scaled=bulk_stress())
    t1 = time.perf_counter()
    traj = None
    if trajectory is not None:
        traj = Trajectory(os.fspath(trajectory), "w", atoms)
        traj.write()
    opt = optimizer(atoms, logfile=logfile)
    if traj is not None:
        opt.attach(traj.write, interval=max_steps + 1)  # no intermediate frames
    converged = opt.run(fmax=fmax, steps=max_steps)
    if traj is not None:
        traj.write()
        traj.close()
    report.update(t_relax=time.perf_counter() - t1, steps=opt.nsteps, converged=bool(converged),
                  fmax=float(np.max(np.linalg.norm(atoms.get_forces(), axis=1))),
                  sigma_relaxed=bulk_stress(), atoms=atoms)
    return report
