"""Geometry: the one place where spring vectors are formed, in a free body or a periodic cell.

Spring p from node a to node b with the integer cell shift S_p (the ``S`` of ASE's and
matscipy's neighbour lists) has the vector

    d_p = x_b - x_a + S_p . cell            (cell rows: the lattice vectors)

A free body has no shifts (``shift_p3 is None``): d_p = x_b - x_a.  ``spring_vectors``
is the numpy form; ``spring_vector`` the compiled one, inlined in the numba loops of the
kernel and the Jacobian (with ``periodic`` a compile-time constant, a free body reads no
shifts).  Wrapping a node into the cell moves it by a lattice vector and changes its
springs' shifts by the opposite amount, so a periodic body's springs are those of its
table, not of the current minimum image: the spring table is the topology.
"""
import numba
import numpy as np

SHIFT_DTYPE = np.int8  # |S| <= 127 cells: springs far shorter than the cell


def check_cell(cell, periodic: bool):
    """The cell as a float (3, 3) array; ValueError unless periodic bodies get a non-degenerate one."""
    if cell is None:
        if periodic:
            raise ValueError("a periodic spring table needs the cell (cell=None given)")
        return _NO_CELL
    cell_33 = np.ascontiguousarray(np.asarray(cell, dtype=np.float64).reshape(3, 3))
    if periodic and not (np.all(np.isfinite(cell_33)) and abs(np.linalg.det(cell_33)) > 0):
        raise ValueError(f"cell {cell_33.tolist()} is degenerate or not finite; a periodic spring table needs a volume")
    return cell_33


def spring_vectors(positions_n3, pairs_p2, shift_p3=None, cell=None) -> np.ndarray:
    """Spring vectors d_p = x_b - x_a + S_p . cell (P, 3) for springs ``pairs_p2`` = (a, b).

    ``shift_p3``: the integer cell shifts of a periodic table (None: a free body, and
    ``cell`` is not read)."""
    x_n3 = np.asarray(positions_n3, dtype=np.float64)
    d_p3 = x_n3[pairs_p2[:, 1]] - x_n3[pairs_p2[:, 0]]
    if shift_p3 is not None:
        d_p3 += shift_p3 @ check_cell(cell, True)
    return d_p3


def spring_midpoints(positions_n3, pairs_p2, shift_p3=None, cell=None) -> np.ndarray:
    """Spring midpoints x_a + d_p / 2 (P, 3); in a periodic cell wrapped into it (fractional
    coordinates in [0, 1))."""
    x_n3 = np.asarray(positions_n3, dtype=np.float64)
    mid_p3 = x_n3[pairs_p2[:, 0]] + 0.5 * spring_vectors(x_n3, pairs_p2, shift_p3, cell)
    if shift_p3 is None:
        return mid_p3
    cell_33 = check_cell(cell, True)
    fractional_p3 = np.linalg.solve(cell_33.T, mid_p3.T).T
    return (fractional_p3 - np.floor(fractional_p3)) @ cell_33


@numba.njit(inline="always")
def spring_vector(x_n3, a, b, p, shift_p3, cell_33, periodic):
    """d_p = x_b - x_a (+ S_p . cell when ``periodic``), compiled, as three floats."""
    dx = x_n3[b, 0] - x_n3[a, 0]
    dy = x_n3[b, 1] - x_n3[a, 1]
    dz = x_n3[b, 2] - x_n3[a, 2]
    if periodic:
        s0, s1, s2 = shift_p3[p, 0], shift_p3[p, 1], shift_p3[p, 2]
        dx += s0 * cell_33[0, 0] + s1 * cell_33[1, 0] + s2 * cell_33[2, 0]
        dy += s0 * cell_33[0, 1] + s1 * cell_33[1, 1] + s2 * cell_33[2, 1]
        dz += s0 * cell_33[0, 2] + s1 * cell_33[1, 2] + s2 * cell_33[2, 2]
    return dx, dy, dz


_NO_CELL = np.zeros((3, 3))
_NO_CELL.setflags(write=False)
NO_SHIFTS = np.zeros((0, 3), dtype=SHIFT_DTYPE)  # the compiled loops' shift argument for a free body
NO_SHIFTS.setflags(write=False)
