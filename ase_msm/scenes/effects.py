"""The effects registry: every computation a scene can need, in run order, with its cost.

An effect computes one value from the run's ``Context`` (``compute``); ``then`` applies
it to the run (the table a tuning returns, the atoms a load makes).  ``seconds`` is its
time on the paper cube here (6,860 nodes, 54k springs, one BLAS thread), scaled by the
spring count, plus ``base`` seconds that do not grow with it (a plot's rendering, the
interpreter's share); ``count`` names the process counter
(``ase_msm.base.counters``) that a computed, not cached, value increments.  Which effects
a scene needs follows from its outputs (``outputs.OUTPUTS``) and its variant, in
``plan.effects``; ``run.run_scene`` runs exactly those, in the order of ``EFFECTS``.
"""
from dataclasses import dataclass
from typing import Callable

import numpy as np
from ase.optimize import FIRE, LBFGS

from ..analysis import measures
from ..analysis.elastic import elastic_tensor, moduli
from ..analysis.hardy import HardyProbes, node_probes
from ..analysis.loads import expand, uniaxial_atoms
from ..analysis.uniaxial import middle_response
from ..io import springview
from ..kernel.calculator import MSMCalculator
from ..model.network import Network, cubic_lattice_network, random_network
from ..static.newton import MSMNewton, curvature_scale
from ..tuning.registry import VARIANTS
from . import writers
from .fracture_effect import fracture_test
from .shrinkage_effect import shrinkage_test
from .outputs import OUTPUTS, loaded
from .spec import SceneError, material_of


class Context:
    """What a scene's effects read and write: the scene, its material, the network, the
    table and D in use, the atoms, each effect's value (``values``) and the report."""

    def __init__(self, scene, report, paths, overwrite):
        self.scene, self.report, self.paths, self.overwrite = scene, report, paths, overwrite
        self.material = material_of(scene)
        self.variant = VARIANTS[scene.stiffness.variant]
        self.values, self.network, self.springs, self.atoms = {}, None, None, None
        self.D = None  # a calibrating variant's D (elastic-tune); None: the material's
        self.scaled_positions = self.scaled_frame = None

    def calculator(self):
        """An MSMCalculator of the table in use, with the calibrated D if there is one."""
        if self.D is None:
            return MSMCalculator(self.springs, material=self.material)
        return MSMCalculator(self.springs, D=self.D)

    @property
    def radius(self):
        """The Hardy probe radius in Å (``hardy.radius`` is in units of the mean spring length)."""
        return self.scene.hardy.radius * float(np.mean(self.springs.rest_length_p))

    @property
    def theory(self):
        """The uniform expansion's stress (None under a uniaxial load)."""
        load = self.scene.load
        return measures.uniform_expansion_theory(self.material, load.strain) if load.kind == "expand" else None


@dataclass(frozen=True)
class Effect:
    """One computation: ``compute(ctx) -> value``, ``then(ctx, value)`` (optional), its cost
    on the paper cube (``seconds``, scaled by the spring count, plus ``base``, not) and the
    ``count`` it increments."""

    name: str
    compute: Callable
    seconds: float
    base: float = 0.0
    count: str | None = None
    then: Callable | None = None


def build_network(spec):
    """The scene's network; a ValueError of the builders (a box too small for the cutoff, say)
    becomes a SceneError naming the [network] section."""
    try:
        if spec.kind == "lattice":
            return cubic_lattice_network(spec.shape, spec.spacing, pbc=spec.pbc, angle=spec.angle)
        if spec.kind == "file":
            return Network.load(spec.path)
        return random_network(spec.box, spec.min_dist, spec.cutoff, spec.seed, spec.max_rejections, pbc=spec.pbc)
    except ValueError as error:
        raise SceneError(f"[network] {spec.kind}: {error}") from error


def _network_built(ctx, network):
    ctx.network = network
    ctx.report["network"] = dict(nodes=len(network), springs=len(network.springs), S=network.springs_per_inner_node)
    if network.periodic and loaded(ctx.scene):  # a periodic file: the spec could not know
        raise SceneError(f"network.path = {ctx.scene.network.path!r} is a periodic network: outputs "
                         f"{loaded(ctx.scene)} load the body at its borders, and it has none")
    if ctx.variant.periodic and not network.periodic:
        raise SceneError(f"network.path = {ctx.scene.network.path!r} is a free network: stiffness.variant = "
                         f"{ctx.variant.name!r} needs a periodic one")


def _tune(ctx):
    """Only the scene's own variant is tuned (from its start table)."""
    try:
        return ctx.variant.tune(ctx.network, ctx.springs, ctx.material, **ctx.scene.stiffness.options)
    except ValueError as error:  # an option's value the tuning refuses, an unreachable material
        raise SceneError(f"stiffness.variant = {ctx.variant.name!r}, options = {ctx.scene.stiffness.options!r}: "
                         f"{error}") from error


def _tuned(ctx, value):
    ctx.springs, tuning = value
    ctx.report["tuning"] = tuning.summary()
    if ctx.variant.calibrates_D:
        ctx.D = tuning.D


def line_points(network, radius, count=61, axis=0, through=None):
    """Probe centres on the line along ``axis`` through the box centre, one probe radius
    plus ``cutoff`` clear of the border (the paper omits the border region)."""
    through = network.box / 2 if through is None else np.asarray(through, dtype=np.float64)
    margin = network.cutoff + radius
    points = np.repeat(through[None, :], count, axis=0)
    points[:, axis] = np.linspace(margin, network.box[axis] - margin, count)
    return points


def _line_probes(ctx):
    h, springs = ctx.scene.hardy, ctx.springs
    points = line_points(ctx.network, ctx.radius, h.points, h.axis, h.through or None)
    return HardyProbes(points, ctx.network.positions, springs.pairs_p2, ctx.radius, springs.shift_p3, ctx.network.cell)


def _load(ctx):
    load = ctx.scene.load
    if load.kind == "uniaxial":
        atoms = uniaxial_atoms(ctx.network, ctx.springs, ctx.material, load.strain, load.borders)
        atoms.calc = ctx.calculator()  # a calibrating variant's D
        return atoms
    atoms = ctx.network.atoms
    atoms.calc = ctx.calculator()
    expand(atoms, load.strain)
    return atoms


def _loaded(ctx, atoms):
    ctx.atoms, ctx.scaled_positions = atoms, atoms.positions.copy()
    if any(OUTPUTS[o].keeps_scaled_frame for o in ctx.scene.outputs):
        ctx.scaled_frame = springview.result_frame(atoms)


def relax(atoms, solver):
    """Relax ``atoms`` by the scene's solver; {steps, converged, fmax}."""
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


def _relaxed(ctx, value):
    ctx.report["relaxation"], ctx.atoms.positions = value  # a sweep's cached result: the positions too


def elastic_metrics(ctx):
    """The elastic tensor of the unloaded periodic network (``ase_msm.analysis.elastic``) with
    the table and D in use: the relaxed moduli, their ratios to the material's, the affine K
    and nu, both tensors, ``stable`` (Born's criterion, False with an UnstableTensorWarning),
    the smallest eigenvalue and the solver that answered."""
    atoms = ctx.network.make_atoms(constrained=False)
    atoms.calc = ctx.calculator()
    try:
        result = elastic_tensor(atoms)
    except ValueError as error:  # a free network from a file, floppy modes
        raise SceneError(f"outputs elastic: {error}") from error
    material, relaxed, affine = ctx.material, result.moduli, moduli(result.affine)
    return dict(K=relaxed["K"], G=relaxed["G"], E=relaxed["E"], nu=relaxed["nu"], K_ratio=relaxed["K"] / material.K,
                E_ratio=relaxed["E"] / material.E, nu_set=material.nu, zener=relaxed["zener"],
                anisotropy=relaxed["universal_anisotropy"], K_affine=affine["K"], nu_affine=affine["nu"],
                stable=result.stable, min_eigenvalue=result.min_eigenvalue, solver=result.solver,
                relaxed=result.relaxed.tolist(), affine=result.affine.tolist())


def _young(ctx):
    forces = measures.plane_forces(ctx.atoms)
    box, strain, material = ctx.network.box, ctx.scene.load.strain, ctx.material
    E = measures.young_modulus(forces, box, strain, material.nu)
    E_plain = measures.plain_modulus(forces, box, strain)
    return dict(E=E, E_plain=E_plain, E_theory=material.E, E_ratio=E / material.E,
                E_plain_ratio=E_plain / material.E, plane_forces=forces.tolist())


def _line(ctx, quantity):
    probes, c = ctx.values["bonds line"], ctx.scene.hardy.component
    return (probes.stress(ctx.atoms) if quantity == "stress" else probes.strain(ctx.atoms.positions))[:, c]


def _bulk(ctx):
    return measures.bulk_stress(ctx.atoms, ctx.network, ctx.scene.load.strain)


TUNING_SECONDS = {"kL-tune": 0.1, "ikL-tune": 1.2, "elastic-tune": 6.0,  # elastic-tune: ~8 tensors of a 10^3 cell
                  "surface-tune": 20.0}  # elastic-tune of a 6^3 cell and 3-4 slabs; 0 when cached

EFFECTS = {e.name: e for e in (
    Effect("network", lambda ctx: build_network(ctx.scene.network), 0.3, base=0.03, count="network",
           then=_network_built),
    Effect("stiffness", lambda ctx: ctx.network.with_stiffness(ctx.material, ctx.variant.rule,
                                                               ctx.scene.stiffness.density), 0.01,
           then=lambda ctx, springs: setattr(ctx, "springs", springs)),
    *(Effect(f"tuning {v.name}", _tune, TUNING_SECONDS[v.name], count="tuning", then=_tuned)
      for v in VARIANTS.values() if v.method is not None),
    Effect("kl_score", lambda ctx: measures.kl_score(ctx.network, ctx.springs), 0.007),
    Effect("elastic", elastic_metrics, 0.8),  # a periodic 10^3 cell (49k springs), Krylov, D = 0
    Effect("bonds line", _line_probes, 0.045, count="bond_matrix"),  # the probes' search runs over every spring
    Effect("load", _load, 0.002, then=_loaded),
    Effect("bulk_stress scaled", _bulk, 0.02),  # the first stress of the loaded state
    Effect("line stress scaled", lambda ctx: _line(ctx, "stress"), 0.0, base=0.002),
    Effect("line strain scaled", lambda ctx: _line(ctx, "strain"), 0.0, base=0.001),
    Effect("relax", lambda ctx: (relax(ctx.atoms, ctx.scene.solver), ctx.atoms.positions.copy()), 0.1,
           count="relaxation", then=_relaxed),  # seconds: MSMNewton; plan.RELAX_SECONDS for the others
    Effect("bonds nodes", lambda ctx: node_probes(ctx.network, ctx.radius), 1.2, count="bond_matrix"),
    Effect("bulk_stress", _bulk, 0.01),
    Effect("line stress", lambda ctx: _line(ctx, "stress"), 0.0, base=0.002),
    Effect("line strain", lambda ctx: _line(ctx, "strain"), 0.0, base=0.001),
    Effect("node stress", lambda ctx: writers.node_stress(
        ctx.values["bonds nodes"], ctx.atoms, ctx.scaled_positions, ctx.scene.hardy.component,
        ctx.paths.get("hardy_nodes"), ctx.overwrite), 0.04, base=0.1),
    Effect("young", _young, 0.003),
    Effect("uniaxial", lambda ctx: middle_response(ctx.atoms, ctx.network.positions, ctx.network.box), 0.003),
    Effect("poisson", lambda ctx: measures.lateral_poisson(ctx.network.positions, ctx.atoms.positions,
                                                           ctx.network.box), 0.002),
    Effect("spring_forces", lambda ctx: writers.spring_forces(
        ctx.atoms, ctx.scene.files.slab, ctx.paths["spring_forces"], ctx.overwrite,
        f"nu = {ctx.scene.material.nu:g}, {ctx.scene.stiffness.variant}"), 0.3, base=0.7),  # base: the PNG
    Effect("spring_lammps", lambda ctx: writers.spring_lammps(ctx.atoms, ctx.paths["spring_lammps"], ctx.overwrite),
           0.5),
    Effect("spring_vtk", lambda ctx: writers.spring_vtk(ctx.atoms, ctx.scaled_positions, ctx.paths["spring_vtk"],
                                                        ctx.overwrite), 0.5),
    Effect("fracture", fracture_test, 0.0),  # seconds per break and breaks: plan.fracture_seconds
    Effect("shrinkage", shrinkage_test, 0.0),  # plan.shrinkage_seconds
    Effect("trajectory", lambda ctx: writers.write_trajectory(
        ctx.paths["trajectory"], ctx.scaled_frame, springview.result_frame(ctx.atoms), overwrite=ctx.overwrite), 0.03),
)}
