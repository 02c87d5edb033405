"""Seeing the springs on the paper cube (10 % compressed in x, not relaxed, nu = 0): the time
and size of each picture and export, against one force evaluation measured in the same run.

Run: python benchmarks/bench_springview.py   (best of 3; writes into a temporary folder)
"""
import os
import tempfile

from common import argument_parser, best_ms, machine

from ase_msm import Material, random_network
from ase_msm import springexport as se
from ase_msm import springview as sv
from ase_msm.scenes import uniaxial_atoms


def main():
    argument_parser(__doc__).parse_args()
    print(f"machine: {machine()}; threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    network = random_network(seed=1)
    material = Material.from_E_nu(150.0, 0.0)
    atoms = uniaxial_atoms(network, network.with_stiffness(material), material, -0.10)
    fields = sv.node_fields(atoms, network.positions)
    slab_p = sv.slab_springs(atoms)
    print(f"{len(atoms)} nodes, {len(atoms.calc.springs)} springs, {int(slab_p.sum())} in the slab")
    with tempfile.TemporaryDirectory() as folder:
        def path(name):
            return os.path.join(folder, name)

        jobs = [
            ("forces (kernel, reference)", None, lambda: atoms.calc.calculate(atoms, ["forces"])),
            ("spring_force_parts", None, lambda: sv.spring_force_parts(atoms)),
            ("spring_values", None, lambda: sv.spring_values(atoms)),
            ("plot_force_parts (1 row)", "parts.png",
             lambda: sv.plot_force_parts(atoms, path("parts.png"), overwrite=True)),
            ("write_spring_midpoints (slab)", "slab.xyz",
             lambda: sv.write_spring_midpoints(path("slab.xyz"), atoms, sv.spring_values(atoms), select_p=slab_p,
                                               overwrite=True)),
            ("write_spring_midpoints (all)", "all.xyz",
             lambda: sv.write_spring_midpoints(path("all.xyz"), atoms, sv.spring_values(atoms), overwrite=True)),
            ("write_node_extxyz", "nodes.xyz",
             lambda: sv.write_node_extxyz(path("nodes.xyz"), atoms, fields, overwrite=True)),
            ("write_lammps_data", "net.data", lambda: se.write_lammps_data(path("net.data"), atoms, overwrite=True)),
            ("write_lammps_bond_values", "net.bonds",
             lambda: se.write_lammps_bond_values(path("net.bonds"), atoms, overwrite=True)),
            ("write_vtp", "net.vtp", lambda: se.write_vtp(path("net.vtp"), atoms, node_fields=fields, overwrite=True)),
        ]
        print(f"{'step':<32} {'ms':>8} {'x forces':>9} {'MB':>6}")
        reference = None
        for name, file, job in jobs:
            ms = best_ms(job, repeat=3, budget=0.0)
            reference = reference or ms
            size = f"{os.path.getsize(path(file)) / 1e6:6.2f}" if file else f"{'-':>6}"
            print(f"{name:<32} {ms:8.1f} {ms / reference:9.1f} {size}")


if __name__ == "__main__":
    main()
