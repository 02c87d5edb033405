"""ASE's change detection and atoms snapshot, without the per-call temporaries.

``system_changes`` gives what ``ase.calculators.calculator.compare_atoms`` gives (the
same properties, the same absolute tolerance), but compares float arrays in one
compiled loop that stops at the first difference instead of through ``np.allclose``'s
temporaries.  ``snapshot`` keeps the calculator's copy of the atoms up to date, copying
only the positions into the old copy when only the positions changed.
"""
import numba
import numpy as np
from ase.calculators.calculator import all_changes, equal
from numba import types

_F1 = types.Array(types.float64, 1, "C", readonly=True)
_I1 = types.Array(types.int64, 1, "C", readonly=True)


@numba.njit([types.boolean(_F1, _F1, types.float64), types.boolean(_I1, _I1, types.float64)], cache=True)
def _differ(a, b, tol):
    """True when some |a_i - b_i| > tol (NaN differs from everything, inf equals itself)."""
    for i in range(a.size):
        if not abs(a[i] - b[i]) <= tol and a[i] != b[i]:
            return True
    return False


def _same(a, b, tol):
    if a.shape != b.shape:
        return False
    if a.dtype == b.dtype and a.dtype.char in "dl" and a.flags.c_contiguous and b.flags.c_contiguous:
        return not _differ(a.reshape(-1), b.reshape(-1), tol)  # float64 or int64
    return equal(a, b, atol=tol)


_ARRAYS = tuple(sorted(set(all_changes) - {"cell", "pbc"}))  # the per-atom arrays ASE compares


def system_changes(old, atoms, tol=1e-15, excluded=()):
    """The names in ``all_changes`` that differ between ``old`` (None: all) and ``atoms``."""
    if old is None:
        return list(all_changes)
    changes = []
    if "cell" not in excluded and not _same(old.cell.array, atoms.cell.array, tol):
        changes.append("cell")
    if "pbc" not in excluded and old.pbc.tolist() != atoms.pbc.tolist():
        changes.append("pbc")
    old_arrays, new_arrays = old.arrays, atoms.arrays
    for name in _ARRAYS:
        if name in excluded or (name not in old_arrays and name not in new_arrays):
            continue
        if name not in old_arrays or name not in new_arrays or not _same(old_arrays[name], new_arrays[name], tol):
            changes.append(name)
    return changes


def snapshot(old, atoms, changes):
    """A copy of ``atoms``: ``old`` with new positions when only they changed, else atoms.copy()."""
    if old is atoms:
        return old
    if old is not None and list(changes) == ["positions"] and len(old) == len(atoms):
        np.copyto(old.arrays["positions"], atoms.arrays["positions"])
        return old
    return atoms.copy()
