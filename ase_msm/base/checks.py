"""Input checks shared across modules (bad input -> ValueError naming the value)."""
import math

import numpy as np


def finite_points(value, name="positions", item="node"):
    """``value`` as a float64 (n, 3) array; ValueError naming the first non-finite row."""
    points = np.asarray(value, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {points.shape}")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{item} {i} has a non-finite position {points[i].tolist()}")
    return points


def plain(value):
    """``value`` as a message shows it: numpy scalars and arrays as plain Python numbers and
    lists (1000.0, not np.float64(1000.0)), strings quoted, anything else as repr."""
    if isinstance(value, (np.generic, np.ndarray)):
        value = value.tolist()
    return repr(value)


def check_open(name, value, bounds):
    """``value`` as a float inside the open interval ``bounds``; ValueError naming it otherwise."""
    value = float(value)
    lo, hi = bounds
    if not (lo < value < hi):
        raise ValueError(f"{name}={value!r} is outside the open interval ({lo}, {hi})")
    return value


def check_positive(name, value):
    """``value`` as a finite positive float; ValueError naming it otherwise."""
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r} must be a finite positive number")
    return value


FMAX_FLOOR = 1e-14  # eV/Å: below this a force tolerance meets double precision's round-off and is never reached


def check_box(box):
    """``box`` as three finite positive lengths (float64); ValueError naming it otherwise."""
    box = np.asarray(box, dtype=np.float64).reshape(-1)
    if box.shape != (3,) or not np.all(np.isfinite(box)) or np.any(box <= 0):
        raise ValueError(f"box={tuple(box.tolist())} must be three finite positive lengths")
    return box
