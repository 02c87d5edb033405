"""Hardy probes at every node of the paper cube: bond-matrix build, nnz, stress and strain times.

Run: python benchmarks/bench_hardy.py   (best of N; the machine's other load makes single runs noisy)
"""
import numpy as np
from common import argument_parser, best_ms, best_s, machine

from ase_msm import Material, MSMCalculator, random_network
from ase_msm.analysis.hardy import node_probes
from ase_msm.kernel.forces import spring_virials
from ase_msm.scenes import expand


def main():
    argument_parser(__doc__).parse_args()
    print(f"machine: {machine()}")
    network = random_network(seed=1)
    material = Material(K=100.0, nu=0.3)
    atoms = network.atoms
    atoms.calc = MSMCalculator(network.with_stiffness(material, "kL"), material=material)
    expand(atoms, 0.01)
    node_probes(network)  # compile the numba lens kernel outside the timing
    build, probes = best_s(lambda: node_probes(network))
    S_p, L_p = atoms.calc.spring_tensions(atoms)
    virial_p6 = spring_virials(atoms.positions, atoms.calc.arrays, S_p, L_p)
    product = best_ms(lambda: probes.bonds @ virial_p6)
    stress = best_ms(lambda: probes.stress(atoms))
    strain = best_ms(lambda: probes.strain(atoms.positions))
    print(f"{'probes':>7} {'springs':>8} {'radius':>7} {'nnz':>9} {'per probe':>9} {'build s':>8} "
          f"{'B@v ms':>7} {'stress ms':>9} {'strain ms':>9}")
    print(f"{len(probes):7d} {len(network.springs):8d} {probes.radius:7.3f} {probes.bonds.nnz:9d} "
          f"{probes.bonds.nnz / len(probes):9.1f} {build:8.3f} {product:7.2f} {stress:9.2f} {strain:9.2f}")
    print("B@v: the sparse product alone; stress: probes.stress(atoms), B @ [virial | d (x) d0] and the F fit "
          "for J (the calculator's tensions are cached); strain: probes.strain(positions)")
    print(f"mean sigma_xx over inner-node probes: {np.mean(probes.stress(atoms)[network.inner, 0]):.4f}")


if __name__ == "__main__":
    main()
