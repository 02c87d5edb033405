"""Progress of a multi-point command on stderr: points done / total, elapsed, ETA.

    with Progress(len(points), "sweep", quiet=args.quiet) as progress:
        ...
        progress.advance(note=point.label)

Shown only when the stream is a terminal (or ``force``) and not ``quiet``.
"""
import sys
import time


def _clock(seconds):
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}" if seconds >= 3600 else \
        f"{seconds // 60}:{seconds % 60:02d}"


class Progress:
    """``label: done/total, elapsed m:ss, ETA m:ss, note`` after each ``advance``.

    Parameters
    ----------
    total : int
        The number of points.
    label : str
        The line's first word (the command).
    quiet : bool
        Show nothing.
    stream : file-like, optional
        Where the lines go (default: sys.stderr).
    force : bool
        Show them even when the stream is not a terminal.
    """

    def __init__(self, total, label, *, quiet=False, stream=None, force=False):
        self.total, self.label, self.done = total, label, 0
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", lambda: False)()
        self.shown = not quiet and (force or isatty)
        self.start = time.perf_counter()

    def advance(self, n=1, note=""):
        """``n`` more points done; print the line."""
        self.done += n
        if not self.shown:
            return
        elapsed = time.perf_counter() - self.start
        eta = elapsed / self.done * (self.total - self.done) if self.done else float("nan")
        line = f"{self.label}: {self.done}/{self.total}, elapsed {_clock(elapsed)}, ETA {_clock(eta)}"
        self.stream.write(line + (f", {note}" if note else "") + "\n")
        self.stream.flush()

    def close(self):
        """Nothing more to show."""
        self.shown = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
