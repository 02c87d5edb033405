"""The springs as bonds for standard viewers: LAMMPS data + dump local (OVITO), VTK (ParaView).

Every spring becomes a bond (a line between its two nodes) carrying per-spring values,
by default those of ``springview.spring_values``: total, direct and dispersive force
(eV/Å; positive expansive, negative compressive), strain L/L0 - 1, stiffness (eV/Å²) and
length (Å).  Nodes are numbered from 1 in the files, in the network's order.

- ``write_lammps_data``: LAMMPS data file, atom_style bond, one atom and one bond type.
  LAMMPS, OVITO and ``ase.io.read(..., format="lammps-data")`` read it.
- ``write_lammps_bond_values``: the per-spring values as a LAMMPS "dump local" file
  (ITEM: NUMBER OF BONDS), which OVITO's Load trajectory modifier maps onto bond
  properties (see docs/viewing.md for the column mapping).
- ``write_vtp``: VTK XML PolyData (ASCII): nodes as points, springs as lines, the
  values as cell data and optional per-node fields as point data; ParaView opens it.
"""
from collections.abc import Mapping

import numpy as np
from ase import Atoms

from ..base.atomic import PathLike, write_atomically
from ..base.checks import finite_points
from ..kernel.calculator import msm_calculator
from .springview import scalar_arrays, spring_values

BOND_COLUMNS = ("index", "btype", "batom1", "batom2")


def _nodes_and_values(atoms, values):
    calc = msm_calculator(atoms, "spring forces need")
    x = finite_points(atoms.positions)
    values = spring_values(atoms) if values is None else values
    return calc, x, scalar_arrays(values, len(calc.springs))


def _bounds(atoms, x):
    """Box bounds (3, 2) holding the cell (when orthorhombic) and every node."""
    lo, hi = x.min(axis=0), x.max(axis=0)
    if atoms.cell.orthorhombic and atoms.cell.rank == 3:
        lo, hi = np.minimum(lo, 0.0), np.maximum(hi, atoms.cell.lengths())
    pad = 1e-6 * max(float(np.max(hi - lo)), 1.0)
    return np.stack([lo - pad, hi + pad], axis=1)


def write_lammps_data(path: PathLike, atoms: Atoms, overwrite: bool = False) -> str:
    """LAMMPS data file (atom_style bond) of the nodes of ``atoms`` and its calculator's springs."""
    calc = msm_calculator(atoms, "spring forces need")
    x = finite_points(atoms.positions)
    pairs = np.asarray(calc.springs.pairs_p2) + 1
    bounds = _bounds(atoms, x)
    masses = atoms.get_masses()
    if not np.allclose(masses, masses[0]):
        raise ValueError("write_lammps_data writes one atom type: the nodes must share one mass")

    def write(handle):
        handle.write(f"LAMMPS data file: ase_msm springs, D = {calc.D:.6g} (atom_style bond)\n\n")
        handle.write(f"{len(x)} atoms\n{len(pairs)} bonds\n1 atom types\n1 bond types\n\n")
        for c, name in enumerate("xyz"):
            handle.write(f"{bounds[c, 0]:.10g} {bounds[c, 1]:.10g} {name}lo {name}hi\n")
        handle.write(f"\nMasses\n\n1 {masses[0]:.10g}\n\nAtoms # bond\n\n")
        ids = np.arange(1, len(x) + 1)
        np.savetxt(handle, np.column_stack([ids, np.ones_like(ids), np.ones_like(ids), x]),
                   fmt=["%d", "%d", "%d", "%.17g", "%.17g", "%.17g"])
        handle.write("\nBonds\n\n")
        np.savetxt(handle, np.column_stack([np.arange(1, len(pairs) + 1), np.ones(len(pairs), int), pairs]), fmt="%d")

    return write_atomically(path, write, overwrite=overwrite)


def write_lammps_bond_values(path: PathLike, atoms: Atoms, values: Mapping[str, np.ndarray] | None = None,
                             overwrite: bool = False, timestep: int = 0) -> str:
    """The per-spring ``values`` (default ``spring_values``) as a LAMMPS dump local file.

    Columns: index btype batom1 batom2 and one per value, named as in ``values`` without
    the "_p" suffix; atoms numbered as in ``write_lammps_data``.
    """
    calc, x, columns = _nodes_and_values(atoms, values)
    pairs = np.asarray(calc.springs.pairs_p2) + 1
    bounds = _bounds(atoms, x)
    names = BOND_COLUMNS + tuple(columns)
    clash = set(BOND_COLUMNS) & set(columns)
    if clash:
        raise ValueError(f"value names {sorted(clash)} clash with the bond columns {BOND_COLUMNS}")

    def write(handle):
        handle.write(f"ITEM: TIMESTEP\n{int(timestep)}\nITEM: NUMBER OF BONDS\n{len(pairs)}\n")
        handle.write("ITEM: BOX BOUNDS ff ff ff\n")
        np.savetxt(handle, bounds, fmt="%.17g")
        handle.write("ITEM: BONDS " + " ".join(names) + "\n")
        table = np.column_stack([np.arange(1, len(pairs) + 1), np.ones(len(pairs)), pairs,
                                 *columns.values()])
        np.savetxt(handle, table, fmt=["%d"] * 4 + ["%.17g"] * len(columns))

    return write_atomically(path, write, overwrite=overwrite)


def _data_array(name, values, components=1):
    values = np.asarray(values)
    kind = "Int64" if np.issubdtype(values.dtype, np.integer) else "Float64"
    fmt = "%d" if kind == "Int64" else "%.17g"
    text = " ".join(fmt % v for v in values.ravel())
    extra = f' NumberOfComponents="{components}"' if components != 1 else ""
    return f'<DataArray type="{kind}" Name="{name}"{extra} format="ascii">\n{text}\n</DataArray>\n'


def write_vtp(path: PathLike, atoms: Atoms, values: Mapping[str, np.ndarray] | None = None,
              node_fields: Mapping[str, np.ndarray] | None = None, overwrite: bool = False) -> str:
    """VTK XML PolyData: nodes as points, springs as lines with ``values`` as cell data.

    ``values`` default ``spring_values(atoms)``; ``node_fields`` (e.g.
    ``springview.node_fields``) become point data.  ASCII, no VTK library needed.
    """
    calc, x, columns = _nodes_and_values(atoms, values)
    points = scalar_arrays(node_fields or {}, len(x))
    pairs = np.asarray(calc.springs.pairs_p2, dtype=np.int64)

    def write(handle):
        handle.write('<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian">\n')
        handle.write(f'<PolyData>\n<Piece NumberOfPoints="{len(x)}" NumberOfLines="{len(pairs)}">\n')
        handle.write('<Points>\n' + _data_array("Points", x, 3) + '</Points>\n')
        handle.write('<Lines>\n' + _data_array("connectivity", pairs)
                     + _data_array("offsets", 2 * np.arange(1, len(pairs) + 1)) + '</Lines>\n')
        handle.write('<CellData>\n' + "".join(_data_array(k, v) for k, v in columns.items()) + '</CellData>\n')
        handle.write('<PointData>\n' + "".join(_data_array(k, v) for k, v in points.items()) + '</PointData>\n')
        handle.write('</Piece>\n</PolyData>\n</VTKFile>\n')

    return write_atomically(path, write, overwrite=overwrite)
