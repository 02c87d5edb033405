"""Progress on standard error: ``label: done/total, elapsed, ETA, note`` (tqdm-like, no dependency).

::

    with Progress(len(points), "young --sweep", quiet=args.quiet) as progress:
        for point in points:
            ...
            progress.advance(note=f"cutoff {cutoff}")

Shown only when the stream (default ``sys.stderr``) is a terminal or ``force`` is set, and
never with ``quiet``: a log file or a pipe gets the rows on standard output and no
progress lines.  On a terminal the line is redrawn in place (carriage return) and ended at
``close``; elsewhere (``force`` on a file) each ``advance`` writes one line.  The ETA is the
mean time per item so far times the items left.
"""
import glob
import importlib.util
import os
import sys
import time

KERNEL_MODULE = "ase_msm.kernel.compiled"  # the force kernel: compiled by every command that relaxes
COLD_SECONDS = "20-60 s"  # the first `ase-msm demo` here: 22 s CPU, 55 s wall at load 4-5 (README)


def _clock(seconds: float) -> str:
    """Seconds as 12.3 s, 4 min 05 s or 1 h 02 min."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, secs = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes} min {secs:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class Progress:
    """Items done out of ``total`` with the elapsed time and an ETA, on ``stream``.

    Parameters
    ----------
    total : int
        The number of items (scene runs, sweep points, seeds); > 0.
    label : str
        What runs, printed first (e.g. the command).
    quiet : bool
        Show nothing (``--quiet``).
    stream : file-like, optional
        Where to write (default ``sys.stderr``, looked up at construction).
    force : bool
        Show even when ``stream`` is not a terminal (one line per ``advance``).
    """

    def __init__(self, total, label, *, quiet=False, stream=None, force=False):
        if int(total) != total or total < 0:
            raise ValueError(f"total={total!r} must be a non-negative integer")
        self.total, self.label, self.done = int(total), str(label), 0
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty()) if callable(isatty) else False
        self.shown = not quiet and (self.tty or force)
        self.start = time.perf_counter()
        self.lines = 0  # lines written (the tests' counter)
        self._width = 0

    def line(self, note=""):
        """The current progress line (without a newline)."""
        elapsed = time.perf_counter() - self.start
        text = f"{self.label}: {self.done}/{self.total}, {_clock(elapsed)}"
        if 0 < self.done < self.total:
            text += f", ETA {_clock(elapsed / self.done * (self.total - self.done))}"
        elif self.done >= self.total:
            text += ", done"
        return text + (f", {note}" if note else "")

    def advance(self, n=1, note=""):
        """Count ``n`` more items done and show the line (``note``: what just finished)."""
        self.done += int(n)
        if not self.shown:
            return
        text = self.line(note)
        if self.tty:  # redraw in place, blanking what a longer line left
            self.stream.write("\r" + text.ljust(self._width))
            self._width = max(self._width, len(text))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self.lines += 1

    def clear(self):
        """Blank the progress line on a terminal, so that a row printed next starts clean
        (the next ``advance`` draws the line again)."""
        if self.shown and self.tty and self.lines:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()

    def above(self, stream):
        """A file-like that writes to ``stream`` after clearing the progress line (for log lines
        printed while the line is shown; None stays None)."""
        return None if stream is None else _Above(self, stream)

    def close(self):
        """End the line on a terminal (the next output starts on a fresh line)."""
        if self.shown and self.tty and self.lines:
            self.stream.write("\n")
            self.stream.flush()
        self.shown = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class _Above:
    def __init__(self, progress, stream):
        self.progress, self.stream = progress, stream

    def write(self, text):
        self.progress.clear()
        return self.stream.write(text)

    def flush(self):
        self.stream.flush()


def cold_cache() -> bool:
    """Whether numba's cache holds no compiled force kernel yet: no index file (``*.nbi``) of
    ``KERNEL_MODULE`` under ``NUMBA_CACHE_DIR`` if it is set, else next to it (``__pycache__``).  A glob, no
    numba import: milliseconds."""
    spec = importlib.util.find_spec(KERNEL_MODULE)
    if spec is None or not spec.origin:
        return False
    folder, name = os.path.split(spec.origin)
    stem = os.path.splitext(name)[0]
    if os.environ.get("NUMBA_CACHE_DIR"):  # numba then caches there only
        pattern = os.path.join(os.environ["NUMBA_CACHE_DIR"], "**", f"{stem}.*.nbi")
    else:
        pattern = os.path.join(folder, "__pycache__", f"{stem}.*.nbi")
    return not glob.glob(pattern, recursive=True)


def compile_notice(quiet=False, stream=None) -> bool:
    """One line on ``stream`` (default stderr) when the kernels are about to be compiled (a cold
    cache, ``cold_cache``); True if it was shown."""
    if quiet or not cold_cache():
        return False
    stream = sys.stderr if stream is None else stream
    stream.write(f"ase-msm: compiling the numba kernels on first use (about {COLD_SECONDS} once; later runs "
                 "load them from the cache in milliseconds)\n")
    stream.flush()
    return True
