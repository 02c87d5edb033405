"""The descent engine of the tunings: projected (conjugate) descent with exact line search.

``_Descent`` minimises Phi = 0.5 sum |r_term(k)|^2 over the stiffnesses for terms that
follow the protocol of ``terms`` (residuals affine in the pre-strain's forces and
tensions, so a line search needs one kernel call).  It steps in the relative changes
s = k / k_ref - 1, so every spring moves by a similar fraction (the paper's step
t ~ 1/b), within the +-clamp of Section 5.2.  ``_PaperStep`` is the paper's own Eq. 23
update for ikL-tune, each step followed by a kL-tune step.  ``Options`` holds and
checks the settings every tuning shares.
"""
from dataclasses import dataclass

import numpy as np

from ..base.checks import plain
from .terms import EPS, VOIGT_WEIGHT, _vdot

CLAMP = 0.5          # the largest relative change of any k (for D = 0; ``clamp_box``)
TARGET = 3e-4        # stop when S_kL falls below this ...
MIN_CHANGE = 2e-3    # ... or when no k changes by more than this fraction in an iteration
PROGRESS = 0.01      # ... while (kL stages) S_kL falls by less than this fraction per iteration
METHODS = ("cg", "descent")


def clamp_box(k_ref, clamp, D):
    """The bounds of k: (1 -+ clamp)^(1 / (1 - |D|)) k_ref, i.e. (1 -+ clamp) k_ref for D = 0.

    A spring's direct tension is the share (1 - |D|) of (Eq. 9's mu); the dispersive force
    on a node is fixed by geometry and the node means <k L0^2>, so the relative changes of k
    that balance it grow like 1 / (1 - |D|).  The box widens by that factor in ln k (k stays
    positive): within +-50 % balance is infeasible for nu = 0.4 (docs/tuning.md, "D != 0").
    """
    power = 1.0 / (1.0 - abs(D))
    return (1 - clamp) ** power * k_ref, (1 + clamp) ** power * k_ref


@dataclass
class _State:
    """One point of the descent: k, the pre-strain's forces and tensions at k, one residual
    per term (in the order of ``terms``) and a slot for a term's cached ``score``."""

    k_p: np.ndarray
    f_n3: np.ndarray
    S_p: np.ndarray
    residual: list
    score: float = None


def _dot(xs, ys):
    return sum(_vdot(x, y) for x, y in zip(xs, ys))


class _Descent:
    """Projected descent with exact line search on Phi = 0.5 sum |r_term(k)|^2.

    Variables s = k / k_ref - 1 within ``clamp_box``; springs at a bound that the
    gradient pushes outwards are held.  ``method='cg'``: Polak-Ribiere conjugate
    directions; ``'descent'``: plain steepest descent (the paper's overdamped
    relaxation).  With ``keep_c`` (L_p^2 on bulk springs) directions keep sum c k fixed
    and what clipping takes from it goes back onto the free springs.  A step is taken
    only if it lowers Phi and ``monitor(state)``: a failed conjugate step is replaced
    by a steepest-descent one, which is halved until it succeeds.
    """

    def __init__(self, prestrain, terms, k_ref, options, keep_c=None, monitor=None):
        self.prestrain, self.terms, self.k_ref, self.options = prestrain, terms, k_ref, options
        self.keep_c, self.monitor = keep_c, monitor
        self.lo, self.hi = clamp_box(k_ref, options.clamp, prestrain.arrays.D)
        self.previous = None  # (projected gradient, direction) of the last step

    def state(self, k_p, f_n3=None, S_p=None):
        if f_n3 is None:
            f_n3, S_p = self.prestrain.response(k_p)
        return _State(k_p, f_n3, S_p, [term.residual(f_n3, S_p) for term in self.terms])

    def advance(self, old):
        """The state one accepted step on, or None when no step lowers Phi and the monitor."""
        phi = _dot(old.residual, old.residual)
        bar = self.monitor(old) if self.monitor else 0.0
        steepest, conjugate = self.directions(old)
        tries = ((conjugate, 0), (steepest, 20)) if conjugate is not steepest else ((steepest, 20),)
        for d_s, halvings in tries:
            dk = self.k_ref * d_s
            fd_n3, Sd_p = self.prestrain.response(dk)
            rd = [term.linear(fd_n3, Sd_p) for term in self.terms]
            curvature = _dot(rd, rd)
            if not curvature > 0:
                return None
            alpha = -_dot(old.residual, rd) / curvature
            for _ in range(halvings + 1):
                k_p = old.k_p + alpha * dk
                if np.all((k_p >= self.lo) & (k_p <= self.hi)):  # linear in k: no kernel call
                    new = _State(k_p, old.f_n3 + alpha * fd_n3, old.S_p + alpha * Sd_p,
                                 [r + alpha * q for r, q in zip(old.residual, rd)])
                else:
                    new = self.state(self.clip(k_p))
                if _dot(new.residual, new.residual) < phi and (self.monitor is None or self.monitor(new) < bar):
                    self.previous = (steepest, d_s)
                    return new
                alpha *= 0.5
        return None

    def directions(self, state):
        """(steepest, conjugate) descent directions in s, held springs and ``keep_c`` respected."""
        y_n3, z_p = 0.0, 0.0
        for term, r in zip(self.terms, state.residual):
            y, z = term.gradient(r)
            y_n3, z_p = y_n3 + y, z_p + z
        g_s = self.k_ref * self.prestrain.adjoint(y_n3, z_p)
        k = state.k_p
        free = ~(((k <= self.lo) & (g_s > 0)) | ((k >= self.hi) & (g_s < 0)))
        steepest = self.constrain(-g_s * free, free)
        if self.options.method != "cg" or self.previous is None:
            return steepest, steepest
        p_old, d_old = self.previous
        beta = max(0.0, _vdot(steepest, steepest - p_old) / _vdot(p_old, p_old))
        conjugate = self.constrain(steepest + beta * d_old * free, free)
        return steepest, conjugate if _vdot(conjugate, steepest) > 0 else steepest

    def constrain(self, d_s, free):
        if self.keep_c is None:
            return d_s
        v = self.k_ref * self.keep_c * free
        vv = _vdot(v, v)
        return d_s - v * (_vdot(v, d_s) / vv) if vv > 0 else d_s

    def clip(self, k):
        """Clamp k; then give back to the free springs what clipping took from sum c k."""
        k_clip = np.clip(k, self.lo, self.hi)
        if self.keep_c is None:
            return k_clip
        goal = _vdot(self.keep_c, k)
        for _ in range(10):  # each pass clips fewer springs; stop when none is left free
            deficit = goal - _vdot(self.keep_c, k_clip)
            v = self.keep_c * self.k_ref * ((k_clip > self.lo) & (k_clip < self.hi))
            room = _vdot(self.keep_c, v)
            if abs(deficit) <= 1e-14 * abs(goal) or not room > 0:
                break
            k_clip = np.clip(k_clip + v * (deficit / room), self.lo, self.hi)
        return k_clip


class _PaperStep:
    """Eq. 23 with t = step / b at the probes on each spring's end nodes, then a kL-tune step.

    dk_p = -sum_ends (step / b_n) V (u (x) u : sigma_err_n) / (B_np eps L L0), eps L0 = L - L0.
    """

    def __init__(self, full, kl, stress, probe_n, step):
        self.full, self.kl, self.stress = full, kl, stress
        self.k_ref, self.lo, self.hi = full.k_ref, full.lo, full.hi
        arrays, prestrain = full.prestrain.arrays, full.prestrain
        index_n = np.full(arrays.n_nodes, -1)
        index_n[probe_n] = np.arange(np.count_nonzero(probe_n))
        self.probe_2p = np.stack([index_n[arrays.a_p], index_n[arrays.b_p]])
        self.coef_2p = np.zeros(self.probe_2p.shape)
        for end, probe_p, coef_p in zip((arrays.a_p, arrays.b_p), self.probe_2p, self.coef_2p):
            has = np.flatnonzero(probe_p >= 0)
            bond = np.asarray(stress.bonds[probe_p[has], has]).ravel()
            # Q = -L u (x) u: dividing by L^2 leaves Eq. 23's 1 / (eps L L0) = 1 / (dL L)
            coef_p[has] = (step * arrays.inv_degree_n[end[has]] * stress.volume
                           / (bond * prestrain.dL_p[has] * prestrain.L_p[has] ** 2))
        self.Qw_p6 = stress.Q_p6 * VOIGT_WEIGHT

    def state(self, k_p):
        return self.full.state(k_p)

    def advance(self, old):
        error_m6 = self.stress.error_tensor(old.residual[-1])
        dk = np.zeros_like(old.k_p)
        for probe_p, coef_p in zip(self.probe_2p, self.coef_2p):
            has = probe_p >= 0
            dk[has] += coef_p[has] * np.einsum("pc,pc->p", self.Qw_p6[has], error_m6[probe_p[has]])
        dk = self.k_ref * self.kl.constrain(dk / self.k_ref, np.ones(dk.shape, bool))
        moved = self.kl.state(self.kl.clip(old.k_p + dk))
        balanced = self.kl.advance(moved) or moved
        return self.full.state(balanced.k_p, balanced.f_n3, balanced.S_p)


@dataclass
class Options:
    eps: float = EPS
    clamp: float = CLAMP
    target: float = TARGET
    min_change: float = MIN_CHANGE
    max_iter: int = 1000
    keep_modulus: bool = True
    method: str = "cg"

    def __post_init__(self):
        for name in ("eps", "target", "min_change"):
            value = getattr(self, name)
            if not (_is_number(value) and value >= 0):
                raise ValueError(f"{name}={plain(value)} must be a finite number >= 0")
        if not self.eps > 0:
            raise ValueError(f"eps={plain(self.eps)} must be > 0")
        if not (_is_number(self.clamp) and 0 < self.clamp < 1):
            raise ValueError(f"clamp={plain(self.clamp)} must lie in (0, 1): "
                             "k stays within (1 -+ clamp)^(1 / (1 - |D|)) k_start")
        if not (isinstance(self.max_iter, (int, np.integer)) and self.max_iter >= 0):
            raise ValueError(f"max_iter={plain(self.max_iter)} must be an integer >= 0")
        if not isinstance(self.keep_modulus, (bool, np.bool_)):
            raise ValueError(f"keep_modulus={self.keep_modulus!r} must be True or False")
        if self.method not in METHODS:
            raise ValueError(f"method={self.method!r}; choose one of {METHODS}")


def _is_number(value):
    return isinstance(value, (int, float, np.integer, np.floating)) and bool(np.isfinite(value))
