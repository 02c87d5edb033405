"""A fracture test's set-up and outcome: the ``Loading`` (grips, direction, control) and the
``FractureResult`` (history rows, load curve, end status) of ``driver.FractureRun``."""
import dataclasses

import numpy as np

CONTROLS = ("displacement", "force")


class FractureError(ValueError):
    """A fracture test that cannot run (a load that breaks nothing, bad settings)."""



def choice(name, value, choices):
    """``value`` if it is one of ``choices``, else a FractureError naming both."""
    if value not in choices:
        raise FractureError(f"{name}={value!r}; choose one of {', '.join(choices)}")
    return value


@dataclasses.dataclass
class Loading:
    """Hold ``base_n`` (bool mask) fixed, pull ``grip_n`` rigidly along ``direction`` under ``control``."""
    base_n: np.ndarray
    grip_n: np.ndarray
    direction: np.ndarray
    control: str = "displacement"
    constraints: list = dataclasses.field(default_factory=list)  # more ase constraints (FixedLine, ...)

    def __post_init__(self):
        self.base_n, self.grip_n = np.asarray(self.base_n, bool), np.asarray(self.grip_n, bool)
        if not self.base_n.any() or not self.grip_n.any():
            raise FractureError("a loading needs at least one base node and one grip node")
        if (self.base_n & self.grip_n).any():
            raise FractureError(f"node {int(np.flatnonzero(self.base_n & self.grip_n)[0])} is in both base and grip")
        e = np.asarray(self.direction, float).reshape(3)
        if not (np.isfinite(e).all() and np.linalg.norm(e) > 0):
            raise FractureError(f"direction={e.tolist()} must be a finite non-zero vector")
        self.direction = e / np.linalg.norm(e)
        choice("control", self.control, CONTROLS)


@dataclasses.dataclass
class FractureResult:
    """A run's history rows, load curve (control, load) and end."""
    rows: list
    control: np.ndarray
    load: np.ndarray
    status: str
    reason: str
    fragments: list
    relaxations: int
    newton_steps: int
    broken_p: np.ndarray  # table indices of the broken springs, in break order

    @property
    def breaks(self) -> int:
        return int(self.broken_p.size)

    @property
    def peak(self) -> tuple[float, float]:
        """(peak load, its control value)."""
        if self.load.size == 0:
            return 0.0, 0.0
        i = int(np.argmax(self.load))
        return float(self.load[i]), float(self.control[i])

    def work(self, displacement_n=None) -> float:
        """The work of the grip, the integral of load d u along the curve (trapezoids), eV."""
        u = self.control if displacement_n is None else displacement_n
        return float(np.sum(0.5 * (self.load[1:] + self.load[:-1]) * np.diff(u)))

    def avalanche_sizes(self) -> np.ndarray:
        """Breaks per avalanche (avalanches with at least one break)."""
        ids = np.array([r["avalanche"] for r in self.rows if r["kind"] == "break"], dtype=np.int64)
        return np.bincount(ids)[np.unique(ids)] if ids.size else ids
