"""The BLAS pool is pinned to one thread around the numba work (ase_msm.base.threads)."""
import numpy as np  # noqa: F401  (loads OpenBLAS, so threadpoolctl sees its pool)
from threadpoolctl import threadpool_info, threadpool_limits

from ase_msm import cli, scenes
from ase_msm.base.threads import one_blas_thread
from ase_msm.scenes.pareto import pareto_rows


def blas_threads():
    return sorted({pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"})


def test_one_blas_thread_pins_and_restores():
    with threadpool_limits(limits=2, user_api="blas"):
        outside = blas_threads()
        inside = one_blas_thread(blas_threads)()
        assert inside == [1]
        assert blas_threads() == outside
    assert outside and max(outside) >= 1


def test_cli_and_scenes_are_pinned():
    for function in (cli.main, scenes.run_scene, pareto_rows):
        assert function.__code__ is one_blas_thread(blas_threads).__code__, function.__name__
