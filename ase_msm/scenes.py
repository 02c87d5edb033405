"""The paper's experiments as functions that return a report (Section 4).

The scenes run with the BLAS pool pinned to one thread (``ase_msm.threads``).
"""
import os
import time

import numpy as np
from ase.constraints import FixAtoms
from ase.io import Trajectory
from ase.optimize import FIRE

from .calculator import MSMCalculator
from .hardy import HardyProbes, default_radius, node_probes, von_mises
from .material import Material
from .network import random_network
from .solve import MSMNewton
from .threads import one_blas_thread
from .tuning import kl_score, variants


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


@one_blas_thread  # BLAS pinned to one thread around the numba work (ase_msm.threads)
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


def deviation(values, reference=None):
    """Eq. 17 (reference None: about the mean) or Eqs 18-19 (about ``reference``): an RMS."""
    values = np.asarray(values, dtype=np.float64)
    reference = values.mean() if reference is None else reference
    return float(np.sqrt(np.mean((values - reference) ** 2)))


def line_points(network, radius, count=61, axis=0, through=None):
    """Probe centres on the line along ``axis`` through the box centre, one probe radius
    plus ``cutoff`` clear of the border (the paper omits the border region)."""
    through = network.box / 2 if through is None else np.asarray(through, dtype=np.float64)
    margin = network.cutoff + radius
    points = np.repeat(through[None, :], count, axis=0)
    points[:, axis] = np.linspace(margin, network.box[axis] - margin, count)
    return points


@one_blas_thread  # BLAS pinned to one thread around the numba work (ase_msm.threads)
def cube_scene(network=None, material=None, rule="k", springs=None, strain=0.01, component=1,
               optimizer=None, fmax=1e-8, logfile=None, trajectory=None, extxyz=None):
    """Section 4, Figures 4-5: expand the cube uniformly, hold the non-inner nodes, relax,
    and read Hardy stress and strain along the line (x, L/2, L/2).

    ``component`` is the Voigt index of the sampled sigma and eps (1: the paper's 22).
    ``springs`` overrides the Eq. 15 table built with ``rule``.  Optional files:
    ``trajectory`` (the scaled and the relaxed frame, for ase gui) and ``extxyz`` (the
    relaxed frame with per-node arrays hardy_sigma, von_mises and displacement, which ase
    gui can colour by; computed only when asked for).  Returns a report dict with the
    profiles, Delta, Delta_t and Delta_r (Eqs 17-19), means and the time of each step.
    """
    trajectory = None if trajectory is None else _fresh_path(trajectory)
    extxyz = None if extxyz is None else _fresh_path(extxyz)
    clock = _Clock()
    network = random_network(seed=1) if network is None else network
    material = Material(K=100.0, nu=0.25) if material is None else material
    clock.lap("network")
    springs = network.with_stiffness(material, rule) if springs is None else springs
    clock.lap("stiffness")
    radius = default_radius(springs.rest_length_p)
    probes = HardyProbes(line_points(network, radius), network.positions, springs.pairs_p2, radius)
    clock.lap("probes")
    atoms = network.atoms
    atoms.calc = MSMCalculator(springs, material=material)
    expand(atoms, strain)
    scaled = _profiles(probes, atoms, component)
    scaled_positions = atoms.positions.copy()
    clock.lap("scaled")
    opt = (optimizer or MSMNewton)(atoms, logfile=logfile)
    converged = opt.run(fmax=fmax, steps=1000 if optimizer is None else 100_000)
    clock.lap("relax")
    relaxed = _profiles(probes, atoms, component)
    clock.lap("measure")
    stress0, strain0 = uniform_expansion_theory(material, strain), strain
    report = dict(rule=rule, nodes=len(network), springs=len(springs), S_kL=kl_score(network, springs),
                  x=probes.points_m3[:, 0],
                  theory_sigma=stress0, theory_eps=strain0, steps=opt.nsteps, converged=bool(converged),
                  sigma_scaled=scaled[0], eps_scaled=scaled[1], sigma_relaxed=relaxed[0], eps_relaxed=relaxed[1])
    for state, (sigma, eps) in (("scaled", scaled), ("relaxed", relaxed)):
        report[f"mean_sigma_{state}"] = float(sigma.mean())
        report[f"mean_eps_{state}"] = float(eps.mean())
        report[f"Delta_sigma_{state}"] = deviation(sigma)
        report[f"Delta_eps_{state}"] = deviation(eps)
        report[f"Delta_t_sigma_{state}"] = deviation(sigma, stress0)
        report[f"Delta_t_eps_{state}"] = deviation(eps, strain0)
    report["Delta_r_sigma"] = deviation(relaxed[0] - scaled[0], 0.0)
    report["Delta_r_eps"] = deviation(relaxed[1] - scaled[1], 0.0)
    if trajectory is not None:
        _write_frames(trajectory, atoms, scaled_positions)
    if extxyz is not None:
        _write_extxyz(extxyz, network, atoms, scaled_positions, radius)
        clock.lap("extxyz")
    report["times"] = clock.laps
    report["atoms"] = atoms  # the relaxed state, with its calculator (for results.write_row)
    return report


class _Clock:
    def __init__(self):
        self.laps, self._last = {}, time.perf_counter()

    def lap(self, name):
        now = time.perf_counter()
        self.laps[name], self._last = now - self._last, now


def _profiles(probes, atoms, component):
    return probes.stress(atoms)[:, component], probes.strain(atoms.positions)[:, component]


def _fresh_path(path):
    path = os.fspath(path)
    if os.path.exists(path):
        raise FileExistsError(f"{path} exists; remove it or choose another name")
    return path


def _write_frames(path, atoms, scaled_positions):
    relaxed = atoms.positions.copy()
    with Trajectory(path, "w", atoms) as traj:
        atoms.positions = scaled_positions
        traj.write(atoms)
        atoms.positions = relaxed
        traj.write(atoms)


def _write_extxyz(path, network, atoms, scaled_positions, radius):
    from ase.io import write

    stress_n6 = node_probes(network, radius).stress(atoms)
    frame = atoms.copy()
    frame.calc = None
    frame.set_array("hardy_sigma_22", stress_n6[:, 1])
    frame.set_array("von_mises", von_mises(stress_n6))
    frame.set_array("displacement", atoms.positions - scaled_positions)
    write(path, frame, format="extxyz")


VARIANT_METRICS = ("Delta_t_eps_relaxed", "Delta_r_sigma", "Delta_t_sigma_relaxed")


@one_blas_thread  # BLAS pinned to one thread around the numba work (ase_msm.threads)
def compare_variants(network=None, material=None, strain=0.01, fmax=1e-8, logfile=None):
    """Figures 11-13: the cube scene for k const, kL const, kL-tune and ikL-tune.

    Returns {variant: cube_scene report}, each with ``tuning`` (the TuningReport) and
    ``t_tuning`` (seconds to build the table) added.
    """
    network = random_network(seed=1) if network is None else network
    material = Material(K=100.0, nu=0.25) if material is None else material
    reports = {}
    for name, (springs, tuning) in variants(network, material, logfile=logfile).items():
        report = cube_scene(network, material, rule=name, springs=springs, strain=strain, fmax=fmax)
        report.update(tuning=tuning, t_tuning=tuning.seconds)
        reports[name] = report
    return reports


def plot_variants(reports_by_seed, path):
    """Bar plot of the VARIANT_METRICS per variant (mean and spread over seeds) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(next(iter(reports_by_seed)).keys())
    labels = {"Delta_t_eps_relaxed": r"$\Delta_t\,\epsilon_{22}$ (Fig. 11)",
              "Delta_r_sigma": r"$\Delta_r\,\sigma_{22}$ (Fig. 12)",
              "Delta_t_sigma_relaxed": r"$\Delta_t\,\sigma_{22}$ (Fig. 13)"}
    fig, axes = plt.subplots(1, len(VARIANT_METRICS), figsize=(12, 3.6))
    for ax, metric in zip(axes, VARIANT_METRICS):
        values = np.array([[reports[name][metric] for name in names] for reports in reports_by_seed])
        ax.bar(names, values.mean(axis=0), yerr=values.std(axis=0) if len(values) > 1 else None, capsize=3)
        ax.set_title(labels[metric])
        ax.tick_params(axis="x", labelrotation=20)
    fig.tight_layout()
    fig.savefig(_fresh_path(path), dpi=120)
    plt.close(fig)
