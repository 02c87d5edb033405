"""Springs as bonds: LAMMPS data + dump local (read back by ase, LAMMPS and OVITO) and VTK PolyData."""
import ctypes
import os
import sys
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest
from ase.io import read
from conftest import jiggle, strained

from ase_msm import Material
from ase_msm import springexport as se
from ase_msm import springview as sv


@pytest.fixture
def atoms(small_random):
    material = Material(K=100.0, nu=0.1)
    atoms = strained(small_random, small_random.with_stiffness(material, "kL"), material, -0.02)
    atoms.positions = jiggle(atoms.positions, 0.02)
    return atoms


def pairs_of(atoms):
    return np.asarray(atoms.calc.springs.pairs_p2)


def test_lammps_data_read_by_ase(atoms, tmp_path):
    path = se.write_lammps_data(tmp_path / "net.data", atoms)
    back = read(path, format="lammps-data", atom_style="bond")
    np.testing.assert_allclose(back.positions, atoms.positions, rtol=0, atol=1e-15)  # ase parses to 1 ulp
    bonds = sorted((i, int(entry.split("(")[0])) for i, text in enumerate(back.arrays["bonds"]) if text != "_"
                   for entry in text.split(","))
    assert bonds == sorted(map(tuple, pairs_of(atoms).tolist()))
    with pytest.raises(FileExistsError):
        se.write_lammps_data(path, atoms)


def _lammps():
    try:
        ctypes.CDLL(os.path.join(sys.prefix, "lib", "libmpi.so.12"), mode=ctypes.RTLD_GLOBAL)
        import lammps

        return lammps.lammps(cmdargs=["-log", "none", "-screen", "none"])
    except Exception as error:  # the wheel is optional: no LAMMPS, no check
        pytest.skip(f"LAMMPS does not load here: {error}")


def test_lammps_reads_the_data_file(atoms, tmp_path):
    path = se.write_lammps_data(tmp_path / "net.data", atoms)
    lmp = _lammps()
    try:
        lmp.commands_list(["units metal", "atom_style bond", "boundary f f f", f"read_data {path}"])
        assert lmp.get_natoms() == len(atoms)
        assert lmp.extract_global("nbonds") == len(atoms.calc.springs)
    finally:
        lmp.close()


def test_dump_local_holds_the_values(atoms, tmp_path):
    values = sv.spring_values(atoms)
    path = se.write_lammps_bond_values(tmp_path / "net.bonds", atoms)
    with open(path) as handle:
        lines = handle.readlines()
    assert lines[2:4] == ["ITEM: NUMBER OF BONDS\n", f"{len(pairs_of(atoms))}\n"]
    names = lines[8].split()[2:]
    table = np.loadtxt(path, skiprows=9)
    np.testing.assert_array_equal(table[:, 2:4].astype(int) - 1, pairs_of(atoms))
    for name, value in values.items():
        np.testing.assert_array_equal(table[:, names.index(name[:-2])], value)
    with pytest.raises(ValueError, match="clash"):
        se.write_lammps_bond_values(tmp_path / "other.bonds", atoms, {"index": values["total_p"]})
    with pytest.raises(ValueError, match="scalars"):
        se.write_lammps_bond_values(tmp_path / "other.bonds", atoms, {"total": values["total_p"][:-1]})


def test_ovito_loads_bonds_and_values(atoms, tmp_path):
    ovito_io = pytest.importorskip("ovito.io")
    from ovito.modifiers import LoadTrajectoryModifier

    values = sv.spring_force_parts(atoms)
    data = se.write_lammps_data(tmp_path / "net.data", atoms)
    bonds = se.write_lammps_bond_values(tmp_path / "net.bonds", atoms, values)
    pipeline = ovito_io.import_file(data, atom_style="bond")
    assert pipeline.compute().particles.bonds.count == len(pairs_of(atoms))
    load = LoadTrajectoryModifier()
    load.source.load(bonds, columns=[None, "Bond Type", "Particle Identifiers.1", "Particle Identifiers.2",
                                     "total", "direct", "dispersive"])
    pipeline.modifiers.append(load)
    computed = pipeline.compute()
    assert computed.particles.count == len(atoms)
    bonds = computed.particles.bonds
    np.testing.assert_array_equal(np.asarray(bonds.topology), pairs_of(atoms))
    for name in ("total", "direct", "dispersive"):
        expected = values[name + "_p"]  # OVITO parses to 1 ulp
        np.testing.assert_allclose(np.asarray(bonds[name]), expected, rtol=0, atol=1e-15 * np.abs(expected).max())


def vtp_arrays(path):
    """{section/name: array} of an ASCII VTK XML file."""
    out = {}
    for section in ElementTree.parse(path).getroot().iter("Piece"):
        for group in section:
            for array in group:
                kind = int if array.get("type").startswith("Int") else float
                out[f"{group.tag}/{array.get('Name')}"] = np.array(array.text.split(), dtype=kind)
    return out


def test_vtp_round_trip(atoms, tmp_path, small_random):
    values = sv.spring_values(atoms)
    fields = sv.node_fields(atoms, small_random.positions)
    path = se.write_vtp(tmp_path / "net.vtp", atoms, node_fields=fields)
    arrays = vtp_arrays(path)
    np.testing.assert_array_equal(arrays["Points/Points"].reshape(-1, 3), atoms.positions)
    np.testing.assert_array_equal(arrays["Lines/connectivity"].reshape(-1, 2), pairs_of(atoms))
    np.testing.assert_array_equal(arrays["Lines/offsets"], 2 * np.arange(1, len(pairs_of(atoms)) + 1))
    for name, value in values.items():
        np.testing.assert_array_equal(arrays[f"CellData/{name[:-2]}"], value)
    for name, value in fields.items():
        np.testing.assert_array_equal(arrays[f"PointData/{name}"], value)
    with pytest.raises(FileExistsError):
        se.write_vtp(path, atoms)


def test_vtk_reader_opens_the_vtp(atoms, tmp_path):
    """VTK's own XML reader (the one ParaView uses) sees the points, lines and arrays."""
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    path = se.write_vtp(tmp_path / "net.vtp", atoms)
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(path)
    reader.Update()
    polydata = reader.GetOutput()
    assert polydata.GetNumberOfPoints() == len(atoms)
    assert polydata.GetNumberOfLines() == len(pairs_of(atoms))
    np.testing.assert_array_equal(vtk_to_numpy(polydata.GetCellData().GetArray("dispersive")),
                                  sv.spring_force_parts(atoms)["dispersive_p"])
