"""Tuning the spring constants of a random network (Kot 2021, Section 5).

    kl_const    Section 5.1, k L = const from Eq. 15
    kl_tune     Section 5.2, balance the forces on inner nodes under a uniform pre-strain
    ikl_tune    Section 5.3, also even out the Hardy stress at the nodes (Eqs 21-23)
    variants    the four variants compared in the paper's Figures 11-13

Both tunings hold the nodes at the network's positions and shorten every rest length to
L0 = L / (1 + eps), so (L - L0) / L0 = eps.  The kernel's forces and tensions are then
linear in the stiffness, f = A k, S = T k, and a tuning is a bounded linear least-squares
problem in k.  Each iteration steps along the (conjugate) steepest-descent direction of
the relative changes s = k / k_start - 1, so every spring moves by a similar fraction
(the paper's step t ~ 1/b), with an exact line search, the +-clamp on s and the stopping
rules of Section 5.2.  The returned table has the caller's rest lengths back; the
caller's table is never written to.
"""
import time
from dataclasses import dataclass, field

import numba
import numpy as np
from ase.parallel import world
from ase.utils import IOContext

from .checks import check_open
from .forces import SpringArrays, compiled_kernel, spring_virials
from .hardy import bond_matrix, default_radius
from .material import D_RANGE
from .measures import balance_score, check_table, kl_score
from .network import inner_mask

EPS = 0.01           # the pre-strain (L - L0) / L0 of Section 5.2
CLAMP = 0.5          # the largest relative change of any k
TARGET = 3e-4        # stop when S_kL falls below this ...
MIN_CHANGE = 2e-3    # ... or when no k changes by more than this fraction in an iteration
METHODS = ("cg", "descent")
UPDATES = ("gradient", "paper")
VOIGT_WEIGHT = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])  # A : B = sum_c w_c A_c B_c on Voigt rows
IDENTITY_6 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


@dataclass
class TuningReport:
    """What a tuning did.

    ``s_kl``: the force-balance score at the start and after each iteration (Eq. 20
    for D = 0; for D != 0 the same ratio with the kernel's forces and tensions).
    ``stress_error``: per iteration, for kL-tune the relative change of the bulk mean
    virial stress under the pre-strain (0 with ``keep_modulus``); for ikL-tune the RMS
    over the probes of |sigma_err|_F / sigma0 (Eq. 21), NaN inside its closing kL stage.
    ``stop_reason``: 'target', 'slow' (max relative change < min_change, or no step
    lowers the objective), 'max_iter' or 'closed form'.  ``clamped``: springs at the
    clamp.  ``stages``: earlier stages (ikL-tune: its first kL-tune).
    """

    name: str
    s_kl: list = field(default_factory=list)
    stress_error: list = field(default_factory=list)
    iterations: int = 0
    stop_reason: str = ""
    seconds: float = 0.0
    clamped: int = 0
    stages: tuple = ()

    def __str__(self):
        error = f", stress error {self.stress_error[-1]:.3g}" if self.stress_error else ""
        return (f"{self.name}: S_kL {self.s_kl[0]:.4g} -> {self.s_kl[-1]:.4g}{error} in "
                f"{self.iterations} iterations ({self.stop_reason}), {self.clamped} clamped, "
                f"{self.seconds:.3f} s")


def kl_const(network, material, density: str = "bulk") -> tuple:
    """Section 5.1: k_p L_p the same for all springs, scaled by Eq. 15."""
    t0 = time.perf_counter()
    springs = network.with_stiffness(material, "kL", density)
    return springs, TuningReport("kL const", [kl_score(network, springs)], stop_reason="closed form",
                                 seconds=time.perf_counter() - t0)


def target_stress(material, eps=EPS):
    """Stress of the tuning's pre-strain: 3 K eps / (1 + eps) on the diagonal.

    The nodes stay put and the rest lengths shrink to L / (1 + eps): tensions k eps L0,
    lever arms L, volume unchanged.  (Scaling a network by 1 + eps at fixed rest lengths
    gives 1 / (1 + eps) of this, ``measures.uniform_expansion_theory``.)
    """
    return 3.0 * material.K * eps / (1.0 + eps)


class Prestrain:
    """The network at its positions with rest lengths L / (1 + eps): forces linear in k.

    ``response(k_p)``: the kernel's node forces and tensions for stiffnesses k_p (any
    sign: search directions go through it too); ``adjoint(y_n3, z_p)``: the gradient
    over k of <y, f(k)> + <z, S(k)>.
    """

    def __init__(self, network, springs, D, eps):
        self.positions, self.cell = network.positions, network.cell
        d_p3 = springs.vectors(self.positions, self.cell)
        self.L_p = np.linalg.norm(d_p3, axis=1)
        self.arrays = SpringArrays(springs, D).replace(rest_length=self.L_p / (1.0 + eps))
        self.u_p3 = d_p3 / self.L_p[:, None]
        self.dL_p = self.L_p - self.arrays.L0_p

    def response(self, k_p):
        f_n3, S_p, *_ = compiled_kernel(self.positions, self.arrays.replace(stiffness=k_p), cell=self.cell)
        return f_n3, S_p

    def adjoint(self, y_n3, z_p=0.0):
        """A^T y + T^T z.

        <y, f> = sum_p S_p (y_b - y_a).u_p, so both reduce to T^T q.  T = M diag(-dL)
        with M = (1-|D|) I + R the kernel's redistribution, and R^T = L0^2 R L0^-2
        (pass 2 of Section 3 divides by L0 what pass 1 multiplied by it), so
        T^T q = -dL L0^2 M(q / L0^2): one more kernel call, no second force code.
        """
        L0_p = self.arrays.L0_p
        q_p = z_p + _project(np.ascontiguousarray(y_n3), self.arrays.a_p, self.arrays.b_p, self.u_p3)
        if self.arrays.D == 0.0:
            return -self.dL_p * q_p
        _, MF_p = self.response(-q_p / (L0_p**2 * self.dL_p))
        return -self.dL_p * L0_p**2 * MF_p


@numba.njit(cache=True)
def _project(y_n3, a_p, b_p, u_p3):
    """(y_b - y_a) . u_p per spring: the transpose of spreading tensions onto nodes."""
    q_p = np.empty(a_p.size)
    for p in range(a_p.size):
        a, b = a_p[p], b_p[p]
        q_p[p] = ((y_n3[b, 0] - y_n3[a, 0]) * u_p3[p, 0] + (y_n3[b, 1] - y_n3[a, 1]) * u_p3[p, 1]
                  + (y_n3[b, 2] - y_n3[a, 2]) * u_p3[p, 2])
    return q_p


class ForceBalance:
    """Residual sqrt(weight) f_n / w_n on inner nodes, w_n = sum_b |S_b| at the start."""

    def __init__(self, prestrain, inner_n, S0_p, weight=1.0):
        self.prestrain, self.inner = prestrain, inner_n
        scale_n = self.scale(S0_p)
        use = inner_n & (scale_n > 0)
        self.count = int(np.count_nonzero(use))
        self.w_n = np.sqrt(weight) * np.divide(1.0, scale_n, out=np.zeros_like(scale_n), where=use)

    def scale(self, S_p):
        a, arrays = np.abs(S_p), self.prestrain.arrays
        return np.bincount(arrays.a_p, a, arrays.n_nodes) + np.bincount(arrays.b_p, a, arrays.n_nodes)

    def linear(self, f_n3, S_p):
        return f_n3 * self.w_n[:, None]

    residual = linear

    def gradient(self, r):
        """(y, z) with grad_k 0.5 |r|^2 = A^T y + T^T z."""
        return r * self.w_n[:, None], 0.0

    def score(self, state):
        """The force-balance score of a state, computed once per state."""
        if state.score is None:
            state.score = balance_score(state.f_n3, self.scale(state.S_p), self.inner)
        return state.score


class ProbeStress:
    """Residual sqrt(weight) (sigma_m / sigma0 - I), Frobenius-weighted, at Hardy probes (Eq. 21).

    sigma_m = (1/V) sum_p B_mp S_p Q_p with Q_p = -L_p u_p (x) u_p (Eqs 16, 22).
    """

    def __init__(self, prestrain, bonds, volume, sigma0, weight=1.0):
        self.bonds = bonds
        self.volume, self.sigma0, self.weight = volume, sigma0, weight
        self.Q_p6 = spring_virials(prestrain.positions, prestrain.arrays, np.ones_like(prestrain.L_p),
                                   prestrain.L_p, prestrain.cell)
        self.root_6 = np.sqrt(weight * VOIGT_WEIGHT)

    def linear(self, f_n3, S_p):
        B = self.bonds
        sum_m6 = _bonded_sum(B.indptr, B.indices, B.data, np.ascontiguousarray(S_p), self.Q_p6)
        return sum_m6 * (self.root_6 / (self.volume * self.sigma0))

    def residual(self, f_n3, S_p):
        return self.linear(f_n3, S_p) - self.root_6 * IDENTITY_6

    def gradient(self, r):
        B = self.bonds
        weighted_m6 = np.ascontiguousarray(r * (self.root_6 / (self.volume * self.sigma0)))
        return 0.0, _bonded_adjoint(B.indptr, B.indices, B.data, weighted_m6, self.Q_p6)

    def error(self, r):
        """RMS over the probes of |sigma_err|_F / sigma0, from a residual (weight 1 / M)."""
        return float(np.sqrt(_vdot(r, r) / (self.weight * len(r))))

    def error_tensor(self, r):
        """sigma_m - sigma0 I (M, 6) from a residual."""
        return r / self.root_6 * self.sigma0


@numba.njit(cache=True)
def _bonded_sum(indptr, indices, data, S_p, Q_p6):
    """sum_p B_mp S_p Q_p per probe: B @ (S Q) in one pass over the csr bond matrix."""
    out_m6 = np.zeros((indptr.size - 1, 6))
    for m in range(indptr.size - 1):
        s0 = s1 = s2 = s3 = s4 = s5 = 0.0
        for j in range(indptr[m], indptr[m + 1]):
            p = indices[j]
            w = data[j] * S_p[p]
            s0 += w * Q_p6[p, 0]
            s1 += w * Q_p6[p, 1]
            s2 += w * Q_p6[p, 2]
            s3 += w * Q_p6[p, 3]
            s4 += w * Q_p6[p, 4]
            s5 += w * Q_p6[p, 5]
        out_m6[m, 0], out_m6[m, 1], out_m6[m, 2] = s0, s1, s2
        out_m6[m, 3], out_m6[m, 4], out_m6[m, 5] = s3, s4, s5
    return out_m6


@numba.njit(cache=True)
def _bonded_adjoint(indptr, indices, data, r_m6, Q_p6):
    """sum_m B_mp Q_p . r_m per spring: the transpose of ``_bonded_sum``."""
    out_p = np.zeros(Q_p6.shape[0])
    for m in range(indptr.size - 1):
        r0, r1, r2, r3, r4, r5 = r_m6[m, 0], r_m6[m, 1], r_m6[m, 2], r_m6[m, 3], r_m6[m, 4], r_m6[m, 5]
        for j in range(indptr[m], indptr[m + 1]):
            p = indices[j]
            out_p[p] += data[j] * (Q_p6[p, 0] * r0 + Q_p6[p, 1] * r1 + Q_p6[p, 2] * r2
                                   + Q_p6[p, 3] * r3 + Q_p6[p, 4] * r4 + Q_p6[p, 5] * r5)
    return out_p


@dataclass
class _State:
    k_p: np.ndarray
    f_n3: np.ndarray
    S_p: np.ndarray
    residual: list
    score: float = None


def _dot(xs, ys):
    return sum(_vdot(x, y) for x, y in zip(xs, ys))


def _vdot(x, y):
    """x . y without BLAS: OpenBLAS's threads spin and stall by orders of magnitude when
    the cores are shared (np.dot of 54k doubles: 4 us idle, ~5 ms on a loaded 2-core box)."""
    return float(np.einsum("i,i->", np.ravel(x), np.ravel(y)))


class _Descent:
    """Projected descent with exact line search on Phi = 0.5 sum |r_term(k)|^2.

    Variables s = k / k_ref - 1 in [-clamp, clamp]; springs at a bound that the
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
        self.lo, self.hi = (1 - options.clamp) * k_ref, (1 + options.clamp) * k_ref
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
        self.k_ref = full.k_ref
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
                raise ValueError(f"{name}={value!r} must be a finite number >= 0")
        if not self.eps > 0:
            raise ValueError(f"eps={self.eps!r} must be > 0")
        if not (_is_number(self.clamp) and 0 < self.clamp < 1):
            raise ValueError(f"clamp={self.clamp!r} must lie in (0, 1): k stays within (1 +- clamp) k_start")
        if not (isinstance(self.max_iter, (int, np.integer)) and self.max_iter >= 0):
            raise ValueError(f"max_iter={self.max_iter!r} must be an integer >= 0")
        if not isinstance(self.keep_modulus, (bool, np.bool_)):
            raise ValueError(f"keep_modulus={self.keep_modulus!r} must be True or False")
        if self.method not in METHODS:
            raise ValueError(f"method={self.method!r}; choose one of {METHODS}")


def _is_number(value):
    return isinstance(value, (int, float, np.integer, np.floating)) and bool(np.isfinite(value))


def _dispersion(material, D):
    if material is not None and D is not None:
        raise ValueError("give material= or D=, not both")
    if material is not None:
        if not hasattr(material, "D"):
            raise ValueError(f"material={material!r} is not a Material")
        return float(material.D)
    return check_open("D", 0.0 if D is None else D, D_RANGE)


def _run(name, springs, descent, k_start, options, score, error, logfile, callback, first=0,
         stop_on_target=True):
    """The shared loop: log, callback, stopping rules; returns (table, report)."""
    t0 = time.perf_counter()
    report = TuningReport(name)
    with IOContext() as io:
        log = io.openfile(logfile, comm=world, mode="a")
        log.write(f"{name:>8} {'iter':>5} {'S_kL':>11} {'stress err':>11} {'max dk/k':>9} {'time':>8}\n")
        state = descent.state(np.array(k_start, dtype=np.float64))
        change = np.nan
        for iteration in range(options.max_iter + 1):
            report.s_kl.append(score(state))
            report.stress_error.append(error(state))
            log.write(f"{name:>8} {first + iteration:5d} {report.s_kl[-1]:11.4e} "
                      f"{report.stress_error[-1]:11.4e} {change:9.2e} {time.perf_counter() - t0:8.3f}\n")
            if stop_on_target and report.s_kl[-1] < options.target:
                report.stop_reason = "target"
                break
            if change < options.min_change:
                report.stop_reason = "slow"
                break
            if iteration == options.max_iter:
                report.stop_reason = "max_iter"
                break
            new = descent.advance(state)
            if new is None:
                report.stop_reason = "slow"
                break
            change = float(np.max(np.abs(new.k_p - state.k_p) / descent.k_ref))
            state = new
            report.iterations = iteration + 1
            if callback is not None:
                callback(first + iteration + 1, springs.replace(stiffness=state.k_p))
    report.clamped = int(np.count_nonzero(np.abs(state.k_p / descent.k_ref - 1) >= options.clamp * (1 - 1e-12)))
    report.seconds = time.perf_counter() - t0
    return springs.replace(stiffness=state.k_p), report


def _prestrain(network, springs, D, options):
    """The pre-strain, its force-balance term, the Eq. 15 weights to keep and the start's
    relative change of bulk mean stress (-sum S_p L_p over bulk springs)."""
    prestrain = Prestrain(network, springs, D, options.eps)
    S0_p = prestrain.response(np.asarray(springs.stiffness_p))[1]
    bulk_p = network.bulk_springs()
    keep_c = prestrain.L_p**2 * bulk_p if options.keep_modulus else None
    lever_p = prestrain.L_p * bulk_p
    trace0 = _vdot(S0_p, lever_p)
    shift = lambda state: _vdot(state.S_p, lever_p) / trace0 - 1.0  # noqa: E731
    return prestrain, ForceBalance(prestrain, network.inner, S0_p), keep_c, S0_p, shift


def _kl_stage(name, springs, prestrain, balance, k_start, options, keep_c, error, logfile, callback, first=0):
    """kL-tune iterations from ``k_start``, clamped around ``springs``."""
    k_ref = np.array(springs.stiffness_p, dtype=np.float64)
    descent = _Descent(prestrain, [balance], k_ref, options, keep_c, monitor=balance.score)
    return _run(name, springs, descent, k_start, options, balance.score, error, logfile, callback, first)


def kl_tune(network, springs, material=None, *, D=None, eps=EPS, clamp=CLAMP, target=TARGET,
            min_change=MIN_CHANGE, max_iter=1000, keep_modulus=True, method="cg", logfile=None,
            callback=None):
    """Section 5.2: tune k so that the forces on inner nodes balance under a uniform pre-strain.

    Rest lengths are shortened to L / (1 + eps) at the network's positions and the
    descent minimises sum over inner nodes of |f_n|^2 / w_n^2 (w_n = sum |S_b| at the
    start; f_n from ``forces.compiled_kernel`` with the dispersion of ``material`` or
    ``D``, default 0).  Its gradient over k_p (D = 0) is (L - L0) (r_a - r_b) . u_p,
    r = f / w^2 on p's inner end nodes, u_p from a to b: a spring that pulls its inner
    end too hard softens.  Each k stays within (1 +- clamp) of its
    start value; each iteration lowers S_kL; the loop stops at S_kL < ``target`` or when
    no k changes by more than ``min_change`` of its start value.  ``method``: 'cg'
    (default) or 'descent' (plain steepest descent, 2-3x more iterations).
    ``keep_modulus``: hold sum k L^2 over the bulk springs (Eq. 15) fixed; without it
    the bulk modulus drops by ~7 % (docs/tuning.md).  ``callback(iteration, springs)``
    sees each new table; ``logfile``: ASE-style ('-' stdout, None silent, path or file).
    Returns (new SpringTable with the original rest lengths, TuningReport).
    """
    check_table(network, springs)
    options = Options(eps, clamp, target, min_change, max_iter, keep_modulus, method)
    prestrain, balance, keep_c, _, shift = _prestrain(network, springs, _dispersion(material, D), options)
    return _kl_stage("kL-tune", springs, prestrain, balance, springs.stiffness_p, options, keep_c, shift,
                     logfile, callback)


def probe_nodes(network, radius):
    """Inner nodes whose probe sphere of ``radius`` lies inside the box."""
    return network.inner & inner_mask(network.positions, network.box, radius)


def ikl_tune(network, springs, material, *, eps=EPS, clamp=CLAMP, target=TARGET, min_change=MIN_CHANGE,
             max_iter=10, keep_modulus=True, method="cg", update="gradient", force_weight=10.0, radius=None,
             step=1.0, logfile=None, callback=None):
    """Section 5.3: kL-tune, even out the Hardy stress at the nodes, kL-tune again.

    Probes of ``radius`` (default 1.5 <L>, ``hardy.default_radius``) sit at the inner
    nodes whose whole probe lies inside the box; sigma_err = sigma - sigma0 I (Eq. 21;
    sigma0 = ``target_stress``, the pre-strain's finite-strain value).  The stress
    stage runs ``max_iter`` iterations (or until no k changes by ``min_change``):
    ``update='gradient'`` (default) descends on force_weight mean_n |f_n / w_n|^2 +
    mean_m |sigma_err_m / sigma0|_F^2; ``update='paper'`` takes Eq. 23 steps with
    t = step / b on the probes at each spring's end nodes, each followed by one
    kL-tune step.  A final kL-tune stage restores S_kL < ``target``; it barely moves
    the stress (docs/tuning.md).  The clamp is relative to ``springs`` throughout.
    Other arguments as ``kl_tune`` (``max_iter`` there: 1000).  Returns (table, report):
    the histories of the stress and final stages, the first kL-tune in ``report.stages``.
    """
    if update not in UPDATES:
        raise ValueError(f"update={update!r}; choose one of {UPDATES}")
    for name, value in (("force_weight", force_weight), ("step", step)):
        if not (_is_number(value) and value > 0):
            raise ValueError(f"{name}={value!r} must be a finite number > 0")
    check_table(network, springs)
    if not hasattr(material, "K"):
        raise ValueError(f"material={material!r} is not a Material; ikL-tune needs its K")
    t0 = time.perf_counter()
    options = Options(eps, clamp, target, min_change, max_iter, keep_modulus, method)
    kl_options = Options(eps, clamp, target, min_change, 1000, keep_modulus, method)
    radius = default_radius(springs.rest_length_p) if radius is None else radius
    probe_n = probe_nodes(network, radius)
    if not probe_n.any():
        raise ValueError(f"radius={radius!r}: no inner node has its whole probe sphere inside the box")
    prestrain, balance, keep_c, S0_p, shift = _prestrain(network, springs, material.D, options)
    tuned, kl_report = _kl_stage("kL-tune", springs, prestrain, balance, springs.stiffness_p, kl_options, keep_c,
                                 shift, logfile, callback)
    bonds = bond_matrix(network.positions[probe_n], network.positions, springs.pairs_p2, radius,
                        shift_p3=springs.shift_p3, cell=network.cell)
    stress = ProbeStress(prestrain, bonds, 4.0 / 3.0 * np.pi * radius**3, target_stress(material, options.eps),
                         1.0 / np.count_nonzero(probe_n))
    weighted = ForceBalance(prestrain, network.inner, S0_p, force_weight / balance.count)  # a mean over nodes
    k_ref = np.array(springs.stiffness_p, dtype=np.float64)
    full = _Descent(prestrain, [weighted, stress], k_ref, options, keep_c)
    if update == "paper":
        full = _PaperStep(full, _Descent(prestrain, [balance], k_ref, options, keep_c), stress, probe_n, step)
    first = kl_report.iterations
    stressed, report = _run("ikL-tune", springs, full, tuned.stiffness_p, options, balance.score,
                            lambda state: stress.error(state.residual[-1]), logfile, callback, first=first,
                            stop_on_target=False)
    table, final = _kl_stage("ikL-tune", springs, prestrain, balance, stressed.stiffness_p, kl_options, keep_c,
                             lambda state: np.nan, logfile, callback, first=first + report.iterations)
    report.s_kl += final.s_kl[1:]
    report.stress_error += final.stress_error[1:]
    if final.iterations:  # the closing stage logs no stress error (a bond-matrix pass each); its end does
        report.stress_error[-1] = stress.error(stress.residual(*prestrain.response(table.stiffness_p)))
    report.iterations += final.iterations
    report.stop_reason, report.clamped, report.stages = final.stop_reason, final.clamped, (kl_report,)
    report.seconds = time.perf_counter() - t0
    return table, report


def variants(network, material, logfile=None) -> dict:
    """The paper's four variants {name: (springs, report)}: k const, kL const, kL-tune, ikL-tune.

    k and kL const from Eq. 15 (``Network.with_stiffness``, bulk density); both tunings
    start from kL const with the paper's defaults.
    """
    t0 = time.perf_counter()
    k_const = network.with_stiffness(material, "k")
    out = {"k const": (k_const, TuningReport("k const", [kl_score(network, k_const)], stop_reason="closed form",
                                             seconds=time.perf_counter() - t0))}
    out["kL const"] = kl_const(network, material)
    out["kL-tune"] = kl_tune(network, out["kL const"][0], material, logfile=logfile)
    out["ikL-tune"] = ikl_tune(network, out["kL const"][0], material, logfile=logfile)
    return out
