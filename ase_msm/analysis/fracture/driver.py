"""The quasi-static fracture driver: relax, break, relax again, until the specimen fails.

A ``Loading`` holds the ``base`` nodes fixed and moves the ``grip`` nodes rigidly along
``direction``: by a displacement u (``control="displacement"``) or so that their reaction
equals a force F (``control="force"``, u found by secant steps on relaxed states).  Each state
is relaxed by ``static.newton.MSMNewton`` warm-started from the last one (the free nodes'
displacements scaled to the new load), the springs' load ratios r_p = load_p / strength_p
(``model.strengths``) are read, and springs break (``kernel.breakable``: out of the kernel and
of their nodes' b_n):

``protocol="weakest"``  the spring of highest r_p breaks alone, the state is relaxed at the
    same control value, and again while some r_p >= 1.  When none exceeds, the next control
    value is the one at which the most loaded spring reaches its strength.
``protocol="all"``  every spring with r_p >= 1 breaks at once per relaxation.

The breaks at one control value are one *avalanche*.  The next control value is found by
linear scaling of the last solution, lambda_next = lambda / max_p r_p, as random fuse codes do
(``scaling="linear"``): exact when the response is linear in the load (a geometrically
linear problem, D any, no pre-stress: then every r_p scales with lambda), and right to
first order in the strain otherwise, so the spring that breaks there has r_p = 1 + O(strain);
should the response soften so that max r_p < 1 - ``LINEAR_SLACK`` there, it scales again
(no spring breaks more than that below its strength).
``scaling="solve"`` repeats lambda <- lambda / max r_p on relaxed states until |max r_p - 1|
< ``ratio_tolerance``, so each break is at its threshold to that tolerance.

After each break, fragments and loose nodes (``topology``) are held and their springs taken
out (rows of kind "fragment" / "loose").  The run ends with ``status``:
"separated" (no component joins the grips), "load_dropped" (the reaction fell below
``drop_fraction`` of its peak), "budget" (``max_breaks`` breaks), "solver_failed" (MSMNewton
raised; ``reason`` says why) or "interrupted" (KeyboardInterrupt: the result up to the last
completed break is returned).
"""
import numpy as np

from ...static.newton import ConvergenceError
from .breaking import BreakingRun
from .loading import CONTROLS, FractureError, FractureResult, Loading, choice  # noqa: F401  (the driver's API)
from .topology import joined

PROTOCOLS = ("weakest", "all")
SCALINGS = ("linear", "solve")
STATUSES = ("separated", "load_dropped", "budget", "solver_failed", "interrupted")
LINEAR_SLACK = 1e-3  # linear scaling scales again while the most loaded spring is this far below its strength


class FractureRun(BreakingRun):
    """One quasi-static test (module docstring) of ``atoms`` (rest positions; free body) with
    ``springs`` and ``strengths``, dispersion ``D``, under ``loading``.

    Parameters
    ----------
    atoms : ase.Atoms
        The specimen at rest (copied; its constraints are replaced by the loading's).
    springs, strengths, D, loading
        The table, its ``model.strengths.Strengths``, the dispersion, a ``Loading``.
    protocol, scaling : str
        "weakest" or "all"; "linear" or "solve".
    drop_fraction : float
        Stop once the reaction falls below this fraction of its peak (0: never).
    first_strain : float
        The probe: a first grip displacement of this fraction of the specimen's extent.
    max_breaks, fmax, history, on_state
        As ``breaking.BreakingRun``'s (the budget, MSMNewton's tolerance, the rows' file, a callback).
    """

    def __init__(self, atoms, springs, strengths, D, loading, protocol="weakest", scaling="linear", max_breaks=None,
                 drop_fraction=0.1, first_strain=1e-3, fmax=None, history=None, on_state=None,
                 ratio_tolerance=1e-6, max_newton_steps=200):
        self.protocol = choice("protocol", protocol, PROTOCOLS)
        self.scaling = choice("scaling", scaling, SCALINGS)
        if not (0.0 <= float(drop_fraction) < 1.0):
            raise FractureError(f"drop_fraction={drop_fraction!r} must lie in [0, 1)")
        super().__init__(atoms, springs, strengths, D, loading.base_n | loading.grip_n, loading.constraints,
                         max_breaks, fmax, history, on_state, max_newton_steps)
        self.loading = loading
        self.drop_fraction, self.ratio_tolerance = float(drop_fraction), float(ratio_tolerance)
        extent = np.ptp(self.reference_n3 @ loading.direction)
        self.first_u = float(first_strain) * max(extent, float(np.mean(springs.rest_length_p)))
        self.u = self.last_u = 0.0
        self.curve = [(0.0, 0.0)]  # the rest state: the load curve (and the work) start at the origin

    def relax(self, u):
        """Relax with the grip at displacement ``u`` (warm start: the last displacements scaled); the reaction."""
        x_n3 = self.atoms.positions
        scale = u / self.last_u if self.last_u > 0 else 0.0
        free_n = self.free_n()
        x_n3[free_n] = self.reference_n3[free_n] + scale * (x_n3[free_n] - self.reference_n3[free_n])
        grip = self.loading.grip_n
        x_n3[grip] = self.reference_n3[grip] + u * self.loading.direction
        self.atoms.positions = x_n3
        self.relax_free()
        self.u = self.last_u = float(u)
        f_n3 = self.calc.kernel_pass(self.atoms, springs=True).forces  # S_p, L_p too: ratios() reuses them
        self.load = float(-np.sum(f_n3[grip] @ self.loading.direction))
        self.curve.append((self.u, self.load))
        if self.on_state is not None:
            self.on_state(self)
        return self.load

    def hold_force(self, F, relaxed=True):
        """Relax at the grip displacement whose reaction is ``F``: u <- u F / load(u) from the
        relaxed state (``relaxed``) or after one relaxation at the current u; exact in one step
        for a linear response."""
        f = self.load if relaxed else self.relax(self.u)
        for _ in range(60):
            if abs(f - F) <= 1e-10 * abs(F):
                return f
            f = self.relax(self.u * F / f if f > 0 else 2.0 * self.u)
        raise ConvergenceError(f"no grip displacement found with the reaction {F:.6g} (last {f:.6g} at u = {self.u:.6g})")

    def level(self):
        """The control value applied now: u, or the force held."""
        return self.u if self.loading.control == "displacement" else self.load

    def carries(self, label_n):
        return joined(label_n, self.loading.grip_n, self.loading.base_n)

    def shortcut(self, touched_n):
        """Removing springs between held nodes makes no fragment and loosens no node, so the
        component search is skipped then while a spring still joins the grips directly."""
        arrays, grip, base = self.calc.arrays, self.loading.grip_n, self.loading.base_n
        a_p, b_p = arrays.a_p, arrays.b_p
        return bool(np.any((grip[a_p] & base[b_p]) | (base[a_p] & grip[b_p])))

    def _apply(self, level, relaxed=True):
        return self.relax(level) if self.loading.control == "displacement" else self.hold_force(level, relaxed)

    def _next_level(self, r_max):
        """Raise the load until the most loaded spring reaches its strength (module docstring)."""
        self.avalanche += 1
        self._apply(self.level() / r_max)
        for _ in range(50):
            r_max = float(self.ratios().max())
            if (self.scaling == "linear" and r_max >= 1.0 - LINEAR_SLACK) or abs(r_max - 1.0) < self.ratio_tolerance:
                break
            self._apply(self.level() / r_max)

    def _break(self, r_s, after_level):
        """Break per the protocol; False once the load path is cut."""
        if self.protocol == "weakest" or after_level:
            slots = np.array([int(np.argmax(r_s))]) if self.protocol == "weakest" else np.flatnonzero(r_s >= 1.0)
            if slots.size == 0:  # "all" after linear scaling of a slightly non-linear response
                slots = np.array([int(np.argmax(r_s))])
        else:
            slots = np.flatnonzero(r_s >= 1.0)
        return self.break_slots(slots, r_s)

    def run(self) -> FractureResult:
        """Load to failure; the FractureResult (status in ``STATUSES``)."""
        status, reason = None, ""
        try:
            if not self.detach(np.arange(len(self.atoms))):  # loose nodes and pieces of the specimen as built
                raise FractureError("the grips are not joined by springs: nothing carries the load")
            self.relax(self.first_u)
            r_s = self.ratios()
            if r_s.size == 0 or not r_s.max() > 0:
                raise FractureError("the load breaks nothing: no spring is loaded toward its strength "
                                    f"({self.strengths.criterion}, {'any sign' if self.strengths.compression else 'tension only'})")
            peak = self.load
            while status is None:
                after_level = r_s.max() < 1.0
                if after_level:
                    self._next_level(float(r_s.max()))
                    r_s = self.ratios()
                peak = max(peak, self.load)
                if not self._break(r_s, after_level):
                    status, reason = "separated", "no spring path joins the grips"
                    break
                self._apply(self.level(), relaxed=False)
                peak = max(peak, self.load)
                if len(self.broken) >= self.max_breaks:
                    status, reason = "budget", f"{self.max_breaks} breaks"
                elif self.loading.control == "displacement" and self.drop_fraction > 0 and self.load < self.drop_fraction * peak:
                    status, reason = "load_dropped", f"load {self.load:.4g} below {self.drop_fraction} of the peak {peak:.4g}"
                elif self.calc.arrays.n_active == 0:
                    status, reason = "separated", "no spring left"
                else:
                    r_s = self.ratios()
                    if r_s.size == 0:
                        status, reason = "separated", "no spring left"
        except ConvergenceError as error:
            status, reason = "solver_failed", str(error)
        except KeyboardInterrupt:
            status, reason = "interrupted", f"interrupted after {len(self.broken)} breaks"
        curve = np.array(self.curve, float).reshape(-1, 2)
        return FractureResult(self.rows, curve[:, 0], curve[:, 1], status, reason, self.fragment_sizes,
                              self.relaxations, self.newton_steps, np.array(self.broken, np.int64))
