"""A fracture run's files: crack pattern and load curve PNGs, damage frames, broken springs for viewers.

- ``plot_crack``: the broken springs of the slab projection (x-y, all z), coloured by break
  order, over the intact network's outline; ``plot_load_curve``: load against the grip's
  displacement with the breaks marked.
- ``damage_frame``: a frame with the per-node field ``damage`` (the fraction of the node's
  springs that broke), which ``ase gui`` colours (View > Colors > By damage); frames go
  through ``base.atomic.write_frames``.
- ``write_broken_vtp``: every spring as a VTK line with ``break_order`` (0, 1, ... in break
  order; -1 intact) and ``broken`` (0 / 1) as cell data, through ``springexport.write_vtp``;
  ``write_broken_lammps`` the same as a LAMMPS data file and a dump local of the two values
  (OVITO: load the data file, then the dump with Load trajectory; docs/viewing.md).
All files are written atomically, never over an existing one unless ``overwrite``.
"""
import numpy as np

from ..base.atomic import PathLike, write_atomically
from ..kernel.calculator import MSMCalculator
from .springexport import write_lammps_bond_values, write_lammps_data, write_vtp
from .springview import result_frame


def break_order_p(n_springs, broken_p) -> np.ndarray:
    """Per spring: its place in the break order (0, 1, ...), -1 if it did not break."""
    order_p = np.full(int(n_springs), -1, dtype=np.int64)
    order_p[np.asarray(broken_p, np.int64)] = np.arange(len(broken_p))
    return order_p


def save_figure(fig, path, overwrite):
    """Write a matplotlib figure atomically in the format of ``path``'s suffix, then close it."""
    import matplotlib.pyplot as plt

    suffix = str(path).rsplit(".", 1)[-1].lower()
    write_atomically(path, lambda handle: fig.savefig(handle, format=suffix, dpi=110), overwrite=overwrite,
                     binary=True)
    plt.close(fig)
    return str(path)


def plot_crack(path: PathLike, positions_n3, pairs_p2, broken_p, title="", overwrite=False,
               xlabel="x (Å, pulled)") -> str:
    """The crack pattern: broken springs (x-y projection, a top view) coloured by break order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.scatter(positions_n3[:, 0], positions_n3[:, 1], s=1, c="0.85", lw=0)
    broken_p = np.asarray(broken_p, np.int64)
    if broken_p.size:
        segments = positions_n3[pairs_p2[broken_p]][:, :, :2]
        lines = LineCollection(segments, cmap="viridis", lw=1.2)
        lines.set_array(np.arange(broken_p.size))
        ax.add_collection(lines)
        fig.colorbar(lines, ax=ax, label="break order")
    ax.set_aspect("equal")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("y (Å)")
    ax.set_title(title)
    return save_figure(fig, path, overwrite)


def plot_load_curve(path: PathLike, control, load, break_control=(), break_load=(), xlabel="grip displacement (Å)",
                    title="", overwrite=False) -> str:
    """Load against the control variable, the breaks marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(control, load, "-", lw=1, color="C0")
    if len(break_control):
        ax.plot(break_control, break_load, ".", ms=3, color="C3", label="breaks")
        ax.legend()
    ax.set_xlabel(xlabel)
    ax.set_ylabel("load (eV/Å)")
    ax.set_title(title)
    return save_figure(fig, path, overwrite)


def damage_frame(atoms, damage_n):
    """``springview.result_frame`` of ``atoms`` with the per-node ``damage`` field."""
    return result_frame(atoms, {"damage_n": np.asarray(damage_n, float)})


def _broken_frame(atoms, springs, broken_p):
    """A frame of every spring of ``springs`` at ``atoms``' positions and its per-spring values."""
    frame = atoms.copy()
    frame.set_constraint()
    frame.calc = MSMCalculator(springs, D=0.0)
    order_p = break_order_p(len(springs), broken_p)
    return frame, {"break_order_p": order_p, "broken_p": (order_p >= 0).astype(np.int64)}


def write_broken_vtp(path: PathLike, atoms, springs, broken_p, overwrite=False) -> str:
    """Every spring of ``springs`` at ``atoms``' positions with its break order (module docstring)."""
    frame, values = _broken_frame(atoms, springs, broken_p)
    return write_vtp(path, frame, values, overwrite=overwrite)


def write_broken_lammps(data_path: PathLike, dump_path: PathLike, atoms, springs, broken_p, overwrite=False):
    """The same springs and values as a LAMMPS data file and a dump local file (columns
    ``break_order``, ``broken``); (data path, dump path)."""
    frame, values = _broken_frame(atoms, springs, broken_p)
    return (write_lammps_data(data_path, frame, overwrite=overwrite),
            write_lammps_bond_values(dump_path, frame, values, overwrite=overwrite))
