"""Process-wide counters of expensive work, for tests and benchmarks that prove skipped work
was skipped: ``count("relaxation")`` where the work happens, ``COUNTS["relaxation"]`` to read.

One Counter for the whole package, so production classes carry no counters of their own.
Names in use: "kernel_pass" (every KernelPass), "network", "tuning", "relaxation",
"bond_matrix" (scenes: effects computed, not taken from a sweep's cache).
"""
from collections import Counter

COUNTS = Counter()


def count(name: str, n: int = 1) -> None:
    """Add ``n`` to the counter ``name``."""
    COUNTS[name] += n
