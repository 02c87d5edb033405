"""Cracking by a shrinkage front: a slab bonded to a held substrate, dried (or cooled) behind a front.

The slab is a network's box, thin in z; its nodes within ``substrate`` of its lowest node are held
(the substrate; it and the springs among its nodes do not shrink).  A front crosses the slab along x:
behind it every other spring's rest length shrinks by ``strain``, ramped over ``front_width``,

    L0_p = L0_p^0 (1 - strain * clip((x_f - x_p) / front_width, 0, 1))     (x_p: its midpoint at rest)

(``shrunk_rest_lengths``).  At each of ``steps`` front positions from x = 0 to x = L + front_width
the slab is relaxed (MSMNewton from the last state), then springs break (``protocol="weakest"``:
the most loaded spring alone, relax, again while some r_p >= 1; ``"all"``: every r_p >= 1 per
relaxation); the breaks at one front position are one avalanche.  The front moves in steps, so a
spring may break above its strength: its row keeps its ratio, the result its largest
(``max_ratio``; smaller steps bring it toward 1).  Fragments (pieces off the substrate) and
loose nodes are held and named as in the grip test (``breaking``).

Cracks are counted on lines parallel to the front, x = const, in the dried part
(``crack_crossings``): the broken springs whose rest midpoints lie within a band of the line,
clustered along y (a gap wider than ``gap`` separates two cracks); the count at a lag of
``front_width`` + the slab's thickness behind the front follows the front (``counts``), and at
the end the pattern's count and mean spacing are averaged over lines through the whole dried slab.
History rows: ``control`` is the front position (Å), ``load`` the mean tension (eV/Å) of the
shrunk springs when the spring broke.  Status: "dried" (the front crossed), "budget",
"solver_failed" or "interrupted".
"""
import dataclasses

import numpy as np

from ...static.newton import ConvergenceError
from .breaking import BreakingRun
from .loading import FractureError, choice

STATUSES = ("dried", "budget", "solver_failed", "interrupted")


def shrunk_rest_lengths(rest_t, mid_x_t, front_x, strain, front_width, shrinks_t):
    """The rest lengths behind a front at ``front_x`` (module docstring), table order."""
    ramp_t = np.clip((front_x - mid_x_t) / front_width, 0.0, 1.0) * shrinks_t
    return rest_t * (1.0 - strain * ramp_t)


def crack_crossings(mid_s3, line_x, band, gap) -> np.ndarray:
    """The y positions of the cracks crossing the line x = ``line_x``: the broken springs' midpoints
    within ``band`` of it, clustered along y (gaps above ``gap``), one mean y per cluster."""
    y = np.sort(mid_s3[np.abs(mid_s3[:, 0] - line_x) <= band, 1])
    if y.size == 0:
        return y
    starts = np.concatenate([[0], np.flatnonzero(np.diff(y) > gap) + 1, [y.size]])
    return np.array([y[a:b].mean() for a, b in zip(starts[:-1], starts[1:])])


def pattern(mid_s3, lines_x, band, gap):
    """(mean crack count, mean spacing or NaN) over the lines x in ``lines_x`` (spacing: between
    neighbouring crossings of a line with at least two)."""
    counts, gaps = [], []
    for x in lines_x:
        y = crack_crossings(mid_s3, x, band, gap)
        counts.append(y.size)
        gaps.extend(np.diff(y).tolist())
    return (float(np.mean(counts)) if counts else 0.0), (float(np.mean(gaps)) if gaps else float("nan"))


@dataclasses.dataclass
class ShrinkageResult:
    """A shrinkage run's rows, its per-front-position record and end."""
    rows: list
    front_x: np.ndarray  # the front positions (Å)
    counts: np.ndarray  # cracks crossing the line a lag behind the front, per position
    breaks_x: np.ndarray  # breaks so far, per position
    tension: np.ndarray  # mean tension of the shrunk springs after the breaks, per position (eV/Å)
    status: str
    reason: str
    fragments: list
    relaxations: int
    newton_steps: int
    broken_p: np.ndarray
    max_ratio: float  # the largest load ratio at which a spring broke (1 for an infinitely slow front)

    @property
    def breaks(self) -> int:
        return int(self.broken_p.size)


class ShrinkageRun(BreakingRun):
    """A shrinkage front through a slab on a held substrate (module docstring).

    Parameters
    ----------
    atoms, springs, strengths, D
        The slab at rest (thin in z), the table, its strengths, the dispersion.
    strain : float
        The shrinkage behind the front, in (0, 0.5).
    front_width : float
        The ramp of the shrinkage behind the front (Å, > 0).
    steps : int
        Front positions from x = 0 to x = L + front_width.
    substrate : float
        Nodes less than this above the lowest node are held (Å, > 0).
    protocol : str
        "weakest" or "all".
    max_breaks, fmax, history, on_state
        As ``breaking.BreakingRun``'s.
    """

    def __init__(self, atoms, springs, strengths, D, strain, front_width, steps, substrate, protocol="weakest",
                 max_breaks=None, fmax=None, history=None, on_state=None, max_newton_steps=200):
        if not (0.0 < float(strain) < 0.5):
            raise FractureError(f"strain={strain!r}: the shrinkage must lie in (0, 0.5)")
        if not (np.isfinite(front_width) and front_width > 0):
            raise FractureError(f"front_width={front_width!r} must be a positive length (Å)")
        if int(steps) < 1:
            raise FractureError(f"steps={steps!r}: the front needs at least one position")
        z_n = atoms.positions[:, 2]
        held_n = z_n - z_n.min() < float(substrate)
        if not held_n.any() or held_n.all():
            raise FractureError(f"substrate={substrate!r} Å holds {int(held_n.sum())} of {len(atoms)} nodes: "
                                "the substrate must hold the slab's bottom, not none or all of it")
        self.protocol = choice("protocol", protocol, ("weakest", "all"))
        super().__init__(atoms, springs, strengths, D, held_n, (), max_breaks, fmax, history, on_state,
                         max_newton_steps)
        self.strain, self.front_width = float(strain), float(front_width)
        pairs = springs.pairs_p2
        self.mid_t3 = 0.5 * (self.reference_n3[pairs[:, 0]] + self.reference_n3[pairs[:, 1]])
        self.shrinks_t = ~(held_n[pairs[:, 0]] & held_n[pairs[:, 1]])
        length = float(np.ptp(self.reference_n3[:, 0]))
        self.fronts = np.linspace(self.reference_n3[:, 0].min(), self.reference_n3[:, 0].min() + length + front_width,
                                  int(steps) + 1)[1:]
        self.thickness = float(np.ptp(z_n))
        self.band = self.gap = float(np.mean(springs.rest_length_p))
        self.front = float(self.fronts[0])
        self.max_ratio = 0.0

    def level(self):
        return self.front

    def carries(self, label_n):
        return True  # the slab stays on its substrate; pieces off it are fragments

    def _tension(self):
        """The mean tension of the shrunk springs (eV/Å)."""
        S_p, _ = self.calc.spring_tensions(self.atoms)
        arrays = self.calc.arrays
        shrunk = self.mid_t3[arrays.active_table, 0] < self.front
        shrunk &= self.shrinks_t[arrays.active_table]
        return float(-S_p[shrunk].mean()) if shrunk.any() else 0.0

    def broken_midpoints(self):
        return self.mid_t3[np.asarray(self.broken, np.int64)].reshape(-1, 3)

    def count_behind(self, front_x):
        """Cracks crossing the line a lag (front width + thickness) behind ``front_x``."""
        line = front_x - self.front_width - self.thickness
        if line <= self.reference_n3[:, 0].min():
            return 0
        return int(crack_crossings(self.broken_midpoints(), line, self.band, self.gap).size)

    def final_pattern(self):
        """(mean count, mean spacing) over lines every two bands across the dried slab (``pattern``): up to
        a front width behind the front, where the run ended."""
        x0 = self.reference_n3[:, 0].min() + self.band
        x1 = min(self.reference_n3[:, 0].max() - self.band, self.front - self.front_width)
        lines = np.arange(x0, x1 + 1e-12, 2.0 * self.band)
        return pattern(self.broken_midpoints(), lines, self.band, self.gap)

    def _break_until_stable(self):
        while True:
            r_s = self.ratios()
            if r_s.size == 0 or not r_s.max() >= 1.0:
                return None
            slots = np.array([int(np.argmax(r_s))]) if self.protocol == "weakest" else np.flatnonzero(r_s >= 1.0)
            self.max_ratio = max(self.max_ratio, float(r_s[slots].max()))
            self.load = self._tension()
            self.break_slots(slots, r_s)
            if len(self.broken) >= self.max_breaks:
                return "budget"
            self.relax_free()

    def run(self) -> ShrinkageResult:
        """Move the front across; the ShrinkageResult (status in ``STATUSES``)."""
        rest_t = self.springs.rest_length_p
        status, reason = None, ""
        record = {"front_x": [], "counts": [], "breaks_x": [], "tension": []}
        try:
            self.detach(np.arange(len(self.atoms)))  # loose nodes and pieces of the slab as built
            for front in self.fronts:
                self.front = float(front)
                self.avalanche += 1
                self.calc.set_rest_lengths(shrunk_rest_lengths(rest_t, self.mid_t3[:, 0], self.front, self.strain,
                                                               self.front_width, self.shrinks_t))
                self.relax_free()
                status = self._break_until_stable()
                for key, value in (("front_x", self.front), ("counts", self.count_behind(self.front)),
                                   ("breaks_x", len(self.broken)), ("tension", self._tension())):
                    record[key].append(value)
                if self.on_state is not None:
                    self.on_state(self)
                if status == "budget":
                    reason = f"{self.max_breaks} breaks"
                    break
            else:
                status, reason = "dried", f"the front crossed the slab in {len(self.fronts)} steps"
        except ConvergenceError as error:
            status, reason = "solver_failed", str(error)
        except KeyboardInterrupt:
            status, reason = "interrupted", f"interrupted after {len(self.broken)} breaks"
        arrays = {k: np.array(v, float) for k, v in record.items()}
        return ShrinkageResult(self.rows, arrays["front_x"], arrays["counts"], arrays["breaks_x"], arrays["tension"],
                               status, reason, self.fragment_sizes, self.relaxations, self.newton_steps,
                               np.array(self.broken, np.int64), self.max_ratio)
