"""The outputs registry: one entry per scene output, the vocabulary of ``outputs = [...]``.

An output names the effects it needs (``effects.EFFECTS``; the network, its table and the
variant's tuning are always built, the load and the relaxation whenever an output is not
``unloaded``), builds its metrics from their values (``metric(ctx) -> dict``), and lists
the files it writes (suffixes after ``files.prefix``).  ``plan`` (what would run, its
cost) and ``run`` (running exactly that) both derive from this table, so they cannot
drift; a new output is one entry here (and its compute function, in the layer it measures).
"""
from dataclasses import dataclass
from typing import Callable

from ..analysis import measures
from . import writers


@dataclass(frozen=True)
class Output:
    """One scene output.

    Attributes
    ----------
    name : str
        The output's name in a scene's ``outputs`` list and in the report's ``metrics``.
    doc : str
        What it measures, for ``--help`` and the docs.
    effects : tuple of str
        The effects it needs (names in ``effects.EFFECTS``), beyond network, table, tuning,
        load and relaxation.
    metric : callable
        ``metric(ctx) -> dict``: its metrics from the effects' values (``ctx.values``).
    unloaded : bool
        Measured on the unloaded network: needs no load and no relaxation (and runs on a
        periodic network, which has no borders to load).
    load : str or None
        The ``load.kind`` it needs (None: any).
    periodic : bool
        Needs a periodic network.
    files : tuple of str
        Suffixes of the files it writes, after ``files.prefix``.
    keeps_scaled_frame : bool
        Keeps the scaled (loaded, unrelaxed) state's frame (a trajectory's first frame).
    own_load : bool
        Loads the body itself (the fracture test): the scene's load and relaxation are not run for it.
    """

    name: str
    doc: str
    effects: tuple
    metric: Callable
    unloaded: bool = False
    load: str | None = None
    periodic: bool = False
    files: tuple = ()
    keeps_scaled_frame: bool = False
    own_load: bool = False


def _profile(ctx, quantity, scaled, relaxed, theory):
    """Eqs 17-19 on a line profile: Delta about the mean, Delta_t about theory, Delta_r;
    ``x``: the probes' coordinate along the line's axis."""
    probes, scaled, relaxed = ctx.values["bonds line"], ctx.values[scaled], ctx.values[relaxed]
    out = dict(x=probes.points_m3[:, ctx.scene.hardy.axis].tolist(), radius=probes.radius,
               springs_touched=int(probes.touched_p.size), scaled=scaled.tolist(), relaxed=relaxed.tolist(),
               theory=theory, mean_scaled=float(scaled.mean()), mean_relaxed=float(relaxed.mean()),
               Delta_scaled=measures.deviation(scaled), Delta_relaxed=measures.deviation(relaxed),
               Delta_r=measures.deviation(relaxed - scaled, 0.0))
    if theory is not None:
        out.update(Delta_t_scaled=measures.deviation(scaled, theory),
                   Delta_t_relaxed=measures.deviation(relaxed, theory))
    return out


def _bulk_stress(ctx):
    scaled, relaxed, theory = ctx.values["bulk_stress scaled"], ctx.values["bulk_stress"], ctx.theory
    return dict(scaled=scaled.tolist(), relaxed=relaxed.tolist(), mean_diagonal_scaled=float(scaled[:3].mean()),
                mean_diagonal=float(relaxed[:3].mean()), theory=theory,
                ratio=float(relaxed[:3].mean() / theory) if theory else None)


def _poisson(ctx):
    nu, eps_xx, eps_lat = ctx.values["poisson"]
    nu_set = ctx.scene.material.nu  # as written in the scene (material.nu carries the (C, D) round trip's noise)
    return dict(nu=nu, nu_set=nu_set, error=nu - nu_set, eps_axial=eps_xx, eps_lateral=eps_lat)


def _uniaxial(ctx):
    r, material = ctx.values["uniaxial"], ctx.material
    return dict(r, E_theory=material.E, E_ratio=r["E"] / material.E, nu_set=ctx.scene.material.nu,
                nu_error=r["nu"] - ctx.scene.material.nu)


OUTPUTS = {o.name: o for o in (
    Output("bulk_stress", "virial stress of the bulk region, scaled and relaxed, against theory",
           ("bulk_stress scaled", "bulk_stress"), _bulk_stress),
    Output("hardy_line", "Hardy stress (Eq. 16) along a line of probes, Eqs 17-19",
           ("bonds line", "line stress scaled", "line stress"),
           lambda ctx: _profile(ctx, "stress", "line stress scaled", "line stress", ctx.theory)),
    Output("hardy_nodes", "Hardy stress at every node (an extxyz for ase gui)", ("bonds nodes", "node stress"),
           lambda ctx: ctx.values["node stress"], files=("_nodes.xyz",)),
    Output("strain_line", "local strain along the line of probes, Eqs 17-19",
           ("bonds line", "line strain scaled", "line strain"),
           lambda ctx: _profile(ctx, "strain", "line strain scaled", "line strain",
                                ctx.scene.load.strain if ctx.theory is not None else None)),
    Output("kl_score", "the kL-score S_kL (Eq. 20) of the unloaded table", ("kl_score",),
           lambda ctx: dict(S_kL=ctx.values["kl_score"]), unloaded=True),
    Output("young", "E of the block by Eq. 24 and by F/A", ("young",), lambda ctx: ctx.values["young"],
           load="uniaxial"),
    Output("poisson", "nu from the lateral strain of the block", ("poisson",), _poisson, load="uniaxial"),
    Output("uniaxial", "E and nu read in the middle third: axial stress over the window's strain "
           "(uniaxial with load.borders = 'sliding')", ("uniaxial",), _uniaxial, load="uniaxial"),
    Output("spring_forces", "Figure 3: total, direct, dispersive force per spring (PNG of a slab, extxyz)",
           ("spring_forces",), lambda ctx: ctx.values["spring_forces"], files=("_springs.png", "_springs.xyz")),
    Output("spring_lammps", "the springs as bonds for OVITO: LAMMPS data file + dump local of per-spring values",
           ("spring_lammps",), lambda ctx: ctx.values["spring_lammps"], files=("_springs.data", "_springs.dump")),
    Output("spring_vtk", "the springs as VTK PolyData lines for ParaView (per-spring values, node displacements)",
           ("spring_vtk",), lambda ctx: ctx.values["spring_vtk"], files=("_springs.vtp",)),
    Output("trajectory", "the scaled and relaxed frames as an ASE trajectory", ("trajectory",),
           lambda ctx: ctx.values["trajectory"], files=(".traj",), keeps_scaled_frame=True),
    Output("fracture", "a quasi-static fracture test ([fracture]): peak load, work, breaks, status, anisotropy, "
           "kink angle; the break history (CSV, JSON), crack and load PNGs, damage frames, broken springs (VTK; "
           "LAMMPS data + dump for OVITO)",
           ("fracture",), lambda ctx: ctx.values["fracture"], own_load=True,
           files=("_breaks.csv", "_breaks.json", "_crack.png", "_load.png", "_damage.extxyz", "_broken.vtp",
                  "_broken.data", "_broken.dump")),
    Output("shrinkage", "a slab on a held substrate cracked by a moving shrinkage front ([shrinkage], strengths "
           "from [fracture]): crack count and spacing against the front position, pattern anisotropy; history, "
           "top-view pattern and count PNGs, damage frames, broken springs (VTK; LAMMPS data + dump)",
           ("shrinkage",), lambda ctx: ctx.values["shrinkage"], own_load=True,
           files=("_shrinkage.csv", "_shrinkage.json", "_pattern.png", "_cracks.png", "_shrinkage.extxyz",
                  "_shrinkage.vtp", "_shrinkage.data", "_shrinkage.dump")),
    Output("elastic", "the 6 x 6 elastic tensor of the periodic network, affine and relaxed, and its moduli",
           ("elastic",), lambda ctx: ctx.values["elastic"], unloaded=True, periodic=True),
)}
UNLOADED = tuple(name for name, o in OUTPUTS.items() if o.unloaded)


def loaded(scene):
    """The scene's outputs that load the body (all but the unloaded ones)."""
    return [o for o in scene.outputs if not (OUTPUTS[o].unloaded or OUTPUTS[o].own_load)]


def paths(scene, overwrite=False):
    """{output: path or (paths)} for the scene's file outputs; refuses existing files unless ``overwrite``."""
    out = {}
    for name in scene.outputs:
        names = [scene.files.prefix + suffix for suffix in OUTPUTS[name].files]
        for path in names:
            writers.fresh(path, overwrite)
        if names:
            out[name] = names[0] if len(names) == 1 else tuple(names)
    return out
