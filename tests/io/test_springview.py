"""Per-spring force parts (Section 3), their pictures and the extxyz fields ase gui colours by."""
import os
import subprocess
import sys

import numpy as np
import pytest
from ase.io import read
from conftest import jiggle, strained

from ase_msm import Material, MSMCalculator, hardy_stresses
from ase_msm import springview as sv
from ase_msm.base.atomic import write_atomically, write_frames


def jiggled(network, nu, strain=0.01, noise=0.02):
    material = Material(K=100.0, nu=nu)
    atoms = strained(network, network.with_stiffness(material, "kL"), material, strain)
    atoms.positions = jiggle(atoms.positions, noise)
    return atoms


@pytest.mark.parametrize("nu", [0.4, 0.0, -0.9])
def test_parts_sum_to_the_kernels_tension(small_random, nu):
    atoms = jiggled(small_random, nu)
    parts = sv.spring_force_parts(atoms)
    S_p, _ = atoms.calc.spring_tensions(atoms)
    np.testing.assert_array_equal(parts["total_p"], S_p)
    assert np.abs(parts["dispersive_p"]).max() > 0.1 * np.abs(S_p).max()
    assert np.abs(parts["direct_p"] + parts["dispersive_p"] - S_p).max() <= 1e-13 * np.abs(S_p).max()


def test_no_dispersion_no_dispersive_part(small_random):
    atoms = jiggled(small_random, 0.25)
    assert atoms.calc.D == 0.0
    parts = sv.spring_force_parts(atoms)
    assert not parts["dispersive_p"].any()
    np.testing.assert_array_equal(parts["direct_p"], parts["total_p"])


@pytest.mark.parametrize("nu", [0.4, -0.5])
@pytest.mark.parametrize("strain", [-0.05, 0.05])
def test_signs_under_uniaxial_strain(lattice, nu, strain):
    """Scale x only: springs with an x component change length, springs in the y-z plane
    do not.  Compressed springs push (direct > 0); every node collects J of the sign of
    -strain * D and hands it to all its springs, the y-z ones included."""
    material = Material(K=100.0, nu=nu)
    atoms = lattice.atoms
    atoms.calc = MSMCalculator(lattice.with_stiffness(material), material=material)
    atoms.positions[:, 0] *= 1.0 + strain
    parts = sv.spring_force_parts(atoms)
    d_p3 = atoms.positions[atoms.calc.arrays.b_p] - atoms.positions[atoms.calc.arrays.a_p]
    along_x = np.abs(d_p3[:, 0]) > 1e-9
    assert along_x.any() and (~along_x).any()
    assert np.all(np.sign(parts["direct_p"][along_x]) == -np.sign(strain))
    assert np.abs(parts["direct_p"][~along_x]).max() < 1e-12
    assert np.all(np.sign(parts["dispersive_p"]) == -np.sign(strain) * np.sign(material.D))
    np.testing.assert_array_equal(parts["total_p"][~along_x], parts["dispersive_p"][~along_x])


def test_spring_values_strain_and_stiffness(small_random):
    atoms = jiggled(small_random, 0.3)
    values = sv.spring_values(atoms)
    springs = atoms.calc.springs
    np.testing.assert_array_equal(values["stiffness_p"], springs.stiffness_p)
    assert np.allclose(values["length_p"], springs.rest_length_p * (1.0 + values["strain_p"]), rtol=1e-14)
    assert set(sv.PARTS) <= set(values)


def test_force_parts_png_written_once(small_random, tmp_path):
    atoms = jiggled(small_random, 0.0, strain=-0.1)
    path = tmp_path / "parts.png"
    assert sv.plot_force_parts(atoms, path) == os.fspath(path)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(FileExistsError, match="overwrite=True"):
        sv.plot_force_parts(atoms, path)
    assert path.read_bytes() == data
    sv.plot_spring_slab(atoms, sv.spring_values(atoms)["strain_p"], tmp_path / "strain.png", axis=0,
                        slab=(1.0, 2.0), label="strain")
    sv.plot_force_parts([atoms, atoms], path, labels=["a", "b"], overwrite=True)
    assert path.read_bytes() != data
    assert sorted(p.name for p in tmp_path.iterdir()) == ["parts.png", "strain.png"]  # no temporaries


def test_plot_refuses_bad_input(small_random, tmp_path):
    atoms = jiggled(small_random, 0.3)
    with pytest.raises(ValueError, match="one value per spring"):
        sv.plot_spring_slab(atoms, np.ones(3), tmp_path / "a.png")
    with pytest.raises(ValueError, match="no spring"):
        sv.plot_force_parts(atoms, tmp_path / "a.png", slab=(50.0, 60.0))
    with pytest.raises(ValueError, match="axis=3"):
        sv.plot_force_parts(atoms, tmp_path / "a.png", axis=3)
    with pytest.raises(ValueError, match=r"\.png"):
        sv.plot_force_parts(atoms, tmp_path / "a.jpeg")
    atoms.calc = None
    with pytest.raises(ValueError, match="MSMCalculator"):
        sv.spring_force_parts(atoms)
    assert not list(tmp_path.iterdir())


def test_atomic_writer_leaves_nothing_on_failure(tmp_path):
    def fail(handle):
        handle.write("half")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        write_atomically(tmp_path / "x.txt", fail)
    assert not list(tmp_path.iterdir())
    path = write_atomically(tmp_path / "x.txt", lambda handle: handle.write("whole"))
    mask = os.umask(0o022)
    os.umask(mask)
    assert os.stat(path).st_mode & 0o777 == 0o666 & ~mask
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_atomically(tmp_path / "no" / "x.txt", print)


def gui_colours(atoms, key):
    pytest.importorskip("tkinter", reason="ase gui's colour code imports tkinter")
    from gui_colours import gui_colours as colours

    return colours(atoms, key)


def colourable(atoms):
    """Every per-atom array ase gui offers (as ColorWindow lists them) colours without error."""
    keys = [k for k in atoms.arrays if k not in ("numbers", "positions")]
    for key in keys:
        colours = gui_colours(atoms, key)
        assert len(colours) == len(atoms) and len(set(colours)) > 1, key
    return keys


def test_spring_midpoints_extxyz(small_random, tmp_path):
    atoms = jiggled(small_random, 0.4)
    values = sv.spring_values(atoms)
    path = tmp_path / "springs.xyz"
    sv.write_spring_midpoints(path, atoms, values)
    back = read(path)
    calc = atoms.calc
    assert len(back) == len(calc.springs)
    x = atoms.positions
    np.testing.assert_allclose(back.positions, 0.5 * (x[calc.arrays.a_p] + x[calc.arrays.b_p]), atol=1e-7)
    for name, value in values.items():
        np.testing.assert_allclose(back.get_array(name[:-2]), value, rtol=1e-7, atol=1e-7 * np.abs(value).max())
    np.testing.assert_array_equal(np.stack([back.get_array("node_a"), back.get_array("node_b")], 1),
                                  calc.springs.pairs_p2)
    assert {"total", "direct", "dispersive", "strain", "stiffness"} <= set(colourable(back))
    with pytest.raises(FileExistsError):
        sv.write_spring_midpoints(path, atoms, values)
    slab_p = sv.slab_springs(atoms, axis=1, slab=0.5)
    sv.write_spring_midpoints(tmp_path / "slab.xyz", atoms, values, select_p=slab_p)
    part = read(tmp_path / "slab.xyz")
    assert len(part) == slab_p.sum() < len(back)
    np.testing.assert_array_equal(part.get_array("node_a"), calc.arrays.a_p[slab_p])
    np.testing.assert_allclose(part.get_array("total"), values["total_p"][slab_p], rtol=0, atol=1e-8)  # ase: %.8f
    with pytest.raises(ValueError, match="no spring"):
        sv.write_spring_midpoints(tmp_path / "none.xyz", atoms, values, select_p=np.zeros(len(back), bool))


def test_node_extxyz_fields_colour_in_ase_gui(small_random, tmp_path):
    atoms = jiggled(small_random, 0.3)
    reference = small_random.positions
    stress_n6 = hardy_stresses(atoms)
    fields = sv.node_fields(atoms, reference, stress_n6)
    assert all(v.shape == (len(atoms),) for v in fields.values())
    np.testing.assert_allclose(fields["disp"] ** 2, sum(fields[f"disp_{c}"] ** 2 for c in "xyz"), rtol=1e-12)
    np.testing.assert_array_equal(fields["hardy_yz"], stress_n6[:, 3])
    stress = atoms.get_stress()
    path = tmp_path / "nodes.xyz"
    sv.write_node_extxyz(path, atoms, fields)
    back = read(path)
    assert back.calc.get_potential_energy() == pytest.approx(atoms.get_potential_energy(), rel=1e-8)
    np.testing.assert_allclose(back.get_forces(), atoms.get_forces(), atol=1e-7 * np.abs(atoms.get_forces()).max())
    raw = atoms.get_forces(apply_constraint=False)  # the file keeps the forces on fixed nodes too
    np.testing.assert_allclose(back.get_forces(apply_constraint=False), raw, atol=1e-7 * np.abs(raw).max())
    np.testing.assert_allclose(back.get_stress(), stress, rtol=1e-7)
    assert len(back.constraints) == 1  # FixAtoms of the non-inner nodes, as move_mask
    keys = colourable(back)
    assert {"disp", "disp_x", "hardy_xx", "hardy_xy", "von_mises"} <= set(keys)
    # the old N x 3 "displacement" array is what ase gui's colour code rejects
    back.set_array("displacement", atoms.positions - reference)
    with pytest.raises(TypeError):
        gui_colours(back, "displacement")


def test_node_fields_refuse_wrong_shapes(small_random):
    atoms = small_random.atoms
    with pytest.raises(ValueError, match="reference positions"):
        sv.node_fields(atoms, atoms.positions[:-1])
    with pytest.raises(ValueError, match="hardy_stress"):
        sv.node_fields(atoms, atoms.positions, np.zeros((len(atoms), 3)))
    with pytest.raises(ValueError, match="scalars"):
        sv.write_node_extxyz("never.xyz", atoms, {"u": atoms.positions})
    assert not os.path.exists("never.xyz")


@pytest.mark.parametrize("name", ["run.traj", "run.xyz"])
def test_result_frames_make_trajectories_with_results(small_random, tmp_path, name):
    """Each frame keeps its own state's energy, forces and stress: no stale or repeated results."""
    atoms = jiggled(small_random, 0.3)
    frames, expected = [], []
    for step in range(3):
        atoms.positions[:, 0] *= 1.01
        stress = atoms.get_stress()
        frames.append(sv.result_frame(atoms, {"disp_x": atoms.positions[:, 0] - small_random.positions[:, 0]}))
        expected.append((atoms.get_potential_energy(), atoms.get_forces().copy(), stress))
    path = write_frames(tmp_path / name, frames)
    back = read(path, ":")
    assert len(back) == 3
    energies = [frame.get_potential_energy() for frame in back]
    assert len(set(energies)) == 3
    for frame, (energy, forces, stress) in zip(back, expected):
        assert frame.get_potential_energy() == pytest.approx(energy, rel=1e-8)
        np.testing.assert_allclose(frame.get_forces(), forces, atol=1e-7 * np.abs(forces).max())
        np.testing.assert_allclose(frame.get_stress(), stress, rtol=1e-7)
    if name.endswith(".xyz"):
        assert "disp_x" in colourable(back[-1])
    with pytest.raises(FileExistsError):
        write_frames(path, frames)


def test_ase_gui_plots_energy_and_fmax_of_every_frame(small_random, tmp_path):
    """issue 10, item 4: `ase gui -t -g "i, e, fmax"` gave nan on the package's trajectories."""
    atoms = jiggled(small_random, 0.3)
    frames = []
    for step in range(2):
        atoms.positions[:, 1] *= 1.01
        frames.append(sv.result_frame(atoms))
    path = write_frames(tmp_path / "run.traj", frames)
    run = subprocess.run([sys.executable, "-m", "ase", "gui", "-t", "-g", "i, e, fmax", path],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    rows = np.array([line.split() for line in run.stdout.splitlines() if line.strip()], dtype=float)
    free = ~np.isin(np.arange(len(atoms)), atoms.constraints[0].index)
    for row, frame in zip(rows, frames, strict=True):
        assert row[1] == pytest.approx(frame.get_potential_energy(), rel=1e-8)
        assert row[2] == pytest.approx(np.linalg.norm(frame.get_forces()[free], axis=1).max(), rel=1e-8)


def test_write_frames_refuses_unknown_formats(small_random, tmp_path):
    with pytest.raises(ValueError, match="choose one of"):
        write_frames(tmp_path / "a.pdb", [small_random.atoms])
    with pytest.raises(ValueError, match="format="):
        write_frames(tmp_path / "a.xyz", [small_random.atoms], format="vasp")
    with pytest.raises(ValueError, match="no frames"):
        write_frames(tmp_path / "a.xyz", [])
    assert not list(tmp_path.iterdir())


def test_expansive_springs_are_drawn_red(lattice, tmp_path):
    """Compressed in x, the lattice's x springs push (direct > 0): the picture is red where
    they are; stretched, the same springs pull and turn blue."""
    from matplotlib.image import imread

    material = Material(K=100.0, nu=0.25)
    counts = {}
    for strain in (-0.05, 0.05):
        atoms = lattice.atoms
        atoms.calc = MSMCalculator(lattice.with_stiffness(material), material=material)
        atoms.positions[:, 0] *= 1.0 + strain
        path = sv.plot_spring_slab(atoms, sv.spring_force_parts(atoms)["direct_p"], tmp_path / f"{strain}.png")
        rgb = imread(path)[..., :3]
        red = np.count_nonzero(rgb[..., 0] > rgb[..., 2] + 0.3)
        blue = np.count_nonzero(rgb[..., 2] > rgb[..., 0] + 0.3)
        counts[strain] = red, blue
    assert counts[-0.05][0] > 5 * counts[-0.05][1]
    assert counts[0.05][1] > 5 * counts[0.05][0]
