"""Force-kernel speed: ms per evaluation and ns per spring, compiled vs numpy reference.

Run: python benchmarks/bench_kernel.py   (prints a table; the ratio is measured in the same run)
"""
import os
import platform
import time

from ase_msm import Material, random_network
from ase_msm.kernel.forces import SpringArrays, compiled_kernel, reference_kernel


def best_ms(function, repeat=7, budget=0.3):
    function()
    number = max(1, int(budget / max(_time(function), 1e-6)))
    return 1e3 * min(_time(function, number) for _ in range(repeat))


def _time(function, number=1):
    t = time.perf_counter()
    for _ in range(number):
        function()
    return (time.perf_counter() - t) / number


def machine():
    """CPU model and core count, for the record."""
    try:
        with open("/proc/cpuinfo") as handle:
            model = next(line.split(":", 1)[1].strip() for line in handle if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.machine()
    return f"{model}, {os.cpu_count()} cores, python {platform.python_version()}"


def main():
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
