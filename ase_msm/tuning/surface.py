"""surface-tune: a free body that delivers the material, its surface included.

elastic-tune makes a periodic cell's relaxed K and nu the material's with two global knobs
(the kernel's D and a common k scale).  Applied to a free body, the bulk is right and the
surface layer is not: its nodes miss the springs beyond the face, and the dispersive pass
hands each node's sum back to the springs it has, so the layer's response differs from the
bulk's (2.3 % of the Section 6 block's E missing at nu = -0.9, docs/delivers.md).
surface-tune keeps elastic-tune's D and scale for the bulk and grades k in the surface layer:

    k_p = scale * k_p,start * (1 + a * w_p),     w_p = (w_a + w_b) / 2,

w_n the node's *spring deficit*: 1 - b_n / <b>_bulk (b_n its number of springs, <b>_bulk the
periodic cell's mean), averaged over the node and its neighbours and clipped at 0.  w is
about 0.5 at a flat face, decays to 0 a cutoff or two inside, and needs no description of
the body's shape (a cylinder's or a notch's surface is found the same way).  The amplitude
``a`` is calibrated on a free slab (``SLAB``, neither the body nor its seed) by the secant
method: the slab's E, read in its middle under sliding x-holds (``analysis.uniaxial``), is
made the material's.  So the bulk's calibration is elastic-tune's, unchanged, and the slab
fixes only the one number the surface needs.

Measured (docs/delivers.md): the calibration does not transfer.  An RSA face is a dense, stiff
skin (twice the bulk's node density in its first 0.125 Å) over a soft sublayer, a cut face has
neither, and a thin slab is dominated by its skins, so one amplitude calibrated there softens the
Section 6 block by 2.4-4.4 % for nu >= -0.5 (elastic-tune alone: within 1.8 %).  The variant is kept as
the measured baseline for a depth-graded successor, not as a recommendation.

Calibrations depend on the network's statistics (min_dist, cutoff), the material's nu and
the calibration seed, not on the body: they are cached per process (``CACHE``), so a sweep
over bodies and seeds pays for each once.
"""
import time
from dataclasses import dataclass, field

import numpy as np

from ..analysis.uniaxial import middle_response, sliding_atoms
from ..model.network import random_network
from ..static.newton import MSMNewton
from .calibrate import elastic_tune
from .methods import kl_const

SLAB = (16.0, 10.0, 3.0)  # the calibration slab: free faces 3 apart (z) and 10 apart (y)
STRAIN = -0.01
CACHE = {}


@dataclass
class SurfaceReport:
    """What surface-tune found: the kernel's ``D`` and bulk k ``scale`` (elastic-tune on the
    periodic cell), the surface amplitude ``a``, the slab's E / E_set before and after
    (``slab_before``, ``slab_after``), the (a, E / E_set) of every slab evaluation in
    ``history``, the springs graded (w_p > 0) in ``graded``, and ``seconds``."""

    D: float
    scale: float
    a: float
    slab_before: float
    slab_after: float
    graded: int = 0
    history: list = field(default_factory=list)
    seconds: float = 0.0
    cached: bool = False

    def summary(self) -> dict:
        """The scalars a scene report keeps."""
        return dict(D=self.D, scale=self.scale, a=self.a, slab_before=self.slab_before, slab_after=self.slab_after,
                    graded=self.graded, slabs=len(self.history), cached=self.cached)

    def __str__(self):
        return (f"surface-tune: D {self.D:.6g}, k x {self.scale:.6g}, surface a {self.a:.4g} "
                f"(slab E/E_set {self.slab_before:.4f} -> {self.slab_after:.4f}, {len(self.history)} slabs, "
                f"{self.seconds:.1f} s)")


def spring_deficit(springs, degree_bulk):
    """w_p of the module docstring: the mean of the two nodes' smoothed spring deficits."""
    b_n = springs.degree_n.astype(np.float64)
    s_n = 1.0 - b_n / float(degree_bulk)
    a_p, b_p = springs.pairs_p2.T
    n = springs.n_nodes
    smooth_n = (s_n + np.bincount(a_p, s_n[b_p], n) + np.bincount(b_p, s_n[a_p], n)) / (1.0 + b_n)
    w_n = np.clip(smooth_n, 0.0, None)
    return 0.5 * (w_n[a_p] + w_n[b_p])


def graded(springs, scale, a, w_p):
    """The table with k_p * scale * (1 + a w_p); ValueError if a spring would go negative."""
    factor = 1.0 + a * w_p
    if np.any(factor < 0):
        raise ValueError(f"surface amplitude a={a!r} makes {int(np.sum(factor < 0))} springs negative")
    return springs.replace(stiffness=springs.stiffness_p * scale * factor)


def slab_modulus(slab, springs, D, material):
    """E / E_set of the relaxed slab, read in its middle third (``uniaxial.middle_response``)."""
    atoms = sliding_atoms(slab, springs, STRAIN, D)
    MSMNewton(atoms, logfile=None).run(fmax=1e-8, steps=200)
    return middle_response(atoms, slab.positions, slab.box)["E"] / material.E


def calibrate(material, min_dist, cutoff, seed=0, side=6.0, slab=SLAB, tol=2e-3, max_slabs=6):
    """(D, scale, a, degree_bulk, slab E before, after, history): the calibration of the module
    docstring, for networks of ``min_dist`` and ``cutoff``; cached in ``CACHE``."""
    key = (round(material.nu, 12), round(material.K, 12), round(min_dist, 6), round(cutoff, 6), seed, side, tuple(slab))
    if key in CACHE:
        return CACHE[key], True
    cell = random_network(box=(side,) * 3, min_dist=min_dist, cutoff=cutoff, seed=seed, pbc=True)
    _, bulk = elastic_tune(cell, kl_const(cell, material)[0], material)
    degree_bulk = float(cell.springs.degree_n.mean())
    body = random_network(box=slab, min_dist=min_dist, cutoff=cutoff, seed=seed)
    start = kl_const(body, material)[0]
    w_p = spring_deficit(start, degree_bulk)
    history = []

    def miss(a):
        history.append((a, slab_modulus(body, graded(start, bulk.scale, a, w_p), bulk.D, material)))
        return history[-1][1] - 1.0

    a0, f0 = 0.0, miss(0.0)
    a1 = -f0 / 0.15  # a first guess: about 15 % of E per unit a on this slab
    f1 = miss(a1)
    while abs(f1) > tol and len(history) < max_slabs and f1 != f0:
        a0, f0, a1 = a1, f1, a1 - f1 * (a1 - a0) / (f1 - f0)
        f1 = miss(a1)
    best = min(history, key=lambda h: abs(h[1] - 1.0))
    CACHE[key] = (bulk.D, bulk.scale, best[0], degree_bulk, history[0][1], best[1], history)
    return CACHE[key], False


def surface_tune(network, springs, material, *, calibration_seed: int = 0, cell_side: float = 6.0,
                 min_dist: float | None = None, slab=SLAB):
    """(table, SurfaceReport): ``springs`` (a free body's start table, kL const) with elastic-tune's
    bulk scale and the calibrated surface grading; use with ``MSMCalculator(table, D=report.D)``.

    Parameters
    ----------
    network : Network
        The free body.
    springs : SpringTable
        Its start table (Eq. 15, kL const over the bulk).
    material : Material
        The material the body must deliver.
    calibration_seed : int
        The seed of the calibration cell and slab (not the body's).
    cell_side : float
        The periodic calibration cell's edge.
    min_dist : float, optional
        The network's RSA minimum distance (default: its shortest rest length floored to
        0.01 Å; RSA puts it within a few thousandths above min_dist).
    slab : tuple of 3 floats
        The calibration slab's box.
    """
    if springs.periodic:
        raise ValueError("surface-tune is for free bodies; a periodic network has no surface (use elastic-tune)")
    t0 = time.perf_counter()
    if min_dist is None:
        min_dist = np.floor(float(springs.rest_length_p.min()) * 100 + 1e-9) / 100
    (D, scale, a, degree_bulk, before, after, history), cached = calibrate(material, float(min_dist), network.cutoff,
                                                                           calibration_seed, cell_side,
                                                                           tuple(float(v) for v in slab))
    w_p = spring_deficit(springs, degree_bulk)
    report = SurfaceReport(D=float(D), scale=float(scale), a=float(a), slab_before=float(before),
                           slab_after=float(after), graded=int(np.count_nonzero(w_p)), history=list(history),
                           seconds=time.perf_counter() - t0, cached=cached)
    return graded(springs, scale, a, w_p), report
