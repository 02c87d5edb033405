"""Force-kernel speed: ms per evaluation and ns per spring, compiled vs numpy reference.

Run: python benchmarks/bench_kernel.py   (prints a table; the ratio is measured in the same run)
"""
from common import argument_parser, best_ms, machine

from ase_msm import Material, random_network
from ase_msm.kernel.forces import SpringArrays, compiled_kernel, reference_kernel


def main():
    argument_parser(__doc__).parse_args()
    print(f"machine: {machine()}")
    print(f"{'box':>5} {'springs':>8} {'D':>6} {'numba ms':>9} {'ns/spring':>9} {'numpy ms':>9} {'speed-up':>8}")
    material = Material(K=100.0, nu=0.3)
    for side in (10.0, 21.5):
        network = random_network(box=(side,) * 3, seed=1)
        springs = network.with_stiffness(material, "k")
        x = network.positions * 1.01
        for D in (0.0, material.D):
            arrays = SpringArrays(springs, D)
            fast = best_ms(lambda: compiled_kernel(x, arrays))
            slow = best_ms(lambda: reference_kernel(x, arrays), repeat=3)
            print(f"{side:5.1f} {len(springs):8d} {D:6.3f} {fast:9.3f} {1e6 * fast / len(springs):9.2f} "
                  f"{slow:9.2f} {slow / fast:8.1f}")


if __name__ == "__main__":
    main()
