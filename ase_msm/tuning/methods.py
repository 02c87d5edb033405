"""The tunings users call (Kot 2021, Section 5).

    kl_const    Section 5.1, k L = const from Eq. 15
    kl_tune     Section 5.2, balance the forces on inner nodes under a uniform pre-strain
    ikl_tune    Section 5.3, also even out the Hardy stress at the nodes (Eqs 21-23)

Each builds the pre-strain and its terms (``terms``), runs the descent engine
(``descent``) through the shared loop ``_run`` (log, callback, stopping rules of
Section 5.2) and returns a new table with the caller's rest lengths back and a
``TuningReport``; the caller's table is never written to.
"""
import time
from dataclasses import dataclass, field

import numpy as np
from ase.parallel import world
from ase.utils import IOContext

from ..analysis.hardy import bond_matrix, default_radius
from ..analysis.measures import check_table, kl_score
from ..base.checks import check_open, plain
from ..model.material import D_RANGE
from ..model.network import inner_mask
from .descent import (
    CLAMP,
    MIN_CHANGE,
    PROGRESS,
    TARGET,
    Options,
    _Descent,
    _is_number,
    _PaperStep,
)
from .terms import EPS, ForceBalance, Prestrain, ProbeStress, _vdot, target_stress

UPDATES = ("gradient", "paper")


@dataclass
class TuningReport:
    """What a tuning did.

    ``s_kl``: the force-balance score at the start and after each iteration (Eq. 20
    for D = 0; for D != 0 the same ratio with the kernel's forces and tensions).
    ``stress_error``: per iteration, for kL-tune the relative change of the bulk mean
    virial stress under the pre-strain (0 with ``keep_modulus``); for ikL-tune the RMS
    over the probes of |sigma_err|_F / sigma0 (Eq. 21), NaN inside its closing kL stage.
    ``stop_reason``: 'target', 'slow' (max relative change < min_change, in a kL stage
    only while S_kL also falls by less than ``PROGRESS`` per iteration; or no step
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

    def summary(self) -> dict:
        """The scalars a scene report keeps: iterations, stop reason, final S_kL."""
        return dict(iterations=self.iterations, stop_reason=self.stop_reason, S_kL=self.s_kl[-1])

    def __str__(self):
        error = f", stress error {self.stress_error[-1]:.3g}" if self.stress_error else ""
        return (f"{self.name}: S_kL {self.s_kl[0]:.4g} -> {self.s_kl[-1]:.4g}{error} in "
                f"{self.iterations} iterations ({self.stop_reason}), {self.clamped} clamped, "
                f"{self.seconds:.3f} s")


def kl_const(network, material, density: str = "bulk") -> tuple:
    """Section 5.1: k_p L_p the same for all springs, scaled by Eq. 15.

    Parameters
    ----------
    network : Network
        The network (its springs' rest lengths are used).
    material : Material
        Its C sets the scale of Eq. 15.
    density : {"bulk", "body"}
        Which springs and volume enter Eq. 15 (``Network.with_stiffness``).

    Returns
    -------
    springs : SpringTable
        Stiffness k_p = c / L0_p, eV/Å^2.
    report : TuningReport
        Its S_kL (Eq. 20), stop reason "closed form".
    """
    t0 = time.perf_counter()
    springs = network.with_stiffness(material, "kL", density)
    return springs, TuningReport("kL const", [kl_score(network, springs)], stop_reason="closed form",
                                 seconds=time.perf_counter() - t0)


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
            progressing = stop_on_target and iteration and report.s_kl[-1] < (1 - PROGRESS) * report.s_kl[-2]
            if change < options.min_change and not progressing:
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
    tol_p = options.clamp * 1e-12 * descent.k_ref
    report.clamped = int(np.count_nonzero((state.k_p <= descent.lo + tol_p) | (state.k_p >= descent.hi - tol_p)))
    report.seconds = time.perf_counter() - t0
    return springs.replace(stiffness=state.k_p), report


def _prestrain(network, springs, D, options):
    """The pre-strain, its force-balance term, the Eq. 15 weights to keep and the start's
    relative change of bulk mean stress (-sum S_p L_p over bulk springs; all springs of
    a periodic table)."""
    prestrain = Prestrain(network, springs, D, options.eps)
    S0_p = prestrain.response(np.asarray(springs.stiffness_p))[1]
    bulk_p = network.bulk_springs()  # periodic: all springs
    lever_p = prestrain.L_p * bulk_p
    keep_c = _stress_weights(prestrain, lever_p) if options.keep_modulus else None
    trace0 = _vdot(S0_p, lever_p)
    shift = lambda state: _vdot(state.S_p, lever_p) / trace0 - 1.0  # noqa: E731
    return prestrain, ForceBalance(prestrain, network.inner, S0_p), keep_c, S0_p, shift


def _stress_weights(prestrain, lever_p):
    """c with c . k proportional to the bulk virial trace -sum_bulk S_p L_p of the pre-strain.

    D = 0: S_p = -k_p dL_p with dL_p L_p = eps L_p^2 / (1 + eps), so c = L_p^2 on bulk springs
    (Eq. 15's weights).  D != 0: the dispersive tensions of a spring's neighbours enter too,
    c = -T^T lever (``Prestrain.adjoint``), so keeping sum c k keeps the pre-strain's bulk stress.
    """
    if prestrain.arrays.D == 0.0:
        return prestrain.L_p * lever_p
    return -prestrain.adjoint(np.zeros_like(prestrain.positions), lever_p)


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
    end too hard softens.  Each k stays within (1 +- clamp)^(1 / (1 - |D|)) of its
    start value (``descent.clamp_box``); each iteration lowers S_kL; the loop stops at
    S_kL < ``target`` or when no k changes by more than ``min_change`` of its start value
    while S_kL falls by less than ``PROGRESS``.  ``method``: 'cg' (default) or 'descent'
    (plain steepest descent, 2-3x more iterations).  ``keep_modulus``: hold the
    pre-strain's bulk virial stress fixed (D = 0: sum k L^2 over the bulk springs, Eq. 15;
    periodic: all springs); without it the bulk modulus drops by ~7 % (docs/tuning.md).
    ``callback(iteration, springs)`` sees each new table; ``logfile``: ASE-style ('-' stdout, None silent, path or file).
    Returns (new SpringTable with the original rest lengths and ``tuned_D`` the D tuned for, TuningReport).

    Parameters
    ----------
    network : Network
        Free or periodic; its positions are the pre-strain's reference, its inner nodes balanced.
    springs : SpringTable
        The start table (not modified); the clamp is relative to it.
    material : Material, optional
        Its D is the kernel's dispersion (or give ``D``; neither: D = 0).
    D : float, optional, keyword only
        The dispersion fraction directly.
    eps : float
        The uniform pre-strain (rest lengths L / (1 + eps)).
    clamp : float
        Each k within (1 +- clamp)^(1 / (1 - |D|)) of its start value.
    target : float
        Stop at S_kL below this.
    min_change : float
        Stop when no k changes by more than this fraction of its start value (and S_kL
        stalls).
    max_iter : int
        At most this many iterations.
    keep_modulus : bool
        Hold the pre-strain's bulk virial stress (Eq. 15's sum) fixed.
    method : {"cg", "descent"}
        Conjugate gradients or steepest descent.
    logfile : str, file or None
        ASE-style log: '-' standard output, None silent, a path or a file.
    callback : callable, optional
        ``callback(iteration, springs)`` after each iteration.

    Returns
    -------
    springs : SpringTable
        The tuned table (stiffness eV/Å^2, the original rest lengths).
    report : TuningReport
        S_kL history, stress error, iterations, stop reason, seconds.

    Raises
    ------
    ValueError
        For both ``material`` and ``D``, a material that is not a Material, or a bad option value.
    """
    check_table(network, springs)
    options = Options(eps, clamp, target, min_change, max_iter, keep_modulus, method)
    D = _dispersion(material, D)
    prestrain, balance, keep_c, _, shift = _prestrain(network, springs, D, options)
    table, report = _kl_stage("kL-tune", springs, prestrain, balance, springs.stiffness_p, options, keep_c, shift,
                              logfile, callback)
    return table.replace(tuned_D=D), report


def probe_nodes(network, radius):
    """Inner nodes whose probe sphere of ``radius`` lies inside the box (periodic: every node, as
    the probes see the springs' periodic images).

    Parameters
    ----------
    network : Network
    radius : float
        Probe radius, Å.

    Returns
    -------
    ndarray of bool, shape (N,)
        The nodes that carry a probe.
    """
    if network.periodic:
        return network.inner.copy()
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
    the table records ``tuned_D`` = material.D; the report holds the histories of the stress
    and final stages, the first kL-tune in ``report.stages``.

    Parameters
    ----------
    network : Network
    springs : SpringTable
        The start table (not modified); the clamp is relative to it.
    material : Material
        Its D is the kernel's dispersion; sigma0 follows from it and ``eps``.
    eps, clamp, target, min_change, keep_modulus, method, logfile, callback
        As ``kl_tune``.
    max_iter : int
        Iterations of the stress stage.
    update : {"gradient", "paper"}
        The stress stage's update: gradient descent on the combined objective, or Eq. 23.
    force_weight : float
        Weight of the force-balance term in the gradient update.
    radius : float, optional
        Probe radius, Å (default 1.5 <L>).
    step : float
        The step t = step / b of Eq. 23 (``update="paper"``).

    Returns
    -------
    springs : SpringTable
        The tuned table (eV/Å^2).
    report : TuningReport
        The stress and final stages; the first kL-tune in ``report.stages``.

    Raises
    ------
    ValueError
        For a bad option value, or when no node carries a whole probe.
    """
    if update not in UPDATES:
        raise ValueError(f"update={update!r}; choose one of {UPDATES}")
    for name, value in (("force_weight", force_weight), ("step", step)):
        if not (_is_number(value) and value > 0):
            raise ValueError(f"{name}={plain(value)} must be a finite number > 0")
    check_table(network, springs)
    if not hasattr(material, "K"):
        raise ValueError(f"material={material!r} is not a Material; ikL-tune needs its K")
    t0 = time.perf_counter()
    options = Options(eps, clamp, target, min_change, max_iter, keep_modulus, method)
    kl_options = Options(eps, clamp, target, min_change, 1000, keep_modulus, method)
    radius = default_radius(springs.rest_length_p) if radius is None else radius
    probe_n = probe_nodes(network, radius)
    if not probe_n.any():
        raise ValueError(f"radius={plain(radius)}: no inner node has its whole probe sphere inside the box")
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
    return table.replace(tuned_D=material.D), report
