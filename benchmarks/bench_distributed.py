"""What the Dask executor costs and gives (ase_msm.scenes.executor; docs/distributed.md).

  python benchmarks/bench_distributed.py overhead   # per-task overhead (ms) against the serial loop
  python benchmarks/bench_distributed.py compiles   # numba entry points made once per worker, not per task
  python benchmarks/bench_distributed.py pareto     # the Pareto grid serial against --workers 2 (--quick: QUICK)
  python benchmarks/bench_distributed.py pareto-warm # the same, the cluster started and warmed first
  python benchmarks/bench_distributed.py pareto-workers --samples S.jsonl  # on 2 workers only: wall against the scenes' CPU
  python benchmarks/bench_distributed.py rate       # 10,000 tiny tasks: the scheduler's rate
  python benchmarks/bench_distributed.py all

Every figure is printed with the load average (1, 5, 15 min) before and after and the thread
settings (one numba / BLAS / OpenMP thread per worker).  Timings are wall seconds of this
client; the machine may be shared, so compare figures of the same run.
"""
import argparse
import os
import subprocess
import sys
import time

from ase_msm.scenes import scene_from_dict
from ase_msm.scenes.cluster import DaskExecutor
from ase_msm.scenes.executor import Serial, points_of


def load():
    return "load average " + " ".join(f"{v:.2f}" for v in os.getloadavg())


def tiny_points(n, box=3.0):
    """n scenes that share nothing (a seed each): a 3^3 cube, bulk stress (~190 nodes)."""
    return points_of([({"seed": s}, scene_from_dict(dict(name=f"tiny s{s}", outputs=["bulk_stress"],
                                                          network=dict(box=[box] * 3, seed=s))))
                      for s in range(1, n + 1)])


def overhead(n=60, repeats=3):
    """Per-task overhead: the same n single-point groups in this process and on one Dask worker
    (the cluster warmed up first); (wall difference) / n, best of ``repeats`` interleaved."""
    points = tiny_points(n)
    groups = [[p] for p in points]
    with DaskExecutor(workers=1) as dask:
        dask.run(groups[:4], lambda p, r: None)  # the worker imports ase_msm, loads numba's cache
        Serial().run(groups[:4], lambda p, r: None)
        serial, remote = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            Serial().run(groups, lambda p, r: None)
            serial.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            dask.run(groups, lambda p, r: None)
            remote.append(time.perf_counter() - t0)
    s, d = min(serial), min(remote)
    print(f"overhead: {n} tiny scenes (3^3 cube, ~190 nodes, bulk stress): serial {s / n * 1e3:.1f} ms/point, "
          f"1 Dask worker {d / n * 1e3:.1f} ms/point: {(d - s) / n * 1e3:.1f} ms per task "
          f"(best of {repeats}; {load()})")


def _kernel_counts(_):
    """(pid, entry points made in this process, numba's cache loads and compiles over them)."""
    import gc

    import numba.core.registry

    from ase_msm.kernel import compiled

    made = compiled.two_pass.cache_info().misses
    dispatchers = [o for o in gc.get_objects() if type(o) is numba.core.registry.CPUDispatcher
                   and o.py_func.__module__.startswith("ase_msm")]
    hits = sum(sum(d.stats.cache_hits.values()) for d in dispatchers)
    misses = sum(sum(d.stats.cache_misses.values()) for d in dispatchers)
    return os.getpid(), made, hits, misses


def compiles(n=40):
    """n tiny scenes on two workers; each worker then reports how many kernel entry points it
    made (``compiled.two_pass``'s functools cache) and numba's loads / compiles: once per
    worker and signature, whatever n."""
    points = tiny_points(n)
    with DaskExecutor(workers=2) as dask:
        for count in (n // 4, n):
            dask.run([[p] for p in points[:count]], lambda p, r: None)
            counts = dask.client.run(_kernel_counts, None)
            print(f"compiles after {count} tasks on 2 workers: " + "; ".join(
                f"pid {pid}: {made} kernel entry point(s) made, numba {hits} cache load(s), {misses} compile(s)"
                for pid, made, hits, misses in counts.values()))


def pareto(quick, samples=None):
    """``ase-msm pareto`` serial and with --workers 2, one after the other, wall seconds; with
    ``samples`` (a path prefix) each run keeps its samples file, and the two are compared
    sample by sample (the same numbers, the times aside)."""
    times, files = {}, {}
    for label, extra in (("serial", []), ("--workers 2", ["--workers", "2"])):
        if samples:
            files[label] = f"{samples}{'-workers2' if extra else '-serial'}.jsonl"
            extra = [*extra, "--samples", files[label]]
        before = load()
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "ase_msm", "pareto", "--quiet", *(["--quick"] if quick else []),
                        *extra], check=True, stdout=subprocess.DEVNULL)
        times[label] = time.perf_counter() - t0
        print(f"pareto{' --quick' if quick else ''} {label}: {times[label]:.1f} s wall ({before} -> {load()})")
    print(f"pareto speed-up with 2 workers: {times['serial'] / times['--workers 2']:.2f}x")
    if samples:
        same = _same_samples(*files.values())
        print(f"samples {' and '.join(files.values())}: {same}")


def _same_samples(a, b):
    """Whether two samples files hold the same measures for the same points (times aside)."""
    import json

    def measures(path):
        out = {}
        for line in open(path):
            sample = json.loads(line)
            out[json.dumps([sample["kind"], sample["seed"], sample["knobs"]])] = sample["values"]
        return out

    x, y = measures(a), measures(b)
    differ = [k for k in x if x[k] != y.get(k)]
    return (f"{len(x)} points, the same measures to every digit" if x.keys() == y.keys() and not differ
            else f"DIFFER: {len(differ)} of {len(x)} points, {len(x.keys() ^ y.keys())} missing on one side")


def pareto_warm(quick, repeats=1):
    """The grid's run alone, the cluster started and its workers warmed (the grid run on it once
    first: ase_msm imported, numba's cached functions loaded in each worker): ``pareto_rows`` in
    this process against on 2 workers, interleaved; wall seconds, and the scenes' CPU seconds
    summed over their reports."""
    from ase_msm.scenes.pareto import pareto_rows

    def timed(executor):
        cpu = []
        t0 = time.perf_counter()
        pareto_rows(quick=quick, executor=executor,
                    on_done=lambda p, r: cpu.append(sum(v for k, v in r.get("cpu_times", {}).items())))
        return time.perf_counter() - t0, sum(cpu)

    with DaskExecutor(workers=2) as dask:
        timed(dask)
        timed(Serial())
        for _ in range(repeats):
            before = load()
            serial, serial_cpu = timed(Serial())
            remote, remote_cpu = timed(dask)
            print(f"pareto{' --quick' if quick else ''} warm: serial {serial:.1f} s wall ({serial_cpu:.1f} CPU s in "
                  f"the scenes), 2 workers {remote:.1f} s wall ({remote_cpu:.1f} CPU s): {serial / remote:.2f}x "
                  f"({before} -> {load()})")


def pareto_workers(quick, samples=None):
    """The grid on 2 workers only (the cluster's start included): wall seconds against the
    CPU seconds its scenes computed (not those a cache supplied), which is what running the
    same scenes one after another costs; the samples file for docs/pareto.md."""
    import json

    from ase_msm.scenes.pareto import pareto_rows

    cpu, out = [], open(samples, "w") if samples else None
    before, t0 = load(), time.perf_counter()

    def arrived(point, report):
        cpu.append(sum(v for k, v in report.get("cpu_times", {}).items() if k != "total"))
        if out is not None and "sample" in report:
            out.write(json.dumps(report["sample"]) + "\n")
            out.flush()

    with DaskExecutor(workers=2) as dask:
        pareto_rows(quick=quick, executor=dask, on_done=arrived)
    wall = time.perf_counter() - t0
    print(f"pareto{' --quick' if quick else ''} on 2 workers: {len(cpu)} scene runs, {wall:.1f} s wall, the scenes "
          f"{sum(cpu):.1f} CPU s: {sum(cpu) / wall:.2f}x the serial time of the same scenes ({before} -> {load()})")


def _noop(i):
    return i


def rate(n=10_000):
    """n tiny tasks (return the argument) submitted at once to two workers: tasks per second
    from the first submit to the last result, and per CPU second of the client's process
    (which holds the LocalCluster's scheduler): the rate a core of its own would give."""
    import distributed

    with DaskExecutor(workers=2) as dask:
        dask.client.gather(dask.client.map(_noop, range(100), pure=False))  # warm up
        t0, c0 = time.perf_counter(), time.process_time()
        futures = dask.client.map(_noop, range(n), pure=False)
        for _ in distributed.as_completed(futures, loop=dask.client.loop):
            pass
        seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"rate: {n} tiny tasks on 2 workers in {seconds:.1f} s wall: {n / seconds:.0f} tasks/s; the client and "
          f"scheduler (one process) used {cpu:.1f} CPU s: {n / cpu:.0f} tasks per CPU second ({load()})")
    return n / seconds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("what", choices=["overhead", "compiles", "pareto", "pareto-warm", "pareto-workers", "rate",
                                             "all"])
    parser.add_argument("--quick", action="store_true", help="pareto: the QUICK grid (24 runs) instead of FULL (864)")
    parser.add_argument("--samples", metavar="PREFIX",
                        help="pareto: keep each run's samples file (PREFIX-serial.jsonl, PREFIX-workers2.jsonl) and "
                             "compare them; pareto-workers: the samples file to write")
    args = parser.parse_args(argv)
    print(f"{os.cpu_count()} cores; {load()}; OMP {os.environ.get('OMP_NUM_THREADS')}, OPENBLAS "
          f"{os.environ.get('OPENBLAS_NUM_THREADS')} in this process; workers: 1 thread, numba/BLAS/OMP pinned to 1")
    if args.what in ("overhead", "all"):
        overhead()
    if args.what in ("compiles", "all"):
        compiles()
    if args.what in ("rate", "all"):
        rate()
    if args.what in ("pareto", "all"):
        pareto(args.quick, args.samples)
    if args.what in ("pareto-warm", "all"):
        pareto_warm(args.quick)
    if args.what == "pareto-workers":
        pareto_workers(args.quick, args.samples)


if __name__ == "__main__":
    main()
