"""Figure 3 of the paper and the springs as files for viewers.

The paper cube compressed 10 % in x, x-borders frozen, relaxed (MSMNewton) at E = 150 for
nu = 0.49, 0.25, 0 and -0.99.  Writes into OUT (default ./springs_out, must not exist):

  figure3.png                 total / direct / dispersive spring force of the slab |z - 5| < <L0>/2
  nu0_nodes.xyz               nodes with disp, disp_x.., hardy_xx.., von_mises (ase gui colours by them)
  nu0_springs.xyz             spring midpoints of the slab with total, direct, dispersive, strain, stiffness
  nu0.data + nu0.bonds        LAMMPS data file (bonds) + dump local of per-spring values (OVITO)
  nu0.vtp                     VTK PolyData: springs as lines with the values as cell data (ParaView)

Run: python examples/see_springs.py [OUT]   (about 20 s, most of it relaxing nu = 0.49)
"""
import os
import sys

from ase_msm import Material, hardy_stresses, random_network
from ase_msm import springexport as se
from ase_msm import springview as sv
from ase_msm.scenes import uniaxial_atoms
from ase_msm.solve import MSMNewton

out = sys.argv[1] if len(sys.argv) > 1 else "springs_out"
os.makedirs(out)  # refuses an existing folder: nothing is overwritten
network = random_network(seed=1)
rows, labels = [], []
for nu in (0.49, 0.25, 0.0, -0.99):
    material = Material.from_E_nu(150.0, nu)
    atoms = uniaxial_atoms(network, network.with_stiffness(material), material, -0.10)
    MSMNewton(atoms, logfile=None).run(fmax=1e-6)
    rows.append(atoms)
    labels.append(f"ν = {nu:g} (D = {material.D:.3f})")
sv.plot_force_parts(rows, os.path.join(out, "figure3.png"), labels=labels)

atoms = rows[2]  # nu = 0
atoms.get_stress()  # so that the node file carries the stress too
fields = sv.node_fields(atoms, network.positions, hardy_stresses(atoms))
sv.write_node_extxyz(os.path.join(out, "nu0_nodes.xyz"), atoms, fields)
values = sv.spring_values(atoms)
sv.write_spring_midpoints(os.path.join(out, "nu0_springs.xyz"), atoms, values, select_p=sv.slab_springs(atoms))
se.write_lammps_data(os.path.join(out, "nu0.data"), atoms)
se.write_lammps_bond_values(os.path.join(out, "nu0.bonds"), atoms, values)
se.write_vtp(os.path.join(out, "nu0.vtp"), atoms, values, node_fields=fields)
print("wrote", ", ".join(sorted(os.listdir(out))), "in", out)
