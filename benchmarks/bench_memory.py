"""Peak memory of scenes: measured (peak RSS of a fresh process) against plan.peak_memory.

Each case runs in its own process (``resource.getrusage`` peak RSS) so the peaks do not
mix; the warm numba cache is assumed (run any scene once before).  Prints one line per
case: springs, measured peak, estimate, their ratio, and the plan's seconds against the run's
CPU seconds (the effects' sum).  ``python benchmarks/bench_memory.py [--quick]``.
"""
import json
import subprocess
import sys

from common import argument_parser

CASE = r"""
import json, resource, sys
from ase_msm.scenes.spec import load_scene
from ase_msm.scenes.run import run_scene
from ase_msm.scenes import plan
raw, scene = load_scene(sys.argv[1], sys.argv[2:])
scene.files.prefix = "/tmp/bench_memory_" + scene.name
memory, seconds = plan.peak_memory(scene), sum(t for _, t in plan.estimate(scene))
report = run_scene(scene, overwrite=True)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps(dict(springs=report["network"]["springs"], peak=peak, estimate=memory, seconds_plan=seconds,
                      cpu=sum(v for k, v in report["cpu_times"].items()))))
"""

CASES = [("examples/scenes/cube.toml", []),
         ("examples/scenes/cube.toml", ["network.box=[16, 16, 16]"]),
         ("examples/scenes/cube.toml", ["solver.name='fire'", "solver.fmax=1e-5"]),
         ("examples/scenes/cube.toml", ["outputs=['hardy_nodes', 'trajectory']"]),
         ("examples/scenes/cube.toml", ["outputs=['hardy_nodes', 'trajectory']", "network.box=[14, 14, 14]"]),
         ("examples/scenes/block.toml", []),
         ("examples/scenes/block.toml", ["stiffness.variant='ikL-tune'"]),
         ("examples/scenes/figure3.toml", ["sweep={}", "material.nu=0.25"]),
         ("examples/scenes/cube.toml", ["outputs=['elastic']", "network.pbc=true", "network.box=[8, 8, 8]"]),
         ("examples/scenes/cube.toml", ["outputs=['spring_lammps', 'spring_vtk']"]),
         ("examples/scenes/variants.toml", ["sweep={}", "stiffness.variant='ikL-tune'"]),
         ("examples/scenes/cube.toml", ["network.box=[4, 4, 4]"])]


def main(quick=False):
    for path, sets in CASES[:4] if quick else CASES:
        out = subprocess.run([sys.executable, "-c", CASE, path, *sets], capture_output=True, text=True)
        if out.returncode:
            print(path, sets, "failed:", out.stderr.strip().splitlines()[-1])
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{path.split('/')[-1]:<13} {' '.join(sets)[:60]:<60} {r['springs']:>8} springs  peak "
              f"{r['peak'] / 1e6:7.0f} MB  estimate {r['estimate'] / 1e6:7.0f} MB  ratio "
              f"{r['estimate'] / r['peak']:5.2f}  time: plan {r['seconds_plan']:.2f} s, CPU {r['cpu']:.2f} s")


if __name__ == "__main__":
    parser = argument_parser(__doc__)
    parser.add_argument("--quick", action="store_true", help="the first four cases only")
    main(parser.parse_args().quick)
