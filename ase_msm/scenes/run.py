"""Run a scene: only the planned effects, each timed and logged, into a report dict.

A report holds ``effects`` (the names of the computations that ran, in order), ``times``
(wall seconds per effect and ``total``), ``cpu_times`` (this process's CPU seconds, the
measure that a shared machine's load does not inflate), ``metrics`` (keyed by output name),
``cached`` / ``cached_cpu`` (the seconds of effects a sweep's cache supplied instead),
``counts``, ``files`` and ``state`` (the network, table, final atoms and material: Python
objects, left out of the JSON).
"""
import time
from collections import Counter

import numpy as np
from ase.optimize import FIRE, LBFGS

from ..analysis import measures
from ..analysis.elastic import elastic_tensor, moduli
from ..analysis.hardy import HardyProbes, node_probes
from ..analysis.loads import expand, uniaxial_atoms
from ..base.threads import one_blas_thread
from ..io import springview
from ..kernel.calculator import MSMCalculator
from ..model.network import Network, cubic_lattice_network, random_network
from ..static.newton import MSMNewton, curvature_scale
from ..tuning import ikl_tune, kl_tune
from . import writers as scene_files
from .plan import cache_keys
from .spec import TUNING_OPTIONS, UNLOADED_OUTPUTS, SceneError, material_of

COUNTS = Counter()  # process-wide: networks, tables, tunings, relaxations and bond matrices built


class _Log:
    def __init__(self, name, logfile):
        self.name, self.out = name, logfile

    def __call__(self, text):
        if self.out is not None:
            self.out.write(f"{self.name}: {time.strftime('%H:%M:%S')} {text}\n")
            self.out.flush()


class Runner:
    """One scene's run: ``effect(name, fn)`` times fn, records it and logs a line."""

    def __init__(self, scene, logfile=None, cache=None):
        self.scene, self.log = scene, _Log(scene.name, logfile)
        self.cache = {} if cache is None else cache
        self.report = dict(scene=scene.name, effects=[], times={}, cpu_times={}, metrics={}, cached={},
                           cached_cpu={}, counts=Counter(),
                           files={})

    def effect(self, name, fn, key=None, count=None):
        """fn() as effect ``name``; with a ``key`` a sweep's earlier result is reused;
        ``count`` names the counter that a computed (not reused) result increments."""
        if key is not None and key in self.cache:
            value, seconds, cpu = self.cache[key]
            self.report["cached"][name], self.report["cached_cpu"][name] = seconds, cpu
            self.log(f"{name:<22} cached")
            return value
        t0, c0 = time.perf_counter(), time.process_time()
        value = fn()
        seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
        self.report["effects"].append(name)
        self.report["times"][name], self.report["cpu_times"][name] = seconds, cpu
        self.log(f"{name:<22} {seconds:8.3f} s")
        if count is not None:
            COUNTS[count] += 1
            self.report["counts"][count] += 1
        if key is not None:
            self.cache[key] = (value, seconds, cpu)
        return value


def build_network(spec):
    """The scene's network; a ValueError of the builders (a box too small for the cutoff, say)
    becomes a SceneError naming the [network] section."""
    try:
        if spec.kind == "lattice":
            return cubic_lattice_network(spec.shape, spec.spacing, pbc=spec.pbc)
        if spec.kind == "file":
            return Network.load(spec.path)
        return random_network(spec.box, spec.min_dist, spec.cutoff, spec.seed, spec.max_rejections, pbc=spec.pbc)
    except ValueError as error:
        raise SceneError(f"[network] {spec.kind}: {error}") from error


def build_table(network, material, stiffness):
    rule = "k" if stiffness.variant == "k const" else "kL"
    return network.with_stiffness(material, rule, stiffness.density)


def tune(network, springs, material, stiffness):
    """Only the scene's own variant is tuned (from kL const, the paper's start)."""
    method = kl_tune if stiffness.variant == "kL-tune" else ikl_tune
    options = {k: v for k, v in stiffness.options.items() if k in TUNING_OPTIONS[stiffness.variant]}
    try:
        return method(network, springs, material, **options)
    except ValueError as error:  # an option's value the tuning refuses: the scene is at fault
        raise SceneError(f"stiffness.options = {stiffness.options!r}: {error}") from error


def line_points(network, radius, count=61, axis=0, through=None):
    """Probe centres on the line along ``axis`` through the box centre, one probe radius
    plus ``cutoff`` clear of the border (the paper omits the border region)."""
    through = network.box / 2 if through is None else np.asarray(through, dtype=np.float64)
    margin = network.cutoff + radius
    points = np.repeat(through[None, :], count, axis=0)
    points[:, axis] = np.linspace(margin, network.box[axis] - margin, count)
    return points


def relax(atoms, solver):
    if solver.name == "newton":
        opt = MSMNewton(atoms, logfile=None)
    elif solver.name == "fire":
        opt = FIRE(atoms, logfile=None)
    else:
        opt = LBFGS(atoms, alpha=curvature_scale(atoms), logfile=None)
    converged = opt.run(fmax=solver.fmax, steps=solver.max_steps)
    forces = atoms.get_forces()
    return dict(steps=int(opt.nsteps), converged=bool(converged),
                fmax=float(np.max(np.linalg.norm(forces, axis=1))) if len(forces) else 0.0)


@one_blas_thread  # BLAS pinned to one thread around the numba work (ase_msm.base.threads)
def run_scene(scene, logfile=None, cache=None, overwrite=False):
    """Run ``scene`` (a spec.Scene); returns the report dict (module docstring)."""
    outputs = set(scene.outputs)
    paths = scene_files.paths(scene, overwrite)
    run = Runner(scene, logfile, cache)
    report, metrics = run.report, run.report["metrics"]
    t_start = time.perf_counter()
    material = material_of(scene)
    keys = cache_keys(scene)
    network = run.effect("network", lambda: build_network(scene.network), key=keys["network"], count="network")
    report["network"] = dict(nodes=len(network), springs=len(network.springs), S=network.springs_per_inner_node)
    loaded = [o for o in scene.outputs if o not in UNLOADED_OUTPUTS]
    if network.periodic and loaded:  # a periodic file: the spec could not know
        raise SceneError(f"network.path = {scene.network.path!r} is a periodic network: outputs {loaded} load the body "
                         f"at its borders, and it has none (it takes {', '.join(UNLOADED_OUTPUTS)})")
    springs = run.effect("stiffness", lambda: build_table(network, material, scene.stiffness), key=keys["stiffness"])
    if scene.stiffness.variant in ("kL-tune", "ikL-tune"):
        name = f"tuning {scene.stiffness.variant}"
        springs, tuning = run.effect(name, lambda: tune(network, springs, material, scene.stiffness),
                                     key=keys[name], count="tuning")
        report["tuning"] = dict(iterations=tuning.iterations, stop_reason=tuning.stop_reason,
                                S_kL=tuning.s_kl[-1])
    if "kl_score" in outputs:
        metrics["kl_score"] = dict(S_kL=run.effect("kl_score", lambda: measures.kl_score(network, springs)))
    if "elastic" in outputs:
        metrics["elastic"] = run.effect("elastic", lambda: elastic_metrics(network, springs, material))
    atoms = network.atoms
    if outputs - set(UNLOADED_OUTPUTS):
        atoms = _mechanics(run, scene, network, springs, material, paths, overwrite, keys)
    # the final state, for a database row or a sweep's Figure 3 (not written to the JSON)
    report["state"] = dict(network=network, springs=springs, atoms=atoms, material=material)
    report["times"]["total"] = time.perf_counter() - t_start
    report["counts"] = dict(report["counts"])
    return report


def _mechanics(run, scene, network, springs, material, paths, overwrite, keys):
    outputs, metrics, load = set(scene.outputs), run.report["metrics"], scene.load
    probes = None
    radius = scene.hardy.radius * float(np.mean(springs.rest_length_p))  # the probe radius, in Å
    if outputs & {"hardy_line", "strain_line"}:
        h = scene.hardy
        points = line_points(network, radius, h.points, h.axis, h.through or None)
        probes = run.effect("bonds line", lambda: HardyProbes(points, network.positions, springs.pairs_p2, radius,
                                                                        springs.shift_p3, network.cell),
                            key=keys["bonds line"], count="bond_matrix")

    def apply_load():
        if load.kind == "uniaxial":
            return uniaxial_atoms(network, springs, material, load.strain, load.borders)
        atoms = network.atoms
        atoms.calc = MSMCalculator(springs, material=material)
        expand(atoms, load.strain)
        return atoms

    atoms = run.effect("load", apply_load)
    theory = measures.uniform_expansion_theory(material, load.strain) if load.kind == "expand" else None
    scaled = {}
    if "bulk_stress" in outputs:
        scaled["bulk"] = run.effect("bulk_stress scaled", lambda: measures.bulk_stress(atoms, network, load.strain))
    c = scene.hardy.component
    if "hardy_line" in outputs:
        scaled["sigma"] = run.effect("line stress scaled", lambda: probes.stress(atoms)[:, c])
    if "strain_line" in outputs:
        scaled["eps"] = run.effect("line strain scaled", lambda: probes.strain(atoms.positions)[:, c])
    scaled_frame = springview.result_frame(atoms) if "trajectory" in outputs else None
    scaled_positions = atoms.positions.copy()
    result = run.effect("relax", lambda: (relax(atoms, scene.solver), atoms.positions.copy()), key=keys["relax"],
                        count="relaxation")
    run.report["relaxation"], atoms.positions = result[0], result[1]
    if "hardy_nodes" in outputs:
        nodes = run.effect("bonds nodes", lambda: node_probes(network, radius),
                           key=keys["bonds nodes"], count="bond_matrix")
    if "bulk_stress" in outputs:
        relaxed = run.effect("bulk_stress", lambda: measures.bulk_stress(atoms, network, load.strain))
        metrics["bulk_stress"] = dict(scaled=scaled["bulk"].tolist(), relaxed=relaxed.tolist(),
                                      mean_diagonal_scaled=float(np.mean(scaled["bulk"][:3])),
                                      mean_diagonal=float(np.mean(relaxed[:3])), theory=theory,
                                      ratio=float(np.mean(relaxed[:3]) / theory) if theory else None)
    if "hardy_line" in outputs:
        sigma = run.effect("line stress", lambda: probes.stress(atoms)[:, c])
        metrics["hardy_line"] = _profile(probes, scaled["sigma"], sigma, theory, scene.hardy.axis)
    if "strain_line" in outputs:
        eps = run.effect("line strain", lambda: probes.strain(atoms.positions)[:, c])
        metrics["strain_line"] = _profile(probes, scaled["eps"], eps, load.strain if theory else None,
                                           scene.hardy.axis)
    if "hardy_nodes" in outputs:
        metrics["hardy_nodes"] = run.effect("node stress", lambda: scene_files.node_stress(
            nodes, atoms, scaled_positions, c, paths.get("hardy_nodes"), overwrite))
    if "young" in outputs:
        metrics["young"] = run.effect("young", lambda: _young(atoms, network, load.strain, material))
    if "poisson" in outputs:
        nu, eps_xx, eps_lat = run.effect("poisson", lambda: measures.lateral_poisson(
            network.positions, atoms.positions, network.box))
        nu_set = scene.material.nu  # as written in the scene (material.nu carries the (C, D) round trip's noise)
        metrics["poisson"] = dict(nu=nu, nu_set=nu_set, error=nu - nu_set, eps_axial=eps_xx,
                                  eps_lateral=eps_lat)
    if "spring_forces" in outputs:
        metrics["spring_forces"] = run.effect("spring_forces", lambda: scene_files.spring_forces(
            atoms, scene.files.slab, paths["spring_forces"], overwrite))
    if "trajectory" in outputs:
        metrics["trajectory"] = run.effect("trajectory", lambda: scene_files.write_trajectory(
            paths["trajectory"], scaled_frame, springview.result_frame(atoms), overwrite=overwrite))
    run.report["files"] = dict(paths)
    return atoms


def _profile(probes, scaled, relaxed, theory, axis):
    """Eqs 17-19 on a line profile: Delta about the mean, Delta_t about theory, Delta_r;
    ``x``: the probes' coordinate along the line's ``axis``."""
    out = dict(x=probes.points_m3[:, axis].tolist(), radius=probes.radius, springs_touched=int(probes.touched_p.size),
               scaled=scaled.tolist(), relaxed=relaxed.tolist(), theory=theory,
               mean_scaled=float(scaled.mean()), mean_relaxed=float(relaxed.mean()),
               Delta_scaled=measures.deviation(scaled), Delta_relaxed=measures.deviation(relaxed),
               Delta_r=measures.deviation(relaxed - scaled, 0.0))
    if theory is not None:
        out.update(Delta_t_scaled=measures.deviation(scaled, theory),
                   Delta_t_relaxed=measures.deviation(relaxed, theory))
    return out


def elastic_metrics(network, springs, material):
    """The elastic tensor of the unloaded periodic network (``ase_msm.analysis.elastic``): the relaxed
    moduli, their ratios to the material's, the affine K and nu, both tensors, ``stable`` (Born's
    criterion, False with an UnstableTensorWarning), the smallest eigenvalue and the solver that answered."""
    atoms = network.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(springs, material=material)
    try:
        result = elastic_tensor(atoms)
    except ValueError as error:  # a free network from a file, floppy modes
        raise SceneError(f"outputs elastic: {error}") from error
    relaxed, affine = result.moduli, moduli(result.affine)
    return dict(K=relaxed["K"], G=relaxed["G"], E=relaxed["E"], nu=relaxed["nu"], K_ratio=relaxed["K"] / material.K,
                E_ratio=relaxed["E"] / material.E, nu_set=material.nu, zener=relaxed["zener"],
                anisotropy=relaxed["universal_anisotropy"], K_affine=affine["K"], nu_affine=affine["nu"],
                stable=result.stable, min_eigenvalue=result.min_eigenvalue, solver=result.solver,
                relaxed=result.relaxed.tolist(), affine=result.affine.tolist())


def _young(atoms, network, strain, material):
    forces = measures.plane_forces(atoms)
    E = measures.young_modulus(forces, network.box, strain, material.nu)
    E_plain = measures.plain_modulus(forces, network.box, strain)
    return dict(E=E, E_plain=E_plain, E_theory=material.E, E_ratio=E / material.E,
                E_plain_ratio=E_plain / material.E, plane_forces=forces.tolist())
