"""The files a scene writes: never over an existing file unasked, always atomically."""
import os
import tempfile

import numpy as np
from ase.calculators.singlepoint import SinglePointCalculator

from ..hardy import von_mises

SUFFIXES = {"trajectory": (".traj",), "hardy_nodes": ("_nodes.xyz",),
            "spring_forces": ("_springs.png", "_springs.xyz")}


def paths(scene, overwrite=False):
    """{output: path or (paths)} for the scene's file outputs; refuses existing files unless ``overwrite``."""
    out = {}
    for output, suffixes in SUFFIXES.items():
        if output in scene.outputs:
            names = [scene.files.prefix + suffix for suffix in suffixes]
            for name in names:
                if os.path.exists(name) and not overwrite:
                    raise FileExistsError(f"{name} exists; pass --overwrite (overwrite=True) or change files.prefix")
            out[output] = names[0] if len(names) == 1 else tuple(names)
    return out


def atomic(path, write):
    """Call write(temporary path) next to ``path``, then rename it into place."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".part-", suffix=os.path.splitext(path)[1])
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def frame(atoms, with_stress):
    """A copy of ``atoms`` carrying its energy, forces (and stress) in a SinglePointCalculator."""
    results = dict(energy=atoms.get_potential_energy(), forces=atoms.calc.get_forces(atoms).copy())
    if with_stress:
        results["stress"] = atoms.get_stress()
    copy = atoms.copy()
    copy.calc = SinglePointCalculator(copy, **results)
    return copy


def write_trajectory(path, *frames):
    """The distinct frames (a frame equal to the one before is dropped) to an ASE trajectory."""
    from ase.io import Trajectory

    kept = [f for i, f in enumerate(frames) if i == 0 or not np.array_equal(f.positions, frames[i - 1].positions)]

    def write(tmp):
        with Trajectory(tmp, "w") as traj:
            for f in kept:
                traj.write(f)

    atomic(path, write)
    return dict(file=path, frames=len(kept), properties=sorted(kept[0].calc.results))


def node_stress(probes, atoms, reference_n3, component, path=None):
    """Hardy stress at every node: summary metrics, and with ``path`` an extxyz of node fields."""
    stress_n6 = probes.stress(atoms)
    vm_n = von_mises(stress_n6)
    out = dict(mean=float(stress_n6[:, component].mean()), std=float(stress_n6[:, component].std()),
               mean_von_mises=float(vm_n.mean()), radius=probes.radius)
    if path is not None:
        from ase.io import write

        fields = atoms.copy()
        fields.calc = None
        fields.set_array(f"hardy_sigma_{component}", stress_n6[:, component])
        fields.set_array("von_mises", vm_n)
        fields.set_array("displacement", atoms.positions - reference_n3)
        atomic(path, lambda tmp: write(tmp, fields, format="extxyz"))
        out["file"] = path
    return out


def spring_forces(atoms, network, slab, paths_):
    """Figure 3: total / direct / dispersive force of every spring; a PNG of a slab and an extxyz."""
    from .. import springview

    parts = springview.spring_force_parts(atoms)
    png, xyz = paths_
    centre = 0.5 * network.box[2]
    atomic(png, lambda tmp: springview.plot_force_parts(atoms, tmp, slab=(centre - slab / 2, centre + slab / 2)))
    atomic(xyz, lambda tmp: springview.write_spring_midpoints(atoms, tmp))
    out = {f"max_abs_{k}": float(np.max(np.abs(v))) for k, v in parts.items()}
    out.update(png=png, xyz=xyz, springs=int(len(parts["total_p"])))
    return out
