"""Start-up: first-call times in a fresh process, with a cold and with a warm numba cache.

Each row is a new Python process; "cold" points NUMBA_CACHE_DIR at an empty folder (every
compiled function is compiled), "warm" reuses it (loaded from the cache).  The child
times `import ase_msm`, the first random_network (paper cube), the first and second
`atoms.get_forces()` and `get_stress()`, a first MSMNewton relaxation, and counts the
compiled signatures of each force kernel (one each: read-only spring tables and
writable positions share it).

Run: python benchmarks/bench_startup.py [--repeat 3]
"""
import json
import os
import subprocess
import sys
import tempfile
import time

from common import argument_parser, machine

CHILD = r"""
import json, time
t = time.perf_counter()
import ase_msm
from ase_msm import Material, MSMCalculator, random_network
from ase_msm.kernel import compiled as kernel
from ase_msm.scenes import expand
from ase_msm.static.newton import MSMNewton
out = {"import": time.perf_counter() - t}
t = time.perf_counter()
net = random_network(seed=1)
out["random_network"] = time.perf_counter() - t
material = Material(K=100.0, nu=0.3)
atoms = net.atoms
atoms.calc = MSMCalculator(net.with_stiffness(material, "k"), material=material)
expand(atoms, 0.01)
for name in ("get_forces 1", "get_forces 2"):
    atoms.positions[0, 0] += 1e-9
    t = time.perf_counter()
    atoms.get_forces()
    out[name] = time.perf_counter() - t
t = time.perf_counter()
atoms.get_stresses()
out["get_stresses 1"] = time.perf_counter() - t
t = time.perf_counter()
MSMNewton(atoms, logfile=None).run(fmax=1e-6)
out["MSMNewton 1"] = time.perf_counter() - t
out["signatures"] = sorted({len(kernel.two_pass(d, n).signatures) for d in (0, 1) for n in (0, 1)})
print(json.dumps(out))
"""


def child(cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, OPENBLAS_NUM_THREADS="1")
    t = time.perf_counter()
    text = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True,
                          cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__)))).stdout
    result = json.loads(text.strip().splitlines()[-1])
    result["process"] = time.perf_counter() - t
    return result


def main():
    parser = argument_parser(__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print(f"machine: {machine()}; OPENBLAS_NUM_THREADS=1; best of {args.repeat} fresh processes each")
    runs = {"cold": [], "warm": []}
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as cache_dir:
            runs["cold"].append(child(cache_dir))
            runs["warm"].append(child(cache_dir))
    keys = [key for key in runs["cold"][0] if key != "signatures"]
    print(f"{'seconds':>16} " + " ".join(f"{key:>14}" for key in keys) + "  kernel signatures")
    for name, results in runs.items():
        best = {key: min(r[key] for r in results) for key in keys}
        print(f"{name + ' cache':>16} " + " ".join(f"{best[key]:14.3f}" for key in keys)
              + f"  {results[0]['signatures']}")


if __name__ == "__main__":
    main()
