"""The files a scene writes: never over an existing file unasked, always atomically
(``ase_msm.base.atomic``); the viewers' fields and plots come from ``ase_msm.io.springview``."""
import numpy as np

from ..base.atomic import check_fresh, write_frames
from ..io import springview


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


def spring_forces(atoms, slab, paths_, overwrite=False):
    """Figure 3: total / direct / dispersive force of every spring; a PNG of the slab through
    the middle (z, ``slab`` thick) and an extxyz of the spring midpoints with the three values."""
    parts = springview.spring_force_parts(atoms)
    png, xyz = paths_
    springview.plot_force_parts(atoms, png, slab=slab, overwrite=overwrite)
    springview.write_spring_midpoints(xyz, atoms, parts, overwrite=overwrite)
    out = {f"max_abs_{k[:-2]}": float(np.max(np.abs(v))) for k, v in parts.items()}
    out.update(png=png, xyz=xyz, springs=int(len(parts["total_p"])))
    return out
