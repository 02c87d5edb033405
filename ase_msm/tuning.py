"""Tuning the spring constants of a random network (Kot 2021, Section 5).

    kl_score    Eq. 20, the kL-score of the inner nodes
    kl_const    Section 5.1, k L = const from Eq. 15
    kl_tune     Section 5.2, balance the forces on inner nodes under a uniform pre-strain
    ikl_tune    Section 5.3, also make the Hardy stress at the nodes isotropic (Eqs 21-23)
    variants    the four variants compared in the paper's Figures 11-13

Both tunings hold the nodes at the network's positions and shorten every rest length to
L0 = L / (1 + eps), so (L - L0) / L0 = eps.  The kernel's forces and tensions are then
linear in the stiffness: f = A k.  Each iteration is a steepest-descent step on the
relative changes s = k / k_start - 1 (so every spring moves by a similar fraction: the
paper's step t ~ 1/b), with an exact line search along it, the +-clamp on s, and the
stopping rules of Section 5.2.  The returned table has the caller's rest lengths back;
the caller's table is never touched, whatever happens.
"""
import time
from dataclasses import dataclass, field

import numba
import numpy as np
from ase.parallel import world
from ase.utils import IOContext

from .forces import SpringArrays, compiled_kernel
from .material import D_RANGE

EPS = 0.01           # the pre-strain (L - L0) / L0 of Section 5.2
CLAMP = 0.5          # the largest relative change of any k
TARGET = 3e-4        # stop when S_kL falls below this ...
MIN_CHANGE = 2e-3    # ... or when no k changes by more than this fraction in an iteration
METHODS = ("cg", "descent")


@dataclass
class TuningReport:
    """What a tuning did.

    ``s_kl``: the force-balance score at the start and after each iteration (Eq. 20
    for D = 0; for D != 0 the same ratio with the kernel's forces and tensions).
    ``stress_error``: per iteration, kL-tune: the relative change of the bulk mean
    virial stress under the pre-strain (what it does to the modulus; 0 while
    ``keep_modulus``); ikL-tune: RMS over the probes of |sigma_err|_F / (3 K eps') (Eq. 21).
    ``stop_reason``: 'target', 'slow' (max relative change < min_change), 'max_iter',
    'closed form'.  ``clamped``: springs at the clamp.  ``stages``: earlier stages
    (ikL-tune: its kL-tune report).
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


def kl_score(network, springs):
    """S_kL of Eq. 20: the mean over inner nodes n of |sum_b k_b L_b| / sum_b k_b |L_b|.

    L_b is the vector from n to the other node of spring b at the network's positions;
    inner nodes without stiff springs are left out.
    """
    _check_table(network, springs)
    a_p, b_p = springs.pairs_p2.T
    n = springs.n_nodes
    d_p3 = network.positions[b_p] - network.positions[a_p]
    kd_p3 = springs.stiffness_p[:, None] * d_p3
    kl_p = springs.stiffness_p * np.linalg.norm(d_p3, axis=1)
    sum_n3 = np.stack([np.bincount(a_p, kd_p3[:, c], n) - np.bincount(b_p, kd_p3[:, c], n)
                       for c in range(3)], axis=1)
    return _balance_score(sum_n3, np.bincount(a_p, kl_p, n) + np.bincount(b_p, kl_p, n), network.inner)


def _balance_score(vector_n3, scale_n, inner_n):
    use = np.flatnonzero(inner_n & (scale_n > 0))
    if not use.size:
        raise ValueError("the network has no inner node with a stiff spring; S_kL is undefined")
    v_u3 = vector_n3[use]
    return float(np.mean(np.sqrt(np.einsum("ij,ij->i", v_u3, v_u3)) / scale_n[use]))


def kl_const(network, material, density="bulk"):
    """Section 5.1: k_p L_p the same for all springs, scaled by Eq. 15."""
    t0 = time.perf_counter()
    springs = network.with_stiffness(material, "kL", density)
    return springs, TuningReport("kL const", [kl_score(network, springs)], stop_reason="closed form",
                                 seconds=time.perf_counter() - t0)


def target_stress(material, eps=EPS):
    """Stress of the tuning's pre-strain: 3 K eps / (1 + eps) on the diagonal.

    The nodes stay put and the rest lengths shrink to L / (1 + eps): tensions k eps L0,
    lever arms L, volume unchanged.  (A network scaled by 1 + eps at fixed rest lengths
    gives 1 / (1 + eps) of this: ``scenes.uniform_expansion_theory``.)
    """
    return 3.0 * material.K * eps / (1.0 + eps)


class Prestrain:
    """The network at its positions with rest lengths L / (1 + eps): forces linear in k.

    ``response(k_p)`` gives the kernel's node forces and tensions for stiffnesses
    k_p; ``adjoint(y_n3, z_p)`` the gradient over k of <y, f(k)> + <z, S(k)>.
    """

    def __init__(self, network, springs, D, eps):
        self.positions = network.positions
        a_p, b_p = springs.pairs_p2.T
        d_p3 = self.positions[b_p] - self.positions[a_p]
        self.L_p = np.linalg.norm(d_p3, axis=1)
        self.arrays = SpringArrays(springs.replace(rest_length=self.L_p / (1.0 + eps)), D)
        self.u_p3 = d_p3 / self.L_p[:, None]
        self.dL_p = self.L_p - self.arrays.L0_p

    def response(self, k_p):
        f_n3, S_p, *_ = compiled_kernel(self.positions, self.arrays.with_stiffness(k_p))
        return f_n3, S_p

    def adjoint(self, y_n3, z_p=0.0):
        """A^T y + T^T z for f = A k, S = T k.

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
    """Residual f_n / w_n on inner nodes, w_n = sum_b |S_b| at the start (fixed weights)."""

    def __init__(self, prestrain, inner_n, S0_p, weight=1.0):
        self.inner = inner_n
        scale_n = self.scale(prestrain, S0_p)
        use = inner_n & (scale_n > 0)
        self.w_n = np.sqrt(weight) * np.divide(1.0, scale_n, out=np.zeros_like(scale_n), where=use)

    @staticmethod
    def scale(prestrain, S_p):
        a, n = np.abs(S_p), prestrain.arrays.n_nodes
        return np.bincount(prestrain.arrays.a_p, a, n) + np.bincount(prestrain.arrays.b_p, a, n)

    def residual(self, f_n3, S_p):
        return f_n3 * self.w_n[:, None]

    linear = residual

    def gradient(self, r):
        """(y, z) with grad 0.5|r|^2 = A^T y + T^T z."""
        return r * self.w_n[:, None], 0.0

    def score(self, prestrain, f_n3, S_p):
        return _balance_score(f_n3, self.scale(prestrain, S_p), self.inner)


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
            if not (isinstance(value, (int, float, np.floating)) and np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}={value!r} must be a finite number >= 0")
        if not self.eps > 0:
            raise ValueError(f"eps={self.eps!r} must be > 0")
        if not (isinstance(self.clamp, (int, float, np.floating)) and 0 < self.clamp < 1):
            raise ValueError(f"clamp={self.clamp!r} must lie in (0, 1): k stays within (1 +- clamp) k_start")
        if not (isinstance(self.max_iter, (int, np.integer)) and self.max_iter >= 0):
            raise ValueError(f"max_iter={self.max_iter!r} must be an integer >= 0")
        if not isinstance(self.keep_modulus, (bool, np.bool_)):
            raise ValueError(f"keep_modulus={self.keep_modulus!r} must be True or False")
        if self.method not in METHODS:
            raise ValueError(f"method={self.method!r}; choose one of {METHODS}")


def _check_table(network, springs):
    if springs.n_nodes != len(network):
        raise ValueError(f"spring table is for {springs.n_nodes} nodes, the network has {len(network)}")


def _dispersion(material, D):
    if material is not None and D is not None:
        raise ValueError("give material= or D=, not both")
    if material is not None:
        if not hasattr(material, "D"):
            raise ValueError(f"material={material!r} is not a Material")
        return float(material.D)
    D = 0.0 if D is None else float(D)
    if not D_RANGE[0] < D < D_RANGE[1]:
        raise ValueError(f"D={D!r} is outside the open interval {D_RANGE}")
    return D


def _dot(xs, ys):
    return sum(float(np.vdot(x, y)) for x, y in zip(xs, ys))


class _Descent:
    """Projected descent with exact line search on Phi = 0.5 sum |r_term(k)|^2.

    Variables s = k / k_ref - 1 in [-clamp, clamp]; springs at a bound that the
    gradient pushes outwards are held.  ``method='cg'``: Polak-Ribiere conjugate
    directions; ``'descent'``: plain steepest descent (the paper's overdamped
    relaxation).  With ``keep_c`` (here L_p^2 on bulk springs) directions keep sum c k
    fixed and what clipping takes from it goes back onto the free springs.  A step is
    taken only if it lowers Phi and ``monitor(f, S)``: a conjugate step that fails is
    replaced by a steepest-descent one, which is halved until it succeeds.
    """

    def __init__(self, prestrain, terms, k_ref, options, keep_c=None, monitor=None):
        self.prestrain, self.terms, self.k_ref, self.options = prestrain, terms, k_ref, options
        self.keep_c, self.monitor = keep_c, monitor
        self.lo, self.hi = (1 - options.clamp) * k_ref, (1 + options.clamp) * k_ref
        self.previous = None  # (projected gradient, direction) of the last step

    def residual(self, f_n3, S_p):
        return [term.residual(f_n3, S_p) for term in self.terms]

    def advance(self, k, f_n3, S_p):
        """(k, f, S) one accepted step on, or None when no step lowers Phi and the monitor."""
        residual = self.residual(f_n3, S_p)
        phi = _dot(residual, residual)
        bar = self.monitor(f_n3, S_p) if self.monitor else 0.0
        conjugate = self.options.method == "cg" and self.previous is not None
        for halvings in (0, 20) if conjugate else (20,):
            dk = self.k_ref * self.direction(k, residual, conjugate=halvings == 0)
            fd_n3, Sd_p = self.prestrain.response(dk)
            rd = [term.linear(fd_n3, Sd_p) for term in self.terms]
            curvature = _dot(rd, rd)
            if not curvature > 0:
                return None
            alpha = -_dot(residual, rd) / curvature
            for _ in range(halvings + 1):
                k_new = k + alpha * dk
                if np.all((k_new >= self.lo) & (k_new <= self.hi)):  # forces are linear in k
                    f_new, S_new = f_n3 + alpha * fd_n3, S_p + alpha * Sd_p
                else:
                    k_new = self.clip(k_new)
                    f_new, S_new = self.prestrain.response(k_new)
                r_new = self.residual(f_new, S_new)
                if _dot(r_new, r_new) < phi and (self.monitor is None or self.monitor(f_new, S_new) < bar):
                    return k_new, f_new, S_new
                alpha *= 0.5
        return None

    def direction(self, k, residual, conjugate):
        y_n3, z_p = 0.0, 0.0
        for term, r in zip(self.terms, residual):
            y, z = term.gradient(r)
            y_n3, z_p = y_n3 + y, z_p + z
        g_s = self.k_ref * self.prestrain.adjoint(y_n3, z_p)
        free = ~(((k <= self.lo) & (g_s > 0)) | ((k >= self.hi) & (g_s < 0)))
        p_s = d_s = self._constrain(-g_s * free, free)
        if conjugate:
            p_old, d_old = self.previous
            beta = max(0.0, np.dot(p_s, p_s - p_old) / np.dot(p_old, p_old))
            d_s = self._constrain(p_s + beta * d_old * free, free)
            if not np.dot(d_s, p_s) > 0:
                d_s = p_s
        self.previous = (p_s, d_s)
        return d_s

    def _constrain(self, d_s, free):
        if self.keep_c is None:
            return d_s
        v = self.k_ref * self.keep_c * free
        vv = np.dot(v, v)
        return d_s - v * (np.dot(v, d_s) / vv) if vv > 0 else d_s

    def clip(self, k):
        """Clamp k; then give back to the free springs what clipping took from sum c k."""
        k_clip = np.clip(k, self.lo, self.hi)
        if self.keep_c is None:
            return k_clip
        v = self.keep_c * self.k_ref * (k_clip == k)
        return np.clip(k_clip + v * (np.dot(self.keep_c, k - k_clip) / np.dot(self.keep_c, v)), self.lo, self.hi)


def _run(name, springs, k_start, descent, options, score_fn, error_fn, logfile, callback, first_iteration=0,
         stop_on_target=True):
    """The shared loop: log, callback, stopping rules; returns (table, report)."""
    t0 = time.perf_counter()
    report = TuningReport(name)
    k = np.array(k_start, dtype=np.float64)
    with IOContext() as io:
        log = io.openfile(logfile, comm=world, mode="a")
        log.write(f"{name:>8} {'iter':>5} {'S_kL':>11} {'stress err':>11} {'max dk/k':>9} {'time':>8}\n")
        f_n3, S_p = descent.prestrain.response(k)
        change = np.nan
        for iteration in range(options.max_iter + 1):
            report.s_kl.append(score_fn(f_n3, S_p))
            report.stress_error.append(error_fn(f_n3, S_p))
            log.write(f"{name:>8} {first_iteration + iteration:5d} {report.s_kl[-1]:11.4e} "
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
            stepped = descent.advance(k, f_n3, S_p)
            if stepped is None:
                report.stop_reason = "slow"
                break
            change = float(np.max(np.abs(stepped[0] - k) / descent.k_ref))
            k, f_n3, S_p = stepped
            report.iterations = iteration + 1
            if callback is not None:
                callback(first_iteration + iteration + 1, springs.replace(stiffness=k))
    report.clamped = int(np.count_nonzero(np.abs(k / descent.k_ref - 1) >= options.clamp * (1 - 1e-12)))
    report.seconds = time.perf_counter() - t0
    return springs.replace(stiffness=k), report


def kl_tune(network, springs, material=None, *, D=None, eps=EPS, clamp=CLAMP, target=TARGET,
            min_change=MIN_CHANGE, max_iter=1000, keep_modulus=True, method="cg", logfile=None,
            callback=None):
    """Section 5.2: tune k so that the forces on inner nodes balance under a uniform pre-strain.

    Rest lengths are shortened to L / (1 + eps) at the network's positions; the descent
    minimises sum over inner nodes of |f_n|^2 / w_n^2 (w_n = sum |S_b| at the start,
    f_n from ``forces.compiled_kernel`` with dispersion D from ``material`` or ``D``,
    default 0).  Its gradient over k_p is the projection of the weighted residual forces
    of p's inner end nodes on the spring direction, so a spring whose inner end is
    pulled towards its other end too hard softens.  Each k stays within
    (1 +- clamp) of its start value; the loop stops at S_kL < target or when no k
    changes by more than ``min_change`` of its start value in an iteration.
    ``keep_modulus``: keep sum k L^2 over the bulk springs (Eq. 15) unchanged, which
    would otherwise drop by ~5 % (docs/tuning.md).  ``callback(iteration, springs)``
    sees each new table; ``logfile`` is ASE-style ('-' stdout, None silent, path or
    file).  Returns (new SpringTable with the original rest lengths, TuningReport).
    """
    _check_table(network, springs)
    options = Options(eps, clamp, target, min_change, max_iter, keep_modulus, method)
    prestrain = Prestrain(network, springs, _dispersion(material, D), options.eps)
    k_ref = np.array(springs.stiffness_p, dtype=np.float64)
    f0_n3, S0_p = prestrain.response(k_ref)
    balance = ForceBalance(prestrain, network.inner, S0_p)
    bulk_p = network.bulk_springs()
    keep_c = prestrain.L_p**2 * bulk_p if keep_modulus else None
    lever_p = prestrain.L_p * bulk_p  # bulk mean stress ~ -sum S_p L_p over bulk springs
    trace0 = np.dot(S0_p, lever_p)
    score = lambda f, S: balance.score(prestrain, f, S)  # noqa: E731
    return _run("kL-tune", springs, k_ref, _Descent(prestrain, [balance], k_ref, options, keep_c, score), options,
                score,
                lambda f, S: float(np.dot(S, lever_p) / trace0) - 1.0, logfile, callback)
