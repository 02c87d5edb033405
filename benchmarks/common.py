"""Helpers shared by the benchmark scripts: the machine line, thread settings, timers, the parser.

Imports only the standard library, so a script can pin its threads with ``pin_threads``
before numpy is imported.
"""
import argparse
import os
import platform
import time

THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "NUMBA_NUM_THREADS")


def machine():
    """CPU model and core count, for the record."""
    try:
        with open("/proc/cpuinfo") as handle:
            model = next(line.split(":", 1)[1].strip() for line in handle if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.machine()
    return f"{model}, {os.cpu_count()} cores, python {platform.python_version()}"


def pin_threads(names=("OPENBLAS_NUM_THREADS",)):
    """Set each thread variable in ``names`` to 1 unless the caller set it (call before numpy loads)."""
    for name in names:
        os.environ.setdefault(name, "1")


def thread_settings(names=THREAD_VARIABLES):
    """{variable: value or "unset"} of the thread variables, for the record."""
    return {name: os.environ.get(name, "unset") for name in names}


def argument_parser(doc):
    """An argparse parser whose ``--help`` prints the script's docstring (what it measures)."""
    return argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)


def best_ms(function, repeat=7, budget=0.3):
    """Best of ``repeat`` batches, in ms per call; a batch runs ~``budget`` s (one call to warm up)."""
    function()
    number = max(1, int(budget / max(_time(function), 1e-6)))
    return 1e3 * min(_time(function, number) for _ in range(repeat))


def best_s(function, repeat=5):
    """(best wall seconds of ``repeat`` single calls, the last call's result)."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - t)
    return min(times), result


def _time(function, number=1):
    t = time.perf_counter()
    for _ in range(number):
        function()
    return (time.perf_counter() - t) / number
