"""Figure 3 of the paper and the springs as files for viewers.

The paper cube compressed 10 % in x, x-borders frozen, relaxed (MSMNewton) at E = 150 for
nu = 0.49, 0.25, 0 and -0.99.  Writes into OUT (default ./springs_out, must not exist):

  figure3.png                 total / direct / dispersive spring force of the slab |z - 5| < <L0>/2
  nu0_nodes.xyz               nodes with disp, disp_x.., hardy_xx.., von_mises (ase gui colours by them)
  nu0_springs.xyz             spring midpoints of the slab with total, direct, dispersive, strain, stiffness
  nu0.data + nu0.bonds        LAMMPS data file (bonds) + dump local of per-spring values (OVITO)
  nu0.vtp                     VTK PolyData: springs as lines with the values as cell data (ParaView)

Run: python examples/see_springs.py [OUT] [--overwrite]   (about 20-35 s, most of it relaxing nu = 0.49)
"""
import argparse
import os

FILES = ("figure3.png", "nu0_nodes.xyz", "nu0_springs.xyz", "nu0.data", "nu0.bonds", "nu0.vtp")


def parse_args(argv=None) -> argparse.Namespace:
    """OUT must be a new folder, or (with --overwrite) an existing one whose files of the
    list above get replaced; anything else is an argparse error (exit 2) before any work."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("out", nargs="?", default="springs_out", help="folder for the files " + ", ".join(FILES))
    parser.add_argument("--overwrite", action="store_true", help="write into an existing OUT, replacing its files")
    args = parser.parse_args(argv)
    parent = os.path.dirname(os.path.abspath(args.out))
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        parser.error(f"{args.out} exists and is not a folder")
    if os.path.isdir(args.out) and not args.overwrite:
        parser.error(f"{args.out} exists; pass --overwrite to replace its files, or choose another folder")
    if not os.path.isdir(parent):
        parser.error(f"the folder {parent} (for {args.out}) does not exist")
    return args


args = parse_args()  # before the heavy imports: --help and bad arguments answer at once
from ase_msm import Material, hardy_stresses, random_network  # noqa: E402
from ase_msm import springexport as se  # noqa: E402
from ase_msm import springview as sv  # noqa: E402
from ase_msm.scenes import uniaxial_atoms  # noqa: E402
from ase_msm.static.newton import MSMNewton  # noqa: E402

out = args.out
os.makedirs(out, exist_ok=True)
replace = args.overwrite  # each file is replaced atomically, and only when it is written
network = random_network(seed=1)
rows, labels = [], []
for nu in (0.49, 0.25, 0.0, -0.99):
    material = Material.from_E_nu(150.0, nu)
    atoms = uniaxial_atoms(network, network.with_stiffness(material), material, -0.10)
    MSMNewton(atoms, logfile=None).run(fmax=1e-6)
    rows.append(atoms)
    labels.append(f"ν = {nu:g} (D = {material.D:.3f})")
sv.plot_force_parts(rows, os.path.join(out, "figure3.png"), labels=labels, overwrite=replace)

atoms = rows[2]  # nu = 0
atoms.get_stress()  # so that the node file carries the stress too
fields = sv.node_fields(atoms, network.positions, hardy_stresses(atoms))
sv.write_node_extxyz(os.path.join(out, "nu0_nodes.xyz"), atoms, fields, overwrite=replace)
values = sv.spring_values(atoms)
sv.write_spring_midpoints(os.path.join(out, "nu0_springs.xyz"), atoms, values, select_p=sv.slab_springs(atoms),
                          overwrite=replace)
se.write_lammps_data(os.path.join(out, "nu0.data"), atoms, overwrite=replace)
se.write_lammps_bond_values(os.path.join(out, "nu0.bonds"), atoms, values, overwrite=replace)
se.write_vtp(os.path.join(out, "nu0.vtp"), atoms, values, node_fields=fields, overwrite=replace)
print("wrote", ", ".join(FILES), "in", out)
