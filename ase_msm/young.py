"""Section 6: Young's modulus of a compressed block (Eq. 24) and its dependence on connectivity."""
import time

import numpy as np

from .material import Material
from .network import random_network
from .scenes import uniaxial_atoms

BLOCK = (35.0, 7.5, 7.5)


def plane_forces(atoms, axis_position=None):
    """Normal force through the mid-plane of each axis, (F_x, F_y, F_z), tension positive.

    The force that the part beyond the plane x_i = c exerts on the part before it, summed
    over the springs that cross the plane: F_i = -sum_p S_p |u_p,i| (u_p the unit vector).
    ``axis_position`` defaults to the cell's mid-planes.
    """
    calc = atoms.calc
    S_p, L_p = calc.spring_tensions(atoms)
    x = atoms.positions
    a, b = calc.arrays.a_p, calc.arrays.b_p
    c = 0.5 * atoms.cell.lengths() if axis_position is None else np.asarray(axis_position, dtype=np.float64)
    forces = np.empty(3)
    for i in range(3):
        crossing = (x[a, i] - c[i]) * (x[b, i] - c[i]) < 0
        forces[i] = -np.sum(S_p[crossing] * np.abs(x[b, i] - x[a, i])[crossing] / L_p[crossing])
    return forces


def young_modulus(forces, box, strain, nu):
    """Eq. 24: E = (F_x/A_yz - nu (F_y/A_xz + F_z/A_xy)) / (dx/L_x), reference areas."""
    Lx, Ly, Lz = box
    return (forces[0] / (Ly * Lz) - nu * (forces[1] / (Lx * Lz) + forces[2] / (Lx * Ly))) / strain


def block_compression(network=None, material=None, springs=None, rule="kL", strain=-0.01,
                      optimizer=None, fmax=1e-8, logfile=None):
    """Compress a block along x (x-borders frozen, other faces free), relax, and measure
    E by Eq. 24 and by the plain F_x / A (Section 6; the paper's block is 35 x 7.5 x 7.5).

    Returns a report: E, E_plain, E_theory, their ratios, the relaxation steps and times.
    """
    from .solve import MSMNewton

    t0 = time.perf_counter()
    network = random_network(box=BLOCK, seed=1) if network is None else network
    material = Material(K=100.0, nu=0.25) if material is None else material
    springs = network.with_stiffness(material, rule) if springs is None else springs
    atoms = uniaxial_atoms(network, springs, material, strain)
    t1 = time.perf_counter()
    opt = (optimizer or MSMNewton)(atoms, logfile=logfile)
    converged = opt.run(fmax=fmax)
    t2 = time.perf_counter()
    forces = plane_forces(atoms)
    E = young_modulus(forces, network.box, strain, material.nu)
    E_plain = forces[0] / (network.box[1] * network.box[2]) / strain
    return dict(E=E, E_plain=E_plain, E_theory=material.E, ratio=E / material.E, ratio_plain=E_plain / material.E,
                plane_forces=forces, springs_per_inner_node=network.springs_per_inner_node,
                steps=opt.nsteps, converged=bool(converged), t_setup=t1 - t0, t_relax=t2 - t1, atoms=atoms)


CUTOFFS = (0.70, 0.75, 0.80, 0.85, 0.885, 0.95, 1.0)


def connectivity_sweep(cutoffs=CUTOFFS, material=None, box=BLOCK, min_dist=0.46, seed=1, strain=-0.01,
                       variant_names=None, logfile=None, on_state=None):
    """Figure 14: E / E_theory against the springs per inner node <S>, for the four variants.

    <S> is varied through the spring cutoff at fixed ``min_dist``.  Returns a list of rows
    (cutoff, <S>, variant, E ratio by Eq. 24, plain F/A ratio, seconds); a network the
    solver finds floppy gives a row with ``failed`` (the ConvergenceError's message) and
    no ratios.  ``on_state(network, springs, row, report)`` is called after each finished
    block (e.g. to write a database row).
    """
    from .solve import ConvergenceError
    from .tuning import variants

    material = Material(K=100.0, nu=0.25) if material is None else material
    rows = []
    for cutoff in cutoffs:
        network = random_network(box=box, min_dist=min_dist, cutoff=cutoff, seed=seed)
        for name, (springs, tuning) in variants(network, material).items():
            if variant_names is not None and name not in variant_names:
                continue
            row = dict(cutoff=cutoff, S=network.springs_per_inner_node, variant=name)
            try:
                report = block_compression(network, material, springs=springs, strain=strain, logfile=logfile)
            except ConvergenceError as error:
                rows.append(row | dict(failed=str(error)))
                continue
            rows.append(row | dict(ratio=report["ratio"], ratio_plain=report["ratio_plain"],
                                   converged=report["converged"], seconds=tuning.seconds + report["t_relax"]))
            if on_state is not None:
                on_state(network, springs, rows[-1], report)
    return rows


def plot_sweep(rows, path):
    """Figure 14: E / E_theory against <S>, one line per variant, to a new file ``path``."""
    import os

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if os.path.exists(path):
        raise FileExistsError(f"{path} exists; remove it or choose another name")
    fig, ax = plt.subplots(figsize=(6, 4))
    for name in dict.fromkeys(row["variant"] for row in rows):
        mine = [row for row in rows if row["variant"] == name and "failed" not in row]
        ax.plot([r["S"] for r in mine], [r["ratio"] for r in mine], "o-", label=name)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("springs per inner node <S>")
    ax.set_ylabel("E / E_theory (Eq. 24)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
