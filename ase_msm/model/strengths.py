"""Per-spring strengths beside a spring table: when a spring breaks.

A spring p fails once its load ratio r_p = load_p / threshold_p reaches 1, with load_p

    criterion "strain": the strain (L_p - L0_p) / L0_p       (dimensionless, the default)
    criterion "force":  the tension -S_p carried in both passes (eV/Å; S_p < 0 pulls)

``compression=False`` (the default) breaks springs in tension only: a compressed spring has
r_p = 0.  With ``compression=True`` the load is the magnitude (|strain| or |S_p|), the same
threshold either way.  The thresholds come from a named distribution with its own seed
(``Strengths.draw``), so the same network can carry several strength disorders:

    "constant": threshold_p = value
    "uniform":  threshold_p = value (1 + width (u_p - 1/2)), u_p uniform in [0, 1), 0 <= width < 2
    "weibull":  threshold_p = value (-ln(1 - u_p))^(1/modulus), modulus > 0 (Weibull of scale value)

``todict()`` / ``fromdict()`` round-trip exactly (ase.db row data, JSON), ``save`` / ``load``
an .npz file written atomically.  Bad input raises ValueError naming the value.
"""
import json
import math

import numpy as np

from ..base.atomic import write_atomically

CRITERIA = ("strain", "force")
DISTRIBUTIONS = ("constant", "uniform", "weibull")
FORMAT = "ase_msm.strengths/1"


def _check_criterion(criterion):
    if criterion not in CRITERIA:
        raise ValueError(f"criterion={criterion!r}; choose one of {', '.join(CRITERIA)}")
    return criterion


def draw_thresholds(n_springs, value, distribution="constant", width=0.0, modulus=None, seed=0):
    """``n_springs`` thresholds of the named ``distribution`` (module docstring); seeded, reproducible.

    Parameters
    ----------
    n_springs : int
        Number of springs.
    value : float
        The characteristic strength (> 0): the constant, the uniform mean, the Weibull scale.
    distribution : str
        "constant", "uniform" or "weibull".
    width : float
        The uniform distribution's relative width, 0 <= width < 2.
    modulus : float or None
        The Weibull modulus m > 0 (needed for "weibull" only).
    seed : int
        The seed of the strengths' own random generator.
    """
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"strength value={value!r} must be a finite positive number")
    if distribution not in DISTRIBUTIONS:
        raise ValueError(f"distribution={distribution!r}; choose one of {', '.join(DISTRIBUTIONS)}")
    u_p = np.random.default_rng(int(seed)).random(int(n_springs))
    if distribution == "constant":
        return np.full(int(n_springs), value)
    if distribution == "uniform":
        width = float(width)
        if not (0.0 <= width < 2.0):
            raise ValueError(f"width={width!r} must lie in [0, 2) (thresholds stay positive)")
        return value * (1.0 + width * (u_p - 0.5))
    if modulus is None or not (math.isfinite(float(modulus)) and float(modulus) > 0):
        raise ValueError(f"modulus={modulus!r}: a Weibull distribution needs a finite modulus > 0")
    return value * (-np.log1p(-u_p)) ** (1.0 / float(modulus))


class Strengths:
    """Thresholds ``threshold_p`` (one per spring of a table, in table order) for ``criterion``
    ("strain" or "force"), breaking in tension only unless ``compression``; ``source`` records
    how they were drawn (a dict, kept in ``todict``)."""

    def __init__(self, threshold_p, criterion: str = "strain", compression: bool = False, source: dict | None = None):
        threshold_p = np.array(threshold_p, dtype=np.float64, ndmin=1)
        if threshold_p.ndim != 1:
            raise ValueError(f"threshold_p must be one number per spring, got shape {threshold_p.shape}")
        bad = ~(np.isfinite(threshold_p) & (threshold_p > 0))
        if bad.any():
            p = int(np.flatnonzero(bad)[0])
            raise ValueError(f"spring {p} has strength {float(threshold_p[p])!r}; it must be finite and > 0")
        threshold_p.setflags(write=False)
        self.threshold_p = threshold_p
        self.criterion = _check_criterion(criterion)
        self.compression = bool(compression)
        self.source = dict(source or {"distribution": "given"})

    @classmethod
    def draw(cls, springs, value, distribution="constant", width=0.0, modulus=None, seed=0, criterion="strain",
             compression=False) -> "Strengths":
        """Thresholds for every spring of ``springs`` from ``draw_thresholds`` (same parameters)."""
        threshold_p = draw_thresholds(len(springs), value, distribution, width, modulus, seed)
        source = {"distribution": distribution, "value": float(value), "width": float(width),
                      "modulus": None if modulus is None else float(modulus), "seed": int(seed)}
        return cls(threshold_p, criterion, compression, source)

    def __len__(self) -> int:
        return self.threshold_p.size

    def __repr__(self) -> str:
        side = "tension and compression" if self.compression else "tension only"
        return (f"Strengths({len(self)} springs, {self.criterion} {self.threshold_p.min():.4g}.."
                f"{self.threshold_p.max():.4g}, {side}, {self.source})")

    def check_table(self, springs):
        """ValueError unless there is one threshold per spring of ``springs``."""
        if len(springs) != len(self):
            raise ValueError(f"{len(self)} strengths for a table of {len(springs)} springs")

    def load_ratio(self, S_p, L_p, L0_p, threshold_p=None):
        """r_p = load_p / threshold_p of the module docstring (arrays in any common order;
        ``threshold_p``: the thresholds in that order, default the table's)."""
        threshold_p = self.threshold_p if threshold_p is None else threshold_p
        load_p = -S_p if self.criterion == "force" else (L_p - L0_p) / L0_p
        load_p = np.abs(load_p) if self.compression else np.maximum(load_p, 0.0)
        return load_p / threshold_p

    def todict(self) -> dict:
        return {"format": FORMAT, "threshold_p": self.threshold_p.copy(), "criterion": self.criterion,
                    "compression": self.compression, "source": dict(self.source)}

    @classmethod
    def fromdict(cls, dct: dict) -> "Strengths":
        if dct.get("format") != FORMAT:
            raise ValueError(f"not a strengths record (format {dct.get('format')!r}, expected {FORMAT!r})")
        return cls(dct["threshold_p"], dct["criterion"], bool(dct["compression"]), dict(dct["source"]))

    def save(self, path, overwrite: bool = False):
        """Write an .npz file atomically (never over an existing file unless ``overwrite``)."""
        dct = self.todict()
        source = np.array(json.dumps(dct.pop("source")))
        write_atomically(path, lambda handle: np.savez(handle, source=source, **dct), overwrite=overwrite,
                         binary=True)

    @classmethod
    def load(cls, path) -> "Strengths":
        with np.load(path, allow_pickle=False) as npz:
            source = json.loads(str(npz["source"]))
            return cls.fromdict({"format": str(npz["format"]), "threshold_p": npz["threshold_p"],
                                     "criterion": str(npz["criterion"]), "compression": bool(npz["compression"]),
                                     "source": source})

