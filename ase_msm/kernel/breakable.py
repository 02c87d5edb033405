"""Springs that can be taken out: the kernel's arrays compacted in place, no table copy per break.

The broken-spring rule.  A removed (broken) spring carries no force in either pass and no
longer counts in its nodes' b_n: the dispersive share J_n / b_n of Section 3 is spread over
the surviving springs of node n, and <k L0^2>_n is their mean.  Consequence: the dispersive
pass was tuned (Eq. 15, the tuning methods) for the intact network, so a node that has lost
springs keeps the material's nu only approximately, and more so the more springs it lost
(at a crack face, nu is that of a damaged material, not of the intact one).

``ActiveSprings`` holds the arrays of ``forces.SpringArrays`` in writable buffers and shows
the kernel read-only views of their first ``n_active`` entries.  Removing a spring swaps it
with the last active one in every per-spring buffer, shrinks the views by one, keeps the
permutation ``table_p`` (slot -> table index) and its inverse ``slot_p`` (table index ->
slot, -1 once removed), and updates 1/b_n and sum k L0^2 of its two nodes: O(1) per spring,
and the backends' loops never see a removed spring.  The tests compare every pass with a
fresh ``SpringArrays`` of the reduced table.  Free (non-periodic) tables only: a periodic
table re-images its springs through the full table.

``BreakingCalculator`` is an MSMCalculator on such arrays: ``remove_springs(table_p)``
takes springs out and drops the results; every solver built on the calculator
(``static.newton.MSMNewton``, the Jacobian) then works on the survivors.
"""
import numpy as np

from .calculator import MSMCalculator
from .forces import SpringArrays

_PER_SPRING = ("a_p", "b_p", "k_p", "L0_p", "inv_L0_p")


def _view(buffer, n=None):
    view = buffer[:n] if n is not None else buffer.view()
    view.setflags(write=False)
    return view


class ActiveSprings(SpringArrays):
    """``SpringArrays`` of which springs can be removed (module docstring); arrays are in slot
    order, ``table_p[slot]`` is a slot's index in the table."""

    def __init__(self, springs, D, backend: str = "compiled"):
        if springs.periodic:
            raise ValueError("springs can be removed from free (non-periodic) tables only")
        super().__init__(springs, D, backend)
        self._buffers = {}
        for name in _PER_SPRING:  # SpringArrays' own copies: writable again, no further copy
            buffer = getattr(self, name)
            buffer.setflags(write=True)
            self._buffers[name] = buffer
        self._kl2_n = np.array(self.kl2_sum_n)
        self._inv_degree_n = self.inv_degree_n
        self._inv_degree_n.setflags(write=True)
        self.degree_n = springs.degree_n.astype(np.int64)
        P = len(springs)
        self.table_p = np.arange(P)
        self.slot_p = np.arange(P)
        self.n_active = P
        self._refresh()

    def _refresh(self):
        for name, buffer in self._buffers.items():
            setattr(self, name, _view(buffer, self.n_active))
        self.inv_degree_n = _view(self._inv_degree_n)
        self.__dict__["kl2_sum_n"] = _view(self._kl2_n)
        self.__dict__.pop("kernel_inputs", None)

    @property
    def active_table(self) -> np.ndarray:
        """The table indices of the active springs, in slot order (a view)."""
        return self.table_p[:self.n_active]

    def table_index(self, slot) -> int:
        """The table index of the spring in slot ``slot``."""
        return int(self.table_p[slot])

    def active_mask(self) -> np.ndarray:
        """True for the table's springs still active (table order)."""
        return self.slot_p >= 0

    def remove(self, table_p):
        """Take the springs ``table_p`` (table indices, each active) out of the kernel."""
        table_p = np.atleast_1d(np.asarray(table_p, dtype=np.int64))
        buffers = self._buffers
        for t in table_p.tolist():
            if not (0 <= t < self.slot_p.size) or self.slot_p[t] < 0:
                raise ValueError(f"spring {t} is not an active spring of this table")
            i, last = int(self.slot_p[t]), self.n_active - 1
            a, b = int(buffers["a_p"][i]), int(buffers["b_p"][i])
            kl2 = buffers["k_p"][i] * buffers["L0_p"][i] ** 2
            for buffer in buffers.values():
                buffer[i], buffer[last] = buffer[last], buffer[i]
            t_last = int(self.table_p[last])
            self.table_p[i], self.table_p[last] = t_last, t
            self.slot_p[t_last], self.slot_p[t] = i, -1
            self.n_active = last
            for n in (a, b):
                self.degree_n[n] -= 1
                left = self.degree_n[n]
                self._inv_degree_n[n] = 1.0 / left if left > 0 else 0.0
                self._kl2_n[n] = self._kl2_n[n] - kl2 if left > 0 else 0.0
        self._refresh()

    def set_rest_lengths(self, L0_t):
        """Rest lengths per table spring (``L0_t``, table order, > 0): the active springs take theirs,
        and sum k L0^2 of every node is summed again over its survivors (a shrinkage, a swelling)."""
        L0_t = np.asarray(L0_t, dtype=np.float64)
        if L0_t.shape != self.slot_p.shape or not (np.all(np.isfinite(L0_t)) and np.all(L0_t > 0)):
            raise ValueError(f"rest lengths must be {self.slot_p.size} finite positive numbers (got shape {L0_t.shape}, "
                             f"smallest {float(np.min(L0_t)) if L0_t.size else 'none'})")
        m = self.n_active
        buffers = self._buffers
        buffers["L0_p"][:m] = L0_t[self.table_p[:m]]
        buffers["inv_L0_p"][:m] = 1.0 / buffers["L0_p"][:m]
        kl2_p = buffers["k_p"][:m] * buffers["L0_p"][:m] ** 2
        n = self._kl2_n.size
        self._kl2_n[:] = np.bincount(buffers["a_p"][:m], kl2_p, n) + np.bincount(buffers["b_p"][:m], kl2_p, n)
        self._refresh()

    def in_table_order(self, values_p, fill=0.0) -> np.ndarray:
        """Per-slot ``values_p`` (length n_active) as a table-order array, ``fill`` at removed springs."""
        out = np.full(self.slot_p.size, fill, dtype=np.asarray(values_p).dtype)
        out[self.active_table] = values_p
        return out


class BreakingCalculator(MSMCalculator):
    """An MSMCalculator whose springs can be removed (``ActiveSprings``; the kernel module's rule).

    Parameters as MSMCalculator's (a free table).  ``set()`` of anything but ``volume`` or
    ``min_length_ratio`` after a removal raises ValueError: it would restore the springs.
    """

    @property
    def arrays(self) -> ActiveSprings:
        if self._arrays is None:
            self._arrays = ActiveSprings(self.springs, self.D, self.backend)
        return self._arrays

    def set(self, **kwargs):
        arrays = getattr(self, "_arrays", None)
        if arrays is not None and arrays.n_active < arrays.slot_p.size and set(kwargs) - {"volume", "min_length_ratio"}:
            raise ValueError(f"{sorted(kwargs)} cannot change after springs were removed; build a new calculator")
        return super().set(**kwargs)

    def remove_springs(self, table_p):
        """Remove springs (table indices) and drop the results: the next call evaluates the survivors."""
        self.arrays.remove(table_p)
        self.reset()

    def set_rest_lengths(self, L0_t):
        """Give the springs the rest lengths ``L0_t`` (table order; ``ActiveSprings.set_rest_lengths``)
        and drop the results."""
        self.arrays.set_rest_lengths(L0_t)
        self.reset()
