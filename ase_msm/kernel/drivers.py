"""Run-time guard rails: a one-time warning when an MSMCalculator is driven by an ASE
integrator or optimizer that does not suit it.

- An ``ase.md`` integrator at D != 0: the forces are not conservative, so the total energy
  drifts at any time step (40-50 % of the kinetic energy in 100 velocity Verlet steps at
  D = 0.3, docs/ase.md).
- A line-search optimizer (``BFGSLineSearch``, ``LBFGSLineSearch``, the SciPy ones) at
  D != 0: it line-searches on an energy that is not a potential and can stall (BFGSLineSearch
  ran 2,000 steps without converging on the paper cube).
- ``BFGS`` beyond ``BFGS_MAX_NODES`` nodes: a dense 3N x 3N eigendecomposition per step
  (16 steps took 155 s at 512 nodes).

How: ``check_driver(calc, atoms)`` is called in ``MSMCalculator.calculate``; it looks at the
chain of calling frames' code objects (a few pointer reads) and inspects the frames' ``self``
only for a chain it has not seen before, so a relaxation of thousands of steps inspects its
frames once.  Each kind of warning is given once per process (``WARNED``), as an
``MSMWarning`` naming what to use instead.
"""
import sys
import warnings

BFGS_MAX_NODES = 300
DEPTH = 8  # calling frames looked at: an integrator's run -> step -> atoms.get_forces -> ... -> calculate
WARNED = set()  # the kinds already warned about in this process


class MSMWarning(UserWarning):
    """An ASE driver that does not suit an MSMCalculator (the message says what to use)."""


INSTEAD = ("use ase_msm.static.newton.MSMNewton (static equilibrium), FIRE, or "
           "LBFGS(atoms, alpha=curvature_scale(atoms)) (no line search)")


def _kind(driver, calc, atoms):
    """The warning ``driver`` (a frame's ``self``) deserves, as (kind, message), or None."""
    from ase.md.md import MolecularDynamics
    from ase.optimize import BFGS, BFGSLineSearch

    D = calc.D
    if isinstance(driver, MolecularDynamics) and D != 0:
        return "md", (f"{type(driver).__name__} drives an MSMCalculator with D = {D:.6g}: the dispersive forces are "
                      "not conservative, so the total energy drifts at any time step (docs/ase.md); for dynamics "
                      "treat the energy as a diagnostic, for equilibrium " + INSTEAD)
    line_search = isinstance(driver, BFGSLineSearch) or getattr(driver, "use_line_search", False) or \
        type(driver).__module__ == "ase.optimize.sciopt"
    if line_search and D != 0:
        return "line search", (f"{type(driver).__name__} line-searches on the energy, which is not a potential at "
                               f"D = {D:.6g} (the forces are not its gradient): it can stall; " + INSTEAD)
    if type(driver) is BFGS and len(atoms) > BFGS_MAX_NODES:
        return "bfgs", (f"BFGS on {len(atoms)} nodes diagonalises a dense {3 * len(atoms)} x {3 * len(atoms)} matrix "
                        f"every step (seconds per step beyond a few hundred nodes); " + INSTEAD)
    return None


def check_driver(calc, atoms, seen):
    """Warn once (per kind, per process) if an unsuitable ASE driver calls ``calc``.

    ``seen``: the calculator's set of calling chains already inspected (bounded: after 64
    distinct chains no more are inspected)."""
    frame = sys._getframe(2)
    chain = []
    while frame is not None and len(chain) < DEPTH:
        chain.append(frame)
        frame = frame.f_back
    key = tuple(f.f_code for f in chain)
    if key in seen or len(seen) > 64:
        return
    seen.add(key)
    for depth, frame in enumerate(chain):
        code = frame.f_code
        if not (code.co_argcount and code.co_varnames[0] == "self"):
            continue
        found = _kind(frame.f_locals.get("self"), calc, atoms)
        if found is not None and found[0] not in WARNED:
            WARNED.add(found[0])
            warnings.warn(found[1], MSMWarning, stacklevel=3 + depth)  # at the driver's line
            return
