"""The stiffness variants by name: one registry for scenes, sweeps and the paper's commands.

A variant is a start rule (Eq. 15 with k or kL constant) and optionally a method that tunes
the start table: ``(network, springs, material, **options) -> (springs, report)``.  A
calibrating variant (elastic-tune) also sets the kernel's D: its report's ``D`` is the one
the calculator must use.  A new variant is one entry in ``VARIANTS``.

    k const       Eq. 15, k uniform                        (Section 5.1)
    kL const      Eq. 15, k L uniform                      (Section 5.1)
    kL-tune       force balance under a pre-strain         (Section 5.2)
    ikL-tune      also the Hardy stress at the nodes       (Section 5.3)
    elastic-tune  relaxed K and nu of a periodic network   (``calibrate``)
    surface-tune  elastic-tune's bulk, the surface layer graded on a slab (``surface``)
"""
import time
from dataclasses import dataclass
from typing import Callable

from ..analysis.measures import kl_score
from .calibrate import elastic_tune
from .methods import TuningReport, ikl_tune, kl_const, kl_tune
from .surface import surface_tune

_DESCENT_OPTIONS = ("eps", "clamp", "target", "min_change", "max_iter", "keep_modulus", "method")


@dataclass(frozen=True)
class Variant:
    """One stiffness variant.

    Attributes
    ----------
    name : str
        The name scenes and reports use (``stiffness.variant``).
    rule : str
        The start table's Eq. 15 rule: "k" (k uniform) or "kL" (k L uniform).
    method : callable or None
        ``(network, springs, material, **options) -> (springs, report)``; None: the start
        table is the variant's table.
    options : tuple of str
        The keyword options ``method`` takes from a scene's ``stiffness.options``.
    periodic : bool
        Needs a periodic network (the relaxed tensor of a cell).
    calibrates_D : bool
        The report's ``D`` is the kernel's D for this table (not the material's).
    """

    name: str
    rule: str
    method: Callable | None = None
    options: tuple = ()
    periodic: bool = False
    calibrates_D: bool = False

    def tune(self, network, springs, material, **options):
        """``method(network, springs, material, **options)`` with only this variant's options."""
        mine = {k: v for k, v in options.items() if k in self.options}
        return self.method(network, springs, material, **mine)


VARIANTS = {v.name: v for v in (
    Variant("k const", "k"),
    Variant("kL const", "kL"),
    Variant("kL-tune", "kL", kl_tune, _DESCENT_OPTIONS),
    Variant("ikL-tune", "kL", ikl_tune, _DESCENT_OPTIONS + ("update", "force_weight", "radius", "step")),
    Variant("elastic-tune", "kL", elastic_tune, ("xtol",), periodic=True, calibrates_D=True),
    Variant("surface-tune", "kL", surface_tune, ("calibration_seed", "cell_side", "min_dist", "slab"),
            calibrates_D=True),
)}
PAPER_VARIANTS = ("k const", "kL const", "kL-tune", "ikL-tune")  # Figures 11-14
OPTIONS = tuple(dict.fromkeys(o for v in VARIANTS.values() for o in v.options))  # every variant's options


def variant(name: str) -> Variant:
    """The registered variant ``name``; ValueError listing the names otherwise."""
    if name not in VARIANTS:
        raise ValueError(f"variant={name!r}; choose one of {', '.join(VARIANTS)}")
    return VARIANTS[name]


def variants(network, material, logfile=None) -> dict:
    """The paper's four variants of ``network`` for ``material``.

    Parameters
    ----------
    network : Network
        A free network (the paper's cube, say).
    material : Material
        The target material (its K sets the scale of k by Eq. 15, its D the dispersion).
    logfile : file-like, optional
        Where the tunings write their iteration lines.

    Returns
    -------
    dict
        {name: (SpringTable, report)} for k const, kL const, kL-tune and ikL-tune; k and kL
        const from Eq. 15 (bulk density), both tunings from kL const with the paper's defaults.
    """
    t0 = time.perf_counter()
    k_const = network.with_stiffness(material, VARIANTS["k const"].rule)
    out = {"k const": (k_const, TuningReport("k const", [kl_score(network, k_const)], stop_reason="closed form",
                                             seconds=time.perf_counter() - t0))}
    out["kL const"] = kl_const(network, material)
    for name in ("kL-tune", "ikL-tune"):
        out[name] = VARIANTS[name].method(network, out["kL const"][0], material, logfile=logfile)
    return out
