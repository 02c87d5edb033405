"""The machine's free memory and this process's peak, for the memory-aware limits of a run."""
import resource
import sys


def free_memory() -> float:
    """Bytes of memory available to a new allocation without swapping (psutil's ``available``,
    else /proc/meminfo's MemAvailable); ``inf`` where neither is known."""
    try:
        import psutil

        return float(psutil.virtual_memory().available)
    except ImportError:
        pass
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return float("inf")


def peak_rss() -> float:
    """This process's peak resident set size in bytes so far."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return float(peak if sys.platform == "darwin" else peak * 1024)


def gigabytes(n_bytes: float) -> str:
    """Bytes as a short figure: 0.35 GB, 12.3 GB."""
    return f"{n_bytes / 1e9:.3g} GB"
