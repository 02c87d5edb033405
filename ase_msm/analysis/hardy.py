"""Hardy local stress and local strain at probe spheres (Section 4, Eq. 16).

Each spring p carries an influence sphere: centre at its midpoint, radius L_p / 2.  Its
bond value for a probe sphere (centre x_m, radius R) is the fraction of that sphere
inside the probe,

    B_mp = |probe_m  intersect  sphere_p| / ((4/3) pi (L_p/2)^3),

so a spring whose sphere lies wholly in the probe counts fully.  The local stress is
Eq. 16 over the probe volume, in ASE sign (tension positive, Voigt xx yy zz yz xz xy):

    sigma_m = (1/V_m) sum_p B_mp (-S_p L_p u_p (x) u_p)      (forces.virial_rows).

Only the springs that touch a probe (the nonzero columns of B) enter the sums.

The bond matrix B (probes x springs, sparse) depends only on geometry and is built once,
in a reference configuration X.  The probes are material spheres: in a deformed state x
the probe's volume is V_m = J_m (4/3) pi R^3 with J_m = det F_m, and F_m is the
deformation gradient fitted over the probe's springs (least squares weighted by B_mp),

    F_m = (sum_p B_mp d_p (x) d0_p) (sum_p B_mp d0_p (x) d0_p)^-1,   d0_p = X_b - X_a, d_p = x_b - x_a.

So ``HardyProbes.stress`` is a Cauchy stress: exact for an affine deformation of the
reference, and equal to the probe virial over the reference volume (a Kirchhoff
stress) divided by J_m.  The strain is the symmetric part of F - I (small strain) or
the Green-Lagrange tensor (F^T F - I) / 2, both as Voigt rows of tensor components
(no factor 2 on the shear entries).
"""

import numba
import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from ..base.checks import finite_points, plain
from ..kernel.calculator import msm_calculator
from ..kernel.forces import VOIGT_I, VOIGT_J, virial_rows
from ..model.geometry import (
    check_cell,
    nearest_shifts,
    spring_midpoints,
    spring_vectors,
)

RADIUS_FACTOR = 1.5  # the paper's probe radius, 1.5 <L>
MEASURES = ("small", "green")


@numba.vectorize(["float64(float64, float64, float64)"], cache=True)
def _lens(R, r, d):
    """Unchecked ``lens_volume`` (R, r, d >= 0)."""
    if d >= R + r:
        return 0.0
    if d <= abs(R - r):
        return 4.0 / 3.0 * np.pi * min(R, r) ** 3
    # pi (R+r-d)^2 (d^2 + 2d(R+r) - 3(R-r)^2) / (12 d), divided through by d (d > 0 here)
    return np.pi / 12.0 * (R + r - d) ** 2 * (d + 2.0 * (R + r) - 3.0 * (R - r) ** 2 / d)


def lens_volume(R, r, d):
    """Volume of the intersection of spheres of radii R and r whose centres are d apart.

    Vectorised (numpy broadcasting): 0 when disjoint (d >= R + r), the smaller sphere's
    volume when one contains the other (d <= |R - r|), the lens volume in between.
    """
    R, r, d = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (R, r, d)))
    for name, value in (("R", R), ("r", r), ("d", d)):
        bad = ~(np.isfinite(value) & (value >= 0))
        if bad.any():
            raise ValueError(f"{name}={plain(value[bad].flat[0])} must be finite and >= 0")
    return _lens(R, r, d)


def _pairs(pairs_p2, n_nodes):
    pairs = np.asarray(pairs_p2)
    if pairs.ndim != 2 or pairs.shape[1] != 2:
        raise ValueError(f"pairs must have shape (P, 2), got {pairs.shape}")
    if pairs.size and not np.issubdtype(pairs.dtype, np.integer):
        raise ValueError(f"pairs must hold integer node indices, got dtype {pairs.dtype}")
    bad = ((pairs < 0) | (pairs >= n_nodes)).any(axis=1)
    if bad.any():
        p = int(np.flatnonzero(bad)[0])
        raise ValueError(f"spring {p} joins nodes {tuple(pairs[p].tolist())}: index out of range [0, {n_nodes})")
    return pairs.astype(np.int64)


def _radius(radius):
    radius = float(radius)
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius={plain(radius)} must be a finite positive number")
    return radius


def default_radius(lengths_p):
    """The paper's probe radius: 1.5 times the mean spring length."""
    return RADIUS_FACTOR * float(np.mean(lengths_p))


CHUNK = 1024  # probes per block of the bond-matrix build


def _periodic_box(shift_p3, cell):
    """The box lengths of a periodic table's orthorhombic cell (None for a free table)."""
    if shift_p3 is None:
        return None
    cell_33 = check_cell(cell, True)
    if np.any(cell_33 != np.diag(np.diag(cell_33))) or np.any(np.diag(cell_33) <= 0):
        raise ValueError(f"Hardy probes in a periodic cell need an orthorhombic cell, got {cell_33.tolist()}")
    return np.diag(cell_33).copy()


def bond_matrix(probes_m3, positions_n3, pairs_p2, radius, chunk=CHUNK, shift_p3=None, cell=None):
    """Bond values B_mp (Section 4) as a csr_matrix of shape (M, P), zeros not stored.

    Spring p joins nodes ``pairs_p2[p]`` at ``positions_n3`` (through the cell shifts
    ``shift_p3`` of a periodic table, in the orthorhombic ``cell``: probes then see the
    springs' nearest periodic images); its influence sphere has radius L_p / 2 at its
    midpoint.  Candidates come from KD-tree queries at ``radius`` + max L_p / 2,
    ``chunk`` probes at a time, each block's rows appended straight to the CSR arrays
    (grown in place), so the peak memory is the matrix plus one block; the result does
    not depend on ``chunk``.
    """
    probes = finite_points(probes_m3, "probes", "probe")
    positions = finite_points(positions_n3)
    pairs = _pairs(pairs_p2, len(positions))
    radius = _radius(radius)
    chunk = int(chunk)
    if chunk < 1:
        raise ValueError(f"chunk={plain(chunk)} must be a positive number of probes")
    box = _periodic_box(shift_p3, cell)
    half_p = 0.5 * np.linalg.norm(spring_vectors(positions, pairs, shift_p3, cell), axis=1)
    if np.any(half_p == 0):
        p = int(np.flatnonzero(half_p == 0)[0])
        raise ValueError(f"spring {p} joins nodes {tuple(pairs[p].tolist())} at the same position")
    shape = (len(probes), len(pairs))
    if not (len(probes) and len(pairs)):
        return sparse.csr_matrix(shape)
    midpoints_p3 = spring_midpoints(positions, pairs, shift_p3, cell)
    if box is not None:  # cKDTree's periodic metric wants points in [0, box)
        midpoints_p3, probes = np.mod(midpoints_p3, box) % box, np.mod(probes, box) % box
    midpoints = cKDTree(midpoints_p3, boxsize=box)
    del midpoints_p3
    index = np.int32 if len(pairs) < 2**31 else np.int64
    indptr = np.zeros(len(probes) + 1, np.int64)
    data, indices, nnz = np.empty(0), np.empty(0, index), 0
    for start in range(0, len(probes), chunk):
        near = cKDTree(probes[start:start + chunk], boxsize=box).sparse_distance_matrix(
            midpoints, radius + half_p.max(), output_type="ndarray")
        r = half_p[near["j"]]
        value = _lens(radius, r, near["v"]) / (4.0 / 3.0 * np.pi * r**3)
        keep = np.flatnonzero(value > 0)
        row, column, value = near["i"][keep], near["j"][keep], value[keep]
        del near, r, keep
        order = np.lexsort((column, row))
        if nnz + len(order) > len(data):  # grow in place (realloc: no second copy of the matrix)
            size = max(nnz + len(order), int(1.25 * len(data)))
            data.resize(size, refcheck=False)
            indices.resize(size, refcheck=False)
        data[nnz:nnz + len(order)] = value[order]
        indices[nnz:nnz + len(order)] = column[order]
        nnz += len(order)
        indptr[start + 1:start + 1 + min(chunk, len(probes) - start)] = np.bincount(row, minlength=min(chunk, len(probes) - start))
    data.resize(nnz, refcheck=False)
    indices.resize(nnz, refcheck=False)
    np.cumsum(indptr, out=indptr)
    return sparse.csr_matrix((data, indices, indptr.astype(index)), shape=shape)


def _outer9(a_p3, b_p3):
    return (a_p3[:, :, None] * b_p3[:, None, :]).reshape(-1, 9)


class HardyProbes:
    """Probe spheres at ``points_m3`` of one radius, with their bond matrix.

    The bond matrix is built once from ``reference_positions_n3`` and the springs
    ``pairs_p2`` (the spring order must be the calculator's; ``shift_p3`` and the
    reference ``cell`` for a periodic table, whose cell the atoms then carry).  ``radius`` defaults to
    1.5 times the mean reference spring length (the mean rest length for a network's
    own positions).  Every probe must cover springs spanning all three directions
    (else the strain fit is singular): a probe that does not raises ValueError.

    Parameters
    ----------
    points_m3 : array_like, shape (M, 3)
        Probe centres, Å.
    reference_positions_n3 : array_like, shape (N, 3)
        Node positions of the reference state the bond matrix is built in, Å.
    pairs_p2 : array_like of int, shape (P, 2)
        The springs' nodes, in the calculator's spring order.
    radius : float, optional
        Probe radius, Å (default 1.5 <L>).
    shift_p3 : array_like of int, shape (P, 3), optional
        Cell shifts of a periodic table.
    cell : array_like, shape (3, 3), optional
        The reference cell of a periodic table.

    Attributes
    ----------
    bonds : scipy.sparse.csr_matrix, shape (M, P)
        The bond values B_mp (Eq. 16): the fraction of spring p's influence sphere
        (radius L_p / 2 at its midpoint) inside probe m, in the reference state.
    radius : float
        Å.
    volume : float
        The probe volume, Å^3.
    touched_p : ndarray of int
        The springs that touch a probe (the only ones ``stress`` and ``strain`` read).

    Raises
    ------
    ValueError
        For non-finite points or positions, pairs out of range, a radius that is not
        positive, or a probe whose springs do not span three directions.
    """

    def __init__(self, points_m3, reference_positions_n3, pairs_p2, radius: float | None = None, shift_p3=None,
                 cell=None):
        self.points_m3 = finite_points(points_m3, "points", "probe")
        self.reference_positions_n3 = finite_points(reference_positions_n3, "reference positions")
        self.pairs_p2 = _pairs(pairs_p2, len(self.reference_positions_n3))
        self.shift_p3 = shift_p3
        self.d0_p3 = spring_vectors(self.reference_positions_n3, self.pairs_p2, shift_p3, cell)
        if radius is None:
            radius = default_radius(np.linalg.norm(self.d0_p3, axis=1))
        self.radius = _radius(radius)
        self.volume = 4.0 / 3.0 * np.pi * self.radius**3
        self.bonds = bond_matrix(self.points_m3, self.reference_positions_n3, self.pairs_p2, self.radius,
                                 shift_p3=shift_p3, cell=cell)
        # the springs that touch a probe (B's nonzero columns): the only ones stress and strain read
        self.touched_p = np.flatnonzero(np.bincount(self.bonds.indices, minlength=self.bonds.shape[1]))
        all_touched = self.touched_p.size == self.bonds.shape[1]  # node probes: no second copy of B
        self._bonds_t = self.bonds if all_touched else self.bonds[:, self.touched_p]
        self._pairs_t2 = self.pairs_p2[self.touched_p]
        self._shift_t3 = None if shift_p3 is None else shift_p3[self.touched_p]
        self._d0_t3 = self.d0_p3[self.touched_p]
        self.normal_m33 = (self._bonds_t @ _outer9(self._d0_t3, self._d0_t3)).reshape(-1, 3, 3)
        self._check_normal()

    def __len__(self):
        return len(self.points_m3)

    def __repr__(self):
        return f"HardyProbes({len(self)} probes, radius {self.radius:.4g}, {self.bonds.nnz} bonds)"

    def _check_normal(self):
        eig_m3 = np.linalg.eigvalsh(self.normal_m33)
        flat = ~(eig_m3[:, 0] > 1e-10 * eig_m3[:, 2])
        if flat.any():
            m = int(np.flatnonzero(flat)[0])
            count = self.bonds.indptr[m + 1] - self.bonds.indptr[m]
            raise ValueError(f"probe {m} at {self.points_m3[m].tolist()} (radius {self.radius:.4g}) covers "
                             f"{count} springs that do not span three directions; the strain fit is singular")

    def _vectors(self, positions_n3, cell=None):
        """The touched springs' vectors (T, 3) at ``positions_n3`` (and ``cell``; periodic springs
        through the nearest images of their nodes, as the calculator forms them: wrapping changes nothing)."""
        x = finite_points(positions_n3)
        if x.shape != self.reference_positions_n3.shape:
            raise ValueError(f"positions have shape {x.shape}, the reference {self.reference_positions_n3.shape}")
        shift_t3 = None if self._shift_t3 is None else nearest_shifts(x, self._pairs_t2, cell)
        return spring_vectors(x, self._pairs_t2, shift_t3, cell)

    def _fit(self, moment_m9):
        # F A = G with A symmetric  <=>  A F^T = G^T
        moment_m33 = moment_m9.reshape(-1, 3, 3)
        return np.swapaxes(np.linalg.solve(self.normal_m33, np.swapaxes(moment_m33, 1, 2)), 1, 2)

    def deformation_gradient(self, positions_n3, cell=None) -> np.ndarray:
        """Least-squares F_m (M, 3, 3) over each probe's springs, weighted by B_mp.

        Parameters
        ----------
        positions_n3 : array_like, shape (N, 3)
            Deformed node positions, Å.
        cell : array_like, shape (3, 3), optional
            The deformed cell of a periodic table.

        Returns
        -------
        ndarray, shape (M, 3, 3)
            F_m with d_p ~ F_m d0_p (dimensionless).
        """
        return self._fit(self._bonds_t @ _outer9(self._vectors(positions_n3, cell), self._d0_t3))

    def strain(self, positions_n3, measure: str = "small", cell=None) -> np.ndarray:
        """Local strain (M, 6) Voigt rows, tensor components: sym(F) - I or (F^T F - I) / 2.

        Parameters
        ----------
        positions_n3 : array_like, shape (N, 3)
            Deformed node positions, Å.
        measure : {"small", "green"}
            Small strain sym(F) - I, or the Green-Lagrange strain (F^T F - I) / 2.
        cell : array_like, shape (3, 3), optional
            The deformed cell of a periodic table.

        Returns
        -------
        ndarray, shape (M, 6)
            Voigt xx yy zz yz xz xy, tensor (not engineering) shear components.
        """
        if measure not in MEASURES:
            raise ValueError(f"measure={measure!r}; choose one of {MEASURES}")
        F = self.deformation_gradient(positions_n3, cell)
        if measure == "small":
            tensor = 0.5 * (F + np.swapaxes(F, 1, 2)) - np.eye(3)
        else:
            tensor = 0.5 * (np.einsum("mki,mkj->mij", F, F) - np.eye(3))
        return tensor[:, VOIGT_I, VOIGT_J]

    def stress(self, atoms) -> np.ndarray:
        """Hardy (Cauchy) stress (M, 6) at the probes, Eq. 16 over the deformed probe volume.

        Parameters
        ----------
        atoms : ase.Atoms
            With an MSMCalculator whose springs are those the probes were built for.

        Returns
        -------
        ndarray, shape (M, 6)
            eV/Å^3, Voigt xx yy zz yz xz xy, ASE sign (tension positive).

        Raises
        ------
        ValueError
            Without an MSMCalculator, or for another spring table.
        """
        calc = msm_calculator(atoms, "Hardy stress needs")
        if not np.array_equal(calc.springs.pairs_p2, self.pairs_p2):
            raise ValueError("the calculator's springs are not the springs these probes were built for")
        S_p, L_p = calc.spring_tensions(atoms)
        t = self.touched_p
        d_t3 = self._vectors(atoms.positions, atoms.cell.array)
        # one pass over B for both the virial and the fit of F (J = det F), touched springs only
        sums_m15 = self._bonds_t @ np.hstack([virial_rows(d_t3, S_p[t], L_p[t]), _outer9(d_t3, self._d0_t3)])
        J_m = np.linalg.det(self._fit(sums_m15[:, 6:]))
        return sums_m15[:, :6] / (self.volume * J_m)[:, None]


def node_probes(network, radius: float | None = None, inner_only: bool = False) -> "HardyProbes":
    """HardyProbes at the nodes of ``network`` (all, or the inner ones), reference = its positions.

    Parameters
    ----------
    network : Network
        Its positions are the reference state and the probe centres.
    radius : float, optional
        Probe radius, Å (default 1.5 times the mean rest length).
    inner_only : bool
        Probes at the inner nodes only.

    Returns
    -------
    HardyProbes
        M = N probes (or the number of inner nodes).
    """
    points = network.positions[network.inner] if inner_only else network.positions
    if radius is None:
        radius = default_radius(network.springs.rest_length_p)
    springs = network.springs
    return HardyProbes(points, network.positions, springs.pairs_p2, radius, springs.shift_p3, np.diag(network.box))


def hardy_stresses(atoms, radius: float | None = None) -> np.ndarray:
    """Hardy stress (N, 6) at every node of ``atoms`` in its present geometry.

    The bond matrix is built from the current positions (so J = 1); ``radius``
    defaults to 1.5 times the mean rest length of the calculator's springs.  Compare
    ``atoms.get_stresses()``: each spring's virial split half to each node, over the
    calculator's volume, which sums to ``atoms.get_stress()``.

    Parameters
    ----------
    atoms : ase.Atoms
        N nodes with an MSMCalculator.
    radius : float, optional
        Probe radius, Å.

    Returns
    -------
    ndarray, shape (N, 6)
        eV/Å^3, Voigt xx yy zz yz xz xy, ASE sign.
    """
    springs = msm_calculator(atoms, "Hardy stress needs").springs
    if radius is None:
        radius = default_radius(springs.rest_length_p)
    shift_p3 = None if not springs.periodic else nearest_shifts(atoms.positions, springs.pairs_p2, atoms.cell.array)
    return HardyProbes(atoms.positions, atoms.positions, springs.pairs_p2, radius, shift_p3,
                       atoms.cell.array).stress(atoms)


def von_mises(stress_x6) -> np.ndarray:
    """Von Mises equivalent stress of Voigt rows (..., 6), xx yy zz yz xz xy.

    Parameters
    ----------
    stress_x6 : array_like, shape (..., 6)
        Stress rows in Voigt order, any unit.

    Returns
    -------
    ndarray, shape (...)
        sqrt(((s_xx - s_yy)^2 + (s_yy - s_zz)^2 + (s_zz - s_xx)^2) / 2 + 3 (s_yz^2 + s_xz^2 + s_xy^2)),
        in the unit of the stress.

    Raises
    ------
    ValueError
        When the last axis is not of length 6.
    """
    s = np.asarray(stress_x6, dtype=np.float64)
    if s.shape[-1:] != (6,):
        raise ValueError(f"stress must have Voigt rows (..., 6), got shape {s.shape}")
    xx, yy, zz, yz, xz, xy = np.moveaxis(s, -1, 0)
    return np.sqrt(0.5 * ((xx - yy) ** 2 + (yy - zz) ** 2 + (zz - xx) ** 2) + 3.0 * (yz**2 + xz**2 + xy**2))
