"""Networks: random sequential addition (Section 4) and the cubic lattice, as ase.Atoms.

A network is its nodes (``atoms``, an ase.Atoms whose cell is the box), its springs
(a SpringTable with rest lengths = the built distances) and the ``inner`` mask: a node
is inner when the sphere of radius ``cutoff`` around it lies inside the box (Section 5).
"""
import os
import zipfile

import numba
import numpy as np
from ase import Atoms
from ase.constraints import FixAtoms

from .checks import check_open, finite_points
from .files import write_atomically
from .material import D_RANGE
from .rsa import pairs_within, swept_points
from .springs import SpringTable

FORMAT = "ase_msm.network/1"


class Network:
    """Nodes, springs and the inner mask of one body (a box from 0 to ``box``)."""

    def __init__(self, positions, springs: SpringTable, box, cutoff: float, inner=None):
        positions = finite_points(positions)
        if springs.n_nodes != len(positions):
            raise ValueError(f"spring table is for {springs.n_nodes} nodes, the network has {len(positions)}")
        self.box = _check_box(box)
        self.cutoff = _check_cutoff(cutoff)
        self.positions = positions
        self.springs = springs
        self.inner = inner_mask(positions, self.box, self.cutoff) if inner is None else np.asarray(inner, bool)
        if self.inner.shape != (len(positions),):
            raise ValueError(f"inner mask has shape {self.inner.shape}, expected ({len(positions)},)")

    def __len__(self) -> int:
        return len(self.positions)

    def __repr__(self) -> str:
        return (f"Network({len(self)} nodes, {len(self.springs)} springs, "
                f"{self.springs_per_inner_node:.2f} springs per inner node)")

    @property
    def atoms(self) -> Atoms:
        """A new ase.Atoms of the nodes, cell = box, non-periodic; non-inner nodes carry FixAtoms."""
        return self.make_atoms()

    def make_atoms(self, constrained: bool = True) -> Atoms:
        """A new ase.Atoms of the nodes ("X", mass 1 amu), cell = box, non-periodic, with the
        per-node array ``inner`` and ``info["msm_cutoff"]`` (so that, once it carries an
        MSMCalculator, ``ase.io.write("net.npz", atoms)`` writes it as a network file).  ``constrained``: the non-inner nodes carry FixAtoms (as
        ``network.atoms``); False gives a copy without constraints, for tools that refuse or
        ignore them (matscipy's ``fit_elastic_constants``, ``numerical_hessian``)."""
        atoms = Atoms(symbols=["X"] * len(self), positions=self.positions, cell=np.diag(self.box), pbc=False)
        atoms.set_array("inner", self.inner.astype(np.int8))
        atoms.info["msm_cutoff"] = self.cutoff
        if constrained:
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
        """The box shrunk by ``cutoff`` on every side: where the inner nodes are."""
        lo = np.full(3, self.cutoff)
        hi = self.box - self.cutoff
        if np.any(hi <= lo):
            raise ValueError(f"box {tuple(self.box)} has no bulk: it is thinner than 2 * cutoff = {2 * self.cutoff}")
        return lo, hi

    def bulk_springs(self) -> np.ndarray:
        """Bool mask of springs whose midpoint lies in the bulk region."""
        lo, hi = self.bulk_region()
        mid = self.springs.midpoints(self.positions, self.cell)
        return np.all((mid >= lo) & (mid <= hi), axis=1)

    def with_stiffness(self, material, rule: str = "k", density: str = "bulk") -> SpringTable:
        """A spring table with Eq. 15 stiffness for ``material``.

        density="bulk": the sum of Eq. 15 runs over the springs whose midpoints lie in
        the bulk region, V is that region's volume.  This gives the bulk the material's
        modulus (the paper's 3.0 at 1 % expansion); the surface layer, thinner in
        springs, comes out softer.  density="body": all springs over the box volume, so
        the whole body (surface included) has the modulus on average; the bulk comes
        out stiffer by the surface fraction of springs.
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
        tuning; same number of nodes); ``Network.load`` then gives it as ``.springs``."""
        springs = self.springs if springs is None else springs
        if not isinstance(springs, SpringTable) or springs.n_nodes != len(self):
            raise ValueError(f"springs must be a SpringTable for the network's {len(self)} nodes, got {springs!r}")
        data = dict(format=np.array(FORMAT), positions=self.positions, box=self.box,
                    cutoff=np.array(self.cutoff), inner=self.inner, **springs.save_arrays())
        if D is not None:
            data["D"] = np.array(check_open("D", D, D_RANGE))
        write_atomically(path, lambda handle: np.savez(handle, **data), overwrite=overwrite, binary=True)

    @classmethod
    def load(cls, path) -> "Network":
        """Read a network written by ``save``; refuses pickles and foreign files."""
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
        springs = SpringTable(arrays["pairs"], arrays["stiffness"], arrays["rest_length"],
                              n_nodes=len(arrays["positions"]))
        return cls(arrays["positions"], springs, arrays["box"], arrays["cutoff"], arrays["inner"])


def _check_box(box):
    box = np.asarray(box, dtype=np.float64).reshape(-1)
    if box.shape != (3,) or not np.all(np.isfinite(box)) or np.any(box <= 0):
        raise ValueError(f"box={tuple(box)} must be three finite positive lengths")
    return box


def _check_cutoff(cutoff):
    cutoff = np.asarray(cutoff, dtype=np.float64)
    if cutoff.shape != () or not (np.isfinite(cutoff) and cutoff > 0):
        raise ValueError(f"cutoff={cutoff.tolist()!r} must be one finite positive length")
    return float(cutoff)


def inner_mask(positions, box, cutoff):
    """Nodes whose sphere of radius ``cutoff`` lies inside the box [0, box]."""
    positions = np.asarray(positions)
    return np.all((positions >= cutoff) & (positions <= np.asarray(box) - cutoff), axis=1)


def springs_within(positions, cutoff):
    """All pairs i < j closer than ``cutoff``, sorted, rest length = their distance (a free body)."""
    pairs_p2, d_p = pairs_within(positions, cutoff)
    return SpringTable(pairs_p2, 1.0, d_p, n_nodes=len(positions))


@numba.njit(cache=True)
def _sequential_addition(box, min_dist, max_rejections, max_nodes, seed):
    np.random.seed(seed)
    cell = min_dist / np.sqrt(3.0)  # a cell holds at most one node
    shape = np.maximum(np.ceil(box / cell).astype(np.int64), 1)
    grid = -np.ones((shape[0], shape[1], shape[2]), dtype=np.int64)
    points = np.empty((max_nodes, 3))
    reach = 2  # cells within min_dist: ceil(sqrt(3))
    n, rejected, d2min = 0, 0, min_dist * min_dist
    while rejected < max_rejections and n < max_nodes:
        x = np.random.random() * box[0]
        y = np.random.random() * box[1]
        z = np.random.random() * box[2]
        ci = min(int(x / cell), shape[0] - 1)
        cj = min(int(y / cell), shape[1] - 1)
        ck = min(int(z / cell), shape[2] - 1)
        ok = grid[ci, cj, ck] < 0
        if ok:
            for i in range(max(ci - reach, 0), min(ci + reach + 1, shape[0])):
                for j in range(max(cj - reach, 0), min(cj + reach + 1, shape[1])):
                    for k in range(max(ck - reach, 0), min(ck + reach + 1, shape[2])):
                        q = grid[i, j, k]
                        if q >= 0:
                            dx = points[q, 0] - x
                            dy = points[q, 1] - y
                            dz = points[q, 2] - z
                            if dx * dx + dy * dy + dz * dz < d2min:
                                ok = False
                                break
                    if not ok:
                        break
                if not ok:
                    break
        if ok:
            points[n, 0], points[n, 1], points[n, 2] = x, y, z
            grid[ci, cj, ck] = n
            n += 1
            rejected = 0
        else:
            rejected += 1
    return points[:n].copy()


def random_points(box, min_dist, seed=0, max_rejections=10_000, attempts=None):
    """Random sequential addition in the box, no two points closer than ``min_dist``.

    Candidates are drawn uniformly over the whole box one at a time (no moving window,
    so no density seams); filling stops after ``max_rejections`` consecutive rejected
    candidates.  The default 10^4 gives the paper's ~6,900 nodes in the 10^3 cube with
    min_dist 0.46; larger values approach saturation (~7,800).  A run of 10^4 rejections
    comes sooner in a bigger box, so the density falls as the box grows.  ``attempts``
    instead stops after that many candidates per sphere volume (pi / 6) min_dist^3 (the
    RSA time), the same everywhere in any box, so every box gets the same material;
    ``rsa.PAPER_ATTEMPTS`` = 40 matches the paper cube's mean node count.  Candidates
    are then swept in cell order (``rsa.swept_points``; ``max_rejections`` is unused).
    """
    box = _check_box(box)
    min_dist = float(min_dist)
    if not (np.isfinite(min_dist) and min_dist > 0):
        raise ValueError(f"min_dist={min_dist!r} must be a finite positive number")
    if attempts is not None:
        return swept_points(box, min_dist, attempts, seed)
    if int(max_rejections) < 1:
        raise ValueError(f"max_rejections={max_rejections!r} must be >= 1")
    # no more points than spheres of radius min_dist/2 fit in the grown box (packing bound)
    cap = np.prod(box + min_dist) / (np.pi / 6 * min_dist**3) * 0.75 + 8
    if cap > 5e7:
        raise ValueError(f"box {tuple(box)} with min_dist={min_dist} would hold ~{cap:.3g} nodes; too many")
    return _sequential_addition(box, min_dist, int(max_rejections), int(cap), int(seed) % (2**32))


def spatial_order(positions, cell):
    """Positions sorted slab by slab (cells of size ``cell``) so neighbours sit close in memory."""
    key = np.floor(positions / cell).astype(np.int64)
    return positions[np.lexsort((positions[:, 0], key[:, 1], key[:, 2]))]


def random_network(box=(10.0, 10.0, 10.0), min_dist: float = 0.46, cutoff: float = 0.885, seed: int = 0,
                   max_rejections: int = 10_000, attempts: float | None = None) -> Network:
    """The disordered network of Section 4: random points, springs closer than ``cutoff``.

    Defaults are the paper's cube: 10 x 10 x 10, minL = 0.92 * 0.5, maxL = 1.77 * 0.5.
    Stiffness is 1 until set with ``Network.with_stiffness``.  Same seed, same network.
    ``attempts``: stop at this RSA time (the same density in any box, e.g.
    ``rsa.PAPER_ATTEMPTS``) instead of after ``max_rejections`` consecutive rejections;
    see ``random_points``.
    """
    min_dist, cutoff = float(min_dist), float(cutoff)
    if not (np.isfinite(cutoff) and cutoff > min_dist):
        raise ValueError(f"cutoff={cutoff!r} must be larger than min_dist={min_dist!r}")
    positions = spatial_order(random_points(box, min_dist, seed, max_rejections, attempts), cutoff)
    springs = springs_within(positions, cutoff)
    if len(springs) == 0:
        raise ValueError(f"box {tuple(np.asarray(box, float).tolist())} holds {len(positions)} node(s) and no spring "
                         f"for cutoff={cutoff}: it is too small")
    return Network(positions, springs, box, cutoff)


def cubic_lattice_network(shape=(10, 10, 10), spacing: float = 1.0) -> Network:
    """A simple cubic lattice with nearest and next-nearest neighbour springs (18 per inner node).

    Node (i, j, k) sits at ((i, j, k) + 0.5) * spacing, so the box (shape * spacing) is
    the union of the nodes' Voronoi cells.  cutoff = 1.5 * spacing.
    """
    shape = np.asarray(shape, dtype=np.int64).reshape(-1)
    if shape.shape != (3,) or np.any(shape < 1):
        raise ValueError(f"shape={tuple(shape)} must be three positive integers")
    spacing = float(spacing)
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing={spacing!r} must be a finite positive number")
    grid = np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), axis=-1).reshape(-1, 3)
    positions = (grid + 0.5) * spacing
    box = shape * spacing
    cutoff = 1.5 * spacing
    return Network(positions, springs_within(positions, cutoff), box, cutoff)
