"""Thread settings around the compiled (numba) work: the BLAS pool pinned to one thread.

The force kernel and the Krylov loops are numba code; numpy's BLAS (OpenBLAS) only
serves short vector operations between them (ASE's optimizers: dot products, norms).
A multi-threaded BLAS pool wakes its worker threads for each of those, and on a busy
machine they wait for a core: measured on the paper cube (benchmarks/bench_threads.py,
docs/performance.md), FIRE runs several times faster with one BLAS thread.  So the
command line and the scenes run with ``one_blas_thread``.  Library users can do the same:

    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1, user_api="blas"):
        opt.run(fmax=1e-6)

(or set OPENBLAS_NUM_THREADS=1 before numpy is imported).

Force-kernel threads are off by default (``MSMCalculator.threaded = False``, ``KernelPass(...,
threaded=False)``): they win only on an otherwise idle machine.  The "simd" backend's threaded
pass colours the spring chunks (chunks two apart write disjoint nodes: no atomics, no private
force buffers) and the "compiled" one sums private buffers; on the shared 2-core machine of
docs/performance.md both lost to the serial pass whenever other jobs held the cores (an OpenMP
barrier waits for a descheduled thread), so no default path uses them.  Turn them on with
``calc.threaded = True`` where the cores are yours, and measure (``benchmarks/peers.py --threads``).
"""
import functools

from threadpoolctl import threadpool_limits


def one_blas_thread(function):
    """Decorator: run ``function`` with the BLAS thread pool limited to one thread."""
    @functools.wraps(function)
    def pinned(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return function(*args, **kwargs)
    return pinned
