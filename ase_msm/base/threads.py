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
