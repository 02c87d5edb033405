"""Geometry: the one place where spring vectors are formed, in a free body or a periodic cell.

Spring p from node a to node b with the integer cell shift S_p (the ``S`` of ASE's and
matscipy's neighbour lists) has the vector

    d_p = x_b - x_a + S_p . cell            (cell rows: the lattice vectors)

A free body has no shifts (``shift_p3 is None``): d_p = x_b - x_a.  ``spring_vectors``
is the numpy form; ``spring_vector`` the compiled one, inlined in the numba loops of the
kernel and the Jacobian (with ``periodic`` a compile-time constant, a free body reads no
shifts).  The table says which nodes a spring joins and the shifts it was built with.
Wrapping a node into the cell (``atoms.wrap()``) moves it by a lattice vector, which would
change its springs' vectors under fixed shifts; so the calculator forms the springs of a
node that jumped (by a quarter cell or more since its springs were imaged) through the
nearest image of their nodes again (``follow_images``, ``nearest_shifts``, as MD codes
treat bonds), and a wrap or a node moved by a lattice vector changes nothing.  The image
is decided in scaled coordinates, so it survives any shear or strain of the cell; it needs
every spring's scaled separation to stay below half a cell in each component (true for a
network built with cutoff < box / 2 until a spring reaches half the cell; one there raises).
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


def _scaled(positions_n3, cell):
    """Scaled (fractional) coordinates s with x = s . cell."""
    return np.asarray(positions_n3, dtype=np.float64) @ np.linalg.inv(check_cell(cell, True))


IMAGE_MARGIN = 1e-9  # a scaled separation within this of half a cell has two equally near images


def nearest_shifts(positions_n3, pairs_p2, cell) -> np.ndarray:
    """Each spring's cell shift to the nearest image of b seen from a, decided in scaled coordinates:
    S_p = -rint(s_b - s_a), int8 (P, 3).  The image so chosen is unique unless a component of
    the scaled separation lies (within IMAGE_MARGIN) half a cell across, and it does not change
    under any affine deformation of cell and nodes (a shear, a strain: scaled coordinates are
    invariant), so a state sheared or jiggled from the built one keeps the table's shifts as long
    as no spring's scaled separation crosses half a cell.  ValueError naming the spring when the
    image is not unique."""
    cell_33 = check_cell(cell, True)
    s_n3 = _scaled(positions_n3, cell_33)
    r_p3 = s_n3[pairs_p2[:, 1]] - s_n3[pairs_p2[:, 0]]
    shift_p3 = np.rint(r_p3)
    across_p = np.abs(r_p3 - shift_p3).max(axis=1) if len(r_p3) else np.zeros(0)
    if across_p.size and across_p.max() >= 0.5 - IMAGE_MARGIN:
        p = int(np.argmax(across_p))
        raise ValueError(f"spring {p} (nodes {tuple(pairs_p2[p].tolist())}) lies half a cell across: its scaled "
                         f"separation is {np.round(r_p3[p], 10).tolist()} cells, so two periodic images are equally "
                         "near and its periodic image is ambiguous")
    return (-shift_p3).astype(SHIFT_DTYPE)


def spring_midpoints(positions_n3, pairs_p2, shift_p3=None, cell=None) -> np.ndarray:
    """Spring midpoints x_a + d_p / 2 (P, 3); in a periodic cell wrapped into it (fractional
    coordinates in [0, 1))."""
    x_n3 = np.asarray(positions_n3, dtype=np.float64)
    mid_p3 = x_n3[pairs_p2[:, 0]] + 0.5 * spring_vectors(x_n3, pairs_p2, shift_p3, cell)
    if shift_p3 is None:
        return mid_p3
    fractional_p3 = _scaled(mid_p3, cell)
    return (fractional_p3 - np.floor(fractional_p3)) @ check_cell(cell, True)


JUMP = 0.25  # a node that moved this far (in cell lengths, along a cell vector) since it was imaged is imaged again


def follow_images(positions_n3, pairs_p2, cell, anchors_n3=None, shift_p3=None):
    """(anchors, the springs' shifts) at ``positions_n3``: every spring through the nearest image
    when ``anchors_n3`` (the nodes' scaled positions when their springs were last imaged) is
    None, else only the springs of the nodes that moved by more than ``JUMP`` cells since then
    (a wrap moves a node by a whole cell; a spring shorter than half the cell keeps its image
    under any smaller motion), the others keeping ``shift_p3``; ``shift_p3`` itself when no
    shift changed."""
    s_n3 = _scaled(positions_n3, cell)
    if anchors_n3 is None:
        anchors_n3, new_p3 = s_n3, nearest_shifts(positions_n3, pairs_p2, cell)
    else:
        moved_n = np.any(np.abs(s_n3 - anchors_n3) > JUMP, axis=1)
        if not moved_n.any():
            return anchors_n3, shift_p3
        anchors_n3 = anchors_n3.copy()
        anchors_n3[moved_n] = s_n3[moved_n]
        p = np.flatnonzero(moved_n[pairs_p2[:, 0]] | moved_n[pairs_p2[:, 1]])
        new_p3 = np.array(shift_p3)
        new_p3[p] = nearest_shifts(positions_n3, pairs_p2[p], cell)
    return anchors_n3, (shift_p3 if shift_p3 is not None and np.array_equal(new_p3, shift_p3) else new_p3)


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
