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

    elastic_tune  a periodic network's relaxed K and nu made the material's (``elastic``:
                  the kernel's D and a common k scale, by the relaxed elastic tensor)

Three layers: ``terms`` (the pre-strain and the objective's terms, with the term
protocol), ``descent`` (the engine) and ``methods`` (what users call); their public
names are all here.  ``elastic`` calibrates the response itself instead.
"""
from ..analysis.measures import kl_score
from .calibrate import ElasticReport, elastic_tune
from .descent import CLAMP, METHODS, MIN_CHANGE, PROGRESS, TARGET, Options, clamp_box
from .methods import (
           UPDATES,
           TuningReport,
           ikl_tune,
           kl_const,
           kl_tune,
           probe_nodes,
           variants,
)
from .terms import (
           EPS,
           IDENTITY_6,
           VOIGT_WEIGHT,
           ForceBalance,
           Prestrain,
           ProbeStress,
           target_stress,
)

__all__ = ["CLAMP", "EPS", "IDENTITY_6", "METHODS", "MIN_CHANGE", "PROGRESS", "TARGET", "UPDATES", "VOIGT_WEIGHT",
           "ElasticReport", "elastic_tune", "ForceBalance", "Options", "Prestrain", "ProbeStress", "TuningReport", "clamp_box", "ikl_tune", "kl_const",
           "kl_score", "kl_tune", "probe_nodes", "target_stress", "variants"]
