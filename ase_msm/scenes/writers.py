"""The files a scene writes: never over an existing file unasked, always atomically
(``ase_msm.base.atomic``); the viewers' fields and plots come from ``ase_msm.io.springview``."""
import numpy as np

from ..base.atomic import check_fresh, write_frames
from ..io import springexport, springview


def fresh(name, overwrite=False):
    """``name``, or FileExistsError in the scene's words if it exists and ``overwrite`` is not set."""
    try:
        return check_fresh(name, overwrite)
    except FileExistsError:
        raise FileExistsError(f"{name} exists; pass --overwrite (overwrite=True) or change files.prefix") from None


def write_trajectory(path, *frames, overwrite=False):
    """The distinct frames (``springview.result_frame``; a frame equal to the one before is
    dropped) to an ASE trajectory, atomically."""
    kept = [f for i, f in enumerate(frames) if i == 0 or not np.array_equal(f.positions, frames[i - 1].positions)]
    write_frames(path, kept, "traj", overwrite)
    return dict(file=path, frames=len(kept), properties=sorted(kept[0].calc.results))


def node_stress(probes, atoms, reference_n3, component, path=None, overwrite=False):
    """Hardy stress at every node: summary metrics, and with ``path`` an extxyz of the
    scalar node fields (displacement, Hardy components, von Mises) for ase gui."""
    stress_n6 = probes.stress(atoms)
    fields = springview.node_fields(atoms, reference_n3, stress_n6)
    out = dict(mean=float(stress_n6[:, component].mean()), std=float(stress_n6[:, component].std()),
               mean_von_mises=float(fields["von_mises"].mean()), radius=probes.radius)
    if path is not None:
        out["file"] = springview.write_node_extxyz(path, atoms, fields, overwrite=overwrite)
    return out


def slab_label(atoms, slab, what=""):
    """A Figure 3 row's title: what varies, D, and the slab drawn."""
    return f"{what + ', ' if what else ''}D = {atoms.calc.D:.3g}, {slab:g} Å slab normal to z"


def spring_forces(atoms, slab, paths_, overwrite=False, what=""):
    """Figure 3: total / direct / dispersive force of every spring; a PNG of the slab through
    the middle (z, ``slab`` thick) and an extxyz of the midpoints of the same slab's springs
    with the three values (the whole network's midpoints are an opaque block in ase gui)."""
    parts = springview.spring_force_parts(atoms)
    png, xyz = paths_
    select_p = springview.slab_springs(atoms, 2, slab)
    springview.plot_force_parts(atoms, png, slab=slab, labels=[slab_label(atoms, slab, what)], overwrite=overwrite)
    springview.write_spring_midpoints(xyz, atoms, parts, select_p=select_p, overwrite=overwrite)
    out = {f"max_abs_{k[:-2]}": float(np.max(np.abs(v))) for k, v in parts.items()}
    out.update(png=png, xyz=xyz, springs=int(len(parts["total_p"])), springs_written=int(np.count_nonzero(select_p)),
               slab=float(slab))
    return out


def spring_lammps(atoms, paths_, overwrite=False):
    """The springs as bonds for OVITO: a LAMMPS data file and a dump local of the per-spring
    values (``springview.spring_values``), ``ase_msm.io.springexport``."""
    data, dump = paths_
    springexport.write_lammps_data(data, atoms, overwrite=overwrite)
    springexport.write_lammps_bond_values(dump, atoms, overwrite=overwrite)
    return dict(data=data, dump=dump, bonds=len(atoms.calc.springs))


def spring_vtk(atoms, reference_n3, path, overwrite=False):
    """The springs as VTK PolyData lines for ParaView, per-spring values as cell data and the
    node displacements (from ``reference_n3``) as point data."""
    springexport.write_vtp(path, atoms, node_fields=springview.node_fields(atoms, reference_n3), overwrite=overwrite)
    return dict(file=path, lines=len(atoms.calc.springs), points=len(atoms))
