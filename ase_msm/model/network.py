"""Networks: random sequential addition (Section 4) and the cubic lattice, as ase.Atoms.

A network is its nodes (``atoms``, an ase.Atoms whose cell is the box), its springs
(a SpringTable with rest lengths = the built distances) and the ``inner`` mask: a node
is inner when the sphere of radius ``cutoff`` around it lies inside the box (Section 5).
A periodic network (``pbc=True``; its table carries the springs' cell shifts) has no
surface: the box is its periodic cell and every node is inner.
"""
import os
import zipfile

import numpy as np
from ase import Atoms
from ase.constraints import FixAtoms

from ..base.atomic import write_atomically
from ..base.checks import check_box, check_open, finite_points, plain
from .geometry import nearest_shifts
from .material import D_RANGE
from .pairs import check_periodic_cutoff, pairs_within, periodic_pairs_within
from .rsa import random_points
from .springs import SpringTable

FORMAT = "ase_msm.network/1"


class Network:
    """Nodes, springs and the inner mask of one body (a box from 0 to ``box``), free or
    periodic as its spring table (``springs.periodic``: the box is the cell, all nodes inner).

    Parameters
    ----------
    positions : array_like, shape (N, 3)
        Node positions, Å (finite).
    springs : SpringTable
        The springs, for ``N`` nodes (stiffness 1 until ``with_stiffness``).
    box : array_like, shape (3,)
        Box edge lengths, Å (the box runs from 0 to ``box``; the cell of a periodic table).
    cutoff : float
        The spring cutoff, Å (> 0): nodes closer than it to a box face are not inner.
    inner : array_like of bool, shape (N,), optional
        Inner mask (default: farther than ``cutoff`` from every face; all nodes when periodic).

    Attributes
    ----------
    positions : ndarray, shape (N, 3)
    springs : SpringTable
    box : ndarray, shape (3,)
    cutoff : float
    inner : ndarray of bool, shape (N,)
        The nodes left free by ``atoms`` (the others carry FixAtoms).

    Raises
    ------
    ValueError
        For non-finite positions, a table for another number of nodes, a bad box or
        cutoff, an inner mask of the wrong shape.
    """

    def __init__(self, positions, springs: SpringTable, box, cutoff: float, inner=None):
        positions = finite_points(positions)
        if springs.n_nodes != len(positions):
            raise ValueError(f"spring table is for {springs.n_nodes} nodes, the network has {len(positions)}")
        self.box = check_box(box)
        self.cutoff = _check_cutoff(cutoff)
        self.positions = positions
        self.springs = springs
        if inner is None:
            inner = np.ones(len(positions), bool) if springs.periodic else inner_mask(positions, self.box, self.cutoff)
        self.inner = np.asarray(inner, bool)
        if self.inner.shape != (len(positions),):
            raise ValueError(f"inner mask has shape {self.inner.shape}, expected ({len(positions)},)")

    def __len__(self) -> int:
        return len(self.positions)

    def __repr__(self) -> str:
        return (f"Network({len(self)} nodes, {len(self.springs)} springs, "
                f"{self.springs_per_inner_node:.2f} springs per inner node)")

    @property
    def periodic(self) -> bool:
        return self.springs.periodic

    @property
    def atoms(self) -> Atoms:
        """A new ase.Atoms of the nodes, cell = box; a free network's non-inner nodes carry FixAtoms."""
        return self.make_atoms()

    def make_atoms(self, constrained: bool = True) -> Atoms:
        """A new ase.Atoms of the nodes ("X", mass 1 amu), cell = box, ``pbc`` = the network's
        periodicity, with the per-node array ``inner`` and ``info["msm_cutoff"]`` (so that, once
        it carries an MSMCalculator, ``ase.io.write("net.npz", atoms)`` writes it as a network
        file).  ``constrained``: a free network's non-inner nodes carry FixAtoms (as
        ``network.atoms``); False gives a copy without constraints, for tools that refuse or
        ignore them (matscipy's ``fit_elastic_constants``, ``numerical_hessian``).  A periodic
        network has nothing to hold: no constraint."""
        atoms = Atoms(symbols=["X"] * len(self), positions=self.positions, cell=np.diag(self.box), pbc=self.periodic)
        atoms.set_array("inner", self.inner.astype(np.int8))
        atoms.info["msm_cutoff"] = self.cutoff
        if constrained and not self.periodic:
            atoms.set_constraint(FixAtoms(mask=~self.inner))
        return atoms

    @property
    def springs_per_inner_node(self) -> float:
        degree = self.springs.degree_n[self.inner]
        return float(degree.mean()) if degree.size else 0.0

    @property
    def cell(self) -> np.ndarray:
        """The box as an ASE cell (3, 3): the lattice vectors of a periodic network."""
        return np.diag(self.box)

    @property
    def volume(self) -> float:
        return float(np.prod(self.box))

    def bulk_region(self) -> tuple[np.ndarray, np.ndarray]:
        """The box shrunk by ``cutoff`` on every side: where the inner nodes are (a periodic
        network: the whole box)."""
        if self.periodic:
            return np.zeros(3), self.box.copy()
        lo = np.full(3, self.cutoff)
        hi = self.box - self.cutoff
        if np.any(hi <= lo):
            raise ValueError(f"box {tuple(self.box.tolist())} has no bulk: it is thinner than 2 * cutoff = {2 * self.cutoff}")
        return lo, hi

    def bulk_springs(self) -> np.ndarray:
        """Bool mask of springs whose midpoint lies in the bulk region (periodic: all springs)."""
        if self.periodic:
            return np.ones(len(self.springs), bool)
        lo, hi = self.bulk_region()
        mid = self.springs.midpoints(self.positions, self.cell)
        return np.all((mid >= lo) & (mid <= hi), axis=1)

    def subset(self, keep_n) -> "Network":
        """The body of the nodes ``keep_n`` (a bool mask) and the springs between them, in the
        same box (a cylinder or a notched bar carved from a block; free networks only).  The
        inner mask is the old one restricted to the kept nodes."""
        keep_n = np.asarray(keep_n, bool)
        if self.periodic or keep_n.shape != (len(self),):
            raise ValueError(f"subset needs a free network and a bool mask of shape ({len(self)},), "
                             f"got periodic={self.periodic}, shape {keep_n.shape}")
        return Network(self.positions[keep_n], self.springs.subset(keep_n), self.box, self.cutoff, self.inner[keep_n])

    def with_stiffness(self, material, rule: str = "k", density: str = "bulk") -> SpringTable:
        """A spring table with Eq. 15 stiffness for ``material``.

        Parameters
        ----------
        material : Material
            Its C sets the stiffness scale (Eq. 15); its D is not stored in the table.
        rule : {"k", "kL"}
            One k for all springs, or k_p L_p the same for all springs.
        density : {"bulk", "body"}
            Which springs and volume enter Eq. 15 (below).

        Returns
        -------
        SpringTable
            A new table (stiffness in eV/Å^2); this network's ``springs`` are unchanged.

        density="bulk": the sum of Eq. 15 runs over the springs whose midpoints lie in
        the bulk region, V is that region's volume.  This gives the bulk the material's
        modulus (the paper's 3.0 at 1 % expansion); the surface layer, thinner in
        springs, comes out softer.  density="body": all springs over the box volume, so
        the whole body (surface included) has the modulus on average; the bulk comes
        out stiffer by the surface fraction of springs.  A periodic network has no surface:
        both choices are all springs over the box volume.
        """
        if density == "bulk":
            lo, hi = self.bulk_region()
            return self.springs.with_stiffness(material, rule, np.prod(hi - lo), self.bulk_springs())
        if density == "body":
            return self.springs.with_stiffness(material, rule, self.volume)
        raise ValueError(f"density={density!r}; choose 'bulk' or 'body'")

    def save(self, path, overwrite: bool = False, D: float | None = None,
             springs: SpringTable | None = None) -> None:
        """Write the network to ``path`` (.npz, no pickle), atomically.  ``D``: a dispersion
        to store with it, which ``ase.io.read`` gives the attached calculator.  ``springs``:
        the table to store instead of ``self.springs`` (e.g. from ``with_stiffness`` or
        tuning; same number of nodes); ``Network.load`` then gives it as ``.springs``.

        Parameters
        ----------
        path : str or path-like
            The file (.npz); written under a temporary name, then renamed.
        overwrite : bool
            Replace an existing file (else FileExistsError).
        D : float, optional
            A dispersion fraction in (-0.5, 1) to store.
        springs : SpringTable, optional
            The table to store (default ``self.springs``).

        Raises
        ------
        FileExistsError
            When ``path`` exists and ``overwrite`` is false.
        ValueError
            For a D outside (-0.5, 1) or a table for another number of nodes.
        """
        springs = self.springs if springs is None else springs
        if not isinstance(springs, SpringTable) or springs.n_nodes != len(self):
            raise ValueError(f"springs must be a SpringTable for the network's {len(self)} nodes, got {springs!r}")
        if springs.periodic != self.periodic:
            raise ValueError(f"springs.periodic={springs.periodic} but the network has periodic={self.periodic}")
        data = dict(format=np.array(FORMAT), positions=self.positions, box=self.box,
                    cutoff=np.array(self.cutoff), inner=self.inner, **springs.save_arrays())
        if D is not None:
            data["D"] = np.array(check_open("D", D, D_RANGE))
        write_atomically(path, lambda handle: np.savez(handle, **data), overwrite=overwrite, binary=True)

    @classmethod
    def load(cls, path) -> "Network":
        """Read a network written by ``save``; refuses pickles and foreign files.  A file with
        ``shifts`` is a periodic network, one without (all files before periodic networks) a free one.

        Parameters
        ----------
        path : str or path-like
            A file written by ``save``.

        Returns
        -------
        Network
            With the stored spring table as ``springs``.

        Raises
        ------
        ValueError
            For a file that is not an .npz archive, has another format tag, or lacks arrays
            (the message names the file).
        """
        if os.path.isfile(path) and not zipfile.is_zipfile(path):
            raise ValueError(f"{path} is not a readable ase_msm network file: not an .npz archive "
                             "(trajectories and other ASE files are read with ase.io.read)")
        try:
            data = np.load(os.fspath(path), allow_pickle=False)
            if not isinstance(data, np.lib.npyio.NpzFile):  # a bare .npy array
                raise ValueError("not an .npz archive")
            with data:
                arrays = {key: data[key] for key in data.files}
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as error:
            raise ValueError(f"{path} is not a readable ase_msm network file: {error}") from error
        if arrays.get("format") is None or str(arrays["format"]) != FORMAT:
            raise ValueError(f"{path} is not an ase_msm network file (format tag {arrays.get('format')!r})")
        missing = {"positions", "box", "cutoff", "inner", "pairs", "stiffness", "rest_length"} - set(arrays)
        if missing:
            raise ValueError(f"{path} lacks the arrays {sorted(missing)}")
        shifts = arrays.get("shifts")  # older files and free networks have none
        tuned_D = arrays.get("tuned_D")  # a tuned table's D (files before it have none)
        springs = SpringTable(arrays["pairs"], arrays["stiffness"], arrays["rest_length"],
                              n_nodes=len(arrays["positions"]), shifts=shifts, periodic=shifts is not None,
                              tuned_D=None if tuned_D is None else float(tuned_D))
        network = cls(arrays["positions"], springs, arrays["box"], arrays["cutoff"], arrays["inner"])
        if springs.periodic:
            check_shifts(network.positions, springs, network.cell, path)
        return network


def check_shifts(positions_n3, springs, cell, source="the table"):
    """ValueError naming the first spring whose cell shift is not its nodes' nearest image in scaled coordinates
    (``geometry.nearest_shifts``): a corrupted shift, which the calculator would silently re-image."""
    nearest_p3 = nearest_shifts(positions_n3, springs.pairs_p2, cell)
    bad_p = np.flatnonzero(np.any(nearest_p3 != springs.shift_p3, axis=1))
    if bad_p.size:
        p = int(bad_p[0])
        raise ValueError(f"{source}: spring {p} (nodes {tuple(springs.pairs_p2[p].tolist())}) has the cell shift "
                         f"{tuple(springs.shift_p3[p].tolist())} but its nodes' nearest image is through "
                         f"{tuple(nearest_p3[p].tolist())} ({bad_p.size} such spring(s)): the cell shifts do not "
                         "match the positions (a corrupted file?)")


def _check_cutoff(cutoff):
    cutoff = np.asarray(cutoff, dtype=np.float64)
    if cutoff.shape != () or not (np.isfinite(cutoff) and cutoff > 0):
        raise ValueError(f"cutoff={cutoff.tolist()!r} must be one finite positive length")
    return float(cutoff)


def inner_mask(positions, box, cutoff):
    """Nodes whose sphere of radius ``cutoff`` lies inside the box [0, box]."""
    positions = np.asarray(positions)
    return np.all((positions >= cutoff) & (positions <= np.asarray(box) - cutoff), axis=1)


def springs_within(positions, cutoff, box=None):
    """All pairs i < j closer than ``cutoff``, sorted, rest length = their distance: a free
    body, or with ``box`` the periodic box [0, box) (minimum image; the table carries the shifts)."""
    if box is None:
        pairs_p2, d_p = pairs_within(positions, cutoff)
        return SpringTable(pairs_p2, 1.0, d_p, n_nodes=len(positions))
    pairs_p2, d_p, shift_p3 = periodic_pairs_within(positions, cutoff, box)
    return SpringTable(pairs_p2, 1.0, d_p, n_nodes=len(positions), shifts=shift_p3, periodic=True)


def spatial_order(positions, cell):
    """Positions sorted slab by slab (cells of size ``cell``) so neighbours sit close in memory."""
    key = np.floor(positions / cell).astype(np.int64)
    return positions[np.lexsort((positions[:, 0], key[:, 1], key[:, 2]))]


def random_network(box=(10.0, 10.0, 10.0), min_dist: float = 0.46, cutoff: float = 0.885, seed: int = 0,
                   max_rejections: int = 10_000, attempts: float | None = None, pbc: bool = False) -> Network:
    """The disordered network of Section 4: random points, springs closer than ``cutoff``.

    Defaults are the paper's cube: 10 x 10 x 10, minL = 0.92 * 0.5, maxL = 1.77 * 0.5.
    Stiffness is 1 until set with ``Network.with_stiffness``.  Same seed, same network.
    ``attempts``: stop at this RSA time (the same density in any box, e.g.
    ``rsa.PAPER_ATTEMPTS``) instead of after ``max_rejections`` consecutive rejections;
    see ``random_points``.  ``pbc=True``: a periodic box (RSA with minimum-image distances,
    springs across the boundary, every node inner); needs cutoff < box / 2 along every axis.

    Parameters
    ----------
    box : array_like, shape (3,)
        Box edge lengths, Å.
    min_dist : float
        Smallest node distance of the random sequential addition, Å.
    cutoff : float
        Springs join nodes closer than this, Å (> ``min_dist``).
    seed : int
        Random seed.
    max_rejections : int
        Stop the RSA after this many consecutive rejected candidates.
    attempts : float, optional
        Stop the RSA at this time (candidates per unit volume) instead.
    pbc : bool
        A periodic box.

    Returns
    -------
    Network
        Nodes in spatial order, springs of stiffness 1, the inner mask.

    Raises
    ------
    ValueError
        For cutoff <= min_dist, a periodic box too small for the cutoff, or a box that
        holds no spring.
    """
    min_dist, cutoff = float(min_dist), float(cutoff)
    if not (np.isfinite(cutoff) and cutoff > min_dist):
        raise ValueError(f"cutoff={plain(cutoff)} must be larger than min_dist={plain(min_dist)}")
    if pbc:
        check_periodic_cutoff(cutoff, box)
    positions = spatial_order(random_points(box, min_dist, seed, max_rejections, attempts, pbc), cutoff)
    springs = springs_within(positions, cutoff, check_box(box) if pbc else None)
    if len(springs) == 0:
        raise ValueError(f"box {tuple(np.asarray(box, float).tolist())} holds {len(positions)} node(s) and no spring "
                         f"for cutoff={cutoff}: it is too small")
    return Network(positions, springs, box, cutoff)


def cubic_lattice_network(shape=(10, 10, 10), spacing: float = 1.0, pbc: bool = False,
                          angle: float = 0.0) -> Network:
    """A simple cubic lattice with nearest and next-nearest neighbour springs (18 per inner node).

    Node (i, j, k) sits at ((i, j, k) + 0.5) * spacing, so the box (shape * spacing) is
    the union of the nodes' Voronoi cells.  cutoff = 1.5 * spacing.  ``pbc=True``: the box
    is periodic, springs cross it and every node has 18 (needs shape >= 4 along every axis).
    ``angle`` (degrees): the lattice turned about z through the box's centre and cut to the
    box (the nodes whose x and y lie in it; a free box only), so that its axes and the box's
    differ (``rotated_lattice_directions`` gives them).

    Parameters
    ----------
    shape : sequence of 3 int
        Nodes along x, y, z (>= 1; >= 4 with ``pbc``).
    spacing : float
        Lattice spacing, Å (> 0).
    pbc : bool
        A periodic box.
    angle : float
        Rotation of the lattice about z, degrees (0: aligned with the box).

    Returns
    -------
    Network
        Springs of stiffness 1 (``with_stiffness`` sets them).

    Raises
    ------
    ValueError
        For a bad shape, spacing or angle, a periodic lattice under 4 nodes along an axis, or
        a rotated periodic one.
    """
    shape = np.asarray(shape, dtype=np.int64).reshape(-1)
    if shape.shape != (3,) or np.any(shape < 1):
        raise ValueError(f"shape={tuple(shape)} must be three positive integers")
    spacing = float(spacing)
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing={plain(spacing)} must be a finite positive number")
    angle = float(angle)
    if not np.isfinite(angle):
        raise ValueError(f"angle={plain(angle)} must be a finite number of degrees")
    if pbc and angle != 0.0:
        raise ValueError(f"angle={plain(angle)}: a rotated lattice does not tile its box; it is free only (pbc=False)")
    box = shape * spacing
    cutoff = 1.5 * spacing
    if pbc and np.any(shape < 4):
        raise ValueError(f"shape={tuple(shape.tolist())}: a periodic lattice needs at least 4 nodes along every axis "
                         "(cutoff 1.5 * spacing below half the box)")
    if angle == 0.0:
        grid = np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), axis=-1).reshape(-1, 3)
        positions = (grid + 0.5) * spacing
    else:  # a square of lattice rows covering the box at any angle, turned, then cut to the box
        reach = int(np.ceil(0.5 * np.hypot(box[0], box[1]) / spacing)) + 1
        i = np.arange(-reach, reach)
        grid = np.stack(np.meshgrid(i, i, np.arange(shape[2]), indexing="ij"), axis=-1).reshape(-1, 3)
        local = (grid + 0.5) * spacing
        c, s_ = np.cos(np.radians(angle)), np.sin(np.radians(angle))
        positions = np.column_stack([0.5 * box[0] + c * local[:, 0] - s_ * local[:, 1],
                                     0.5 * box[1] + s_ * local[:, 0] + c * local[:, 1], local[:, 2]])
        inside = np.all((positions[:, :2] >= 0.0) & (positions[:, :2] < box[:2]), axis=1)
        positions = positions[inside]
    return Network(positions, springs_within(positions, cutoff, box if pbc else None), box, cutoff)


def rotated_lattice_directions(directions_d3, angle: float) -> np.ndarray:
    """Directions (rows, as of ``cubic_lattice_network``'s springs) turned by ``angle`` degrees about z."""
    c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    return np.asarray(directions_d3, float) @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
