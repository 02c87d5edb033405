"""The break history: one row per removed spring, written as it happens.

Columns (``COLUMNS``): the break ``step`` (0, 1, ...), the ``avalanche`` it belongs to (the
breaks at one load level share it), the ``control`` value (the grip displacement in Å or
the applied force in eV/Å), the ``load`` (the grip's reaction along the pull, eV/Å) of the
relaxed state it broke in, the ``spring`` (table index), its nodes ``a``, ``b``, its unit
direction ``ux``, ``uy``, ``uz`` at the break, its ``ratio`` (load / strength, >= 1 for a
break found by a full solve), and the ``kind``: "break", or "fragment" / "loose" for springs
taken out with a detached piece (``topology``), which are no breaks.

``HistoryFile`` appends each row to a CSV file with one ``write`` and a flush, so an
interrupted or killed run leaves every completed row readable (``read_history`` skips a
last line cut short).  It refuses an existing file unless ``overwrite``.
"""
import csv
import io
import os

import numpy as np

from ...base.atomic import check_target

COLUMNS = ("step", "avalanche", "control", "load", "spring", "a", "b", "ux", "uy", "uz", "ratio", "kind")
KINDS = ("break", "fragment", "loose")


def row_text(row: dict) -> str:
    """One CSV line (with its newline) of ``row`` (a dict with the ``COLUMNS``)."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(
        [repr(float(row[c])) if isinstance(row[c], float) else row[c] for c in COLUMNS])
    return buffer.getvalue()


class HistoryFile:
    """Rows appended to ``path`` as they come (module docstring); a context manager."""

    def __init__(self, path, overwrite: bool = False):
        self.path = check_target(path, overwrite)
        self._handle = open(self.path, "w", encoding="utf-8")  # noqa: SIM115 (kept open: rows are appended)
        self._handle.write(",".join(COLUMNS) + "\n")
        self._handle.flush()

    def append(self, row: dict):
        self._handle.write(row_text(row))
        self._handle.flush()
        os.fsync(self._handle.fileno())

    def close(self):
        self._handle.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_history(path) -> list[dict]:
    """The rows of a history CSV (a last line without its newline, cut by a kill, is skipped)."""
    with open(path, encoding="utf-8") as handle:
        text = handle.read()
    lines = text.split("\n")
    complete = lines[:-1]  # the text after the last newline is empty or a cut line
    rows = []
    for record in csv.DictReader(complete):
        rows.append({c: (record[c] if c == "kind" else float(record[c]) if c in ("control", "load", "ux", "uy", "uz",
                                                                                  "ratio") else int(record[c]))
                     for c in COLUMNS})
    return rows


def history_arrays(rows) -> dict:
    """The rows as one numpy array per column (``kind`` as strings): for JSON and ase.db data."""
    return {c: np.array([row[c] for row in rows], dtype=str if c == "kind" else float if c in (
        "control", "load", "ux", "uy", "uz", "ratio") else np.int64) for c in COLUMNS}
