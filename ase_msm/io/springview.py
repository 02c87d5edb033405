"""Seeing the springs: per-spring force parts (Section 3, Figure 3) and per-node fields.

The scalar force of spring p (forces.compiled_kernel's S_p, negative when it pulls its
nodes together, positive when it pushes them apart) splits into the two parts of the
two-pass algorithm,

    direct_p     = (1 - |D|) F_p,                F_p = -k_p (L_p - L0_p)
    dispersive_p = (J_a / b_a + J_b / b_b) / L0_p
    total_p      = direct_p + dispersive_p = S_p,

read from one call of the kernel with the calculator's own arrays.  Figure 3 of the paper
draws them for a slab of springs, red where the force is expansive (S > 0, the spring
pushes), blue where compressive (S < 0, it pulls).  ``plot_force_parts`` draws that,
``plot_spring_slab`` any per-spring value; ``write_spring_midpoints`` and
``write_node_extxyz`` write extxyz files whose per-atom arrays are scalars, the only
arrays ase gui can colour by.
"""
import os
from collections.abc import Mapping, Sequence

import numpy as np
from ase import Atoms
from ase.calculators.singlepoint import SinglePointCalculator

from ..analysis.hardy import von_mises
from ..base.atomic import PathLike, check_fresh, write_atomically, write_frames
from ..base.checks import finite_points, plain
from ..kernel.calculator import msm_calculator
from ..kernel.forces import VOIGT_I, VOIGT_J

PARTS = ("total_p", "direct_p", "dispersive_p")
TITLES = {"total_p": "total", "direct_p": "direct", "dispersive_p": "dispersive"}
Slab = float | tuple[float, float] | None
VOIGT_NAMES = tuple("xyz"[i] + "xyz"[j] for i, j in zip(VOIGT_I, VOIGT_J))  # xx yy zz yz xz xy


def _kernel(atoms):
    """The attached calculator's pass at ``atoms`` (its cached one if current): (calc, S_p, L_p, J_n),
    copies, so the returned values never change with the calculator's cache."""
    calc = msm_calculator(atoms, "spring forces need")
    last = calc.kernel_pass(atoms)
    return calc, last.S_p.copy(), last.L_p.copy(), last.J_n.copy()


def _parts(arrays, S_p, L_p, J_n):
    direct_p = (1.0 - abs(arrays.D)) * (-arrays.k_p * (L_p - arrays.L0_p))
    share_n = J_n * arrays.inv_degree_n
    dispersive_p = (share_n[arrays.a_p] + share_n[arrays.b_p]) * arrays.inv_L0_p
    return dict(total_p=S_p, direct_p=direct_p, dispersive_p=dispersive_p)


def spring_force_parts(atoms: Atoms) -> dict[str, np.ndarray]:
    """Scalar force of every spring at ``atoms`` (eV/Å), split as in Section 3.

    Returns dict(total_p, direct_p, dispersive_p), each (P,) in the calculator's spring
    order; total_p is the kernel's S_p and equals direct_p + dispersive_p (to rounding).
    Negative: the spring pulls its nodes together; positive: it pushes them apart.
    """
    calc, S_p, L_p, J_n = _kernel(atoms)
    return _parts(calc.arrays, S_p, L_p, J_n)


def spring_values(atoms: Atoms) -> dict[str, np.ndarray]:
    """The force parts plus strain_p = L_p / L0_p - 1, stiffness_p (eV/Å²) and length_p (Å)."""
    calc, S_p, L_p, J_n = _kernel(atoms)
    values = _parts(calc.arrays, S_p, L_p, J_n)
    values.update(strain_p=L_p * calc.arrays.inv_L0_p - 1.0, stiffness_p=calc.arrays.k_p.copy(), length_p=L_p)
    return values


def _per_spring(name, values_p, count):
    values_p = np.asarray(values_p, dtype=np.float64)
    if values_p.shape != (count,):
        raise ValueError(f"{name} has shape {values_p.shape}; expected one value per spring, ({count},)")
    if not np.isfinite(values_p).all():
        raise ValueError(f"{name} has a non-finite value at spring {int(np.flatnonzero(~np.isfinite(values_p))[0])}")
    return values_p


def slab_springs(atoms: Atoms, axis: int = 2, slab: float | tuple[float, float] | None = None) -> np.ndarray:
    """Bool mask of the springs whose midpoints lie in a slab normal to ``axis``.

    ``slab``: (lo, hi) in Å, or a thickness centred on the middle of the nodes along
    ``axis``; default one mean rest length.
    """
    calc = msm_calculator(atoms, "spring forces need")
    if axis not in (0, 1, 2):
        raise ValueError(f"axis={axis!r}; choose 0, 1 or 2 (x, y, z)")
    x = finite_points(atoms.positions)
    mid_p = calc.springs.midpoints(x, calc.spring_cell(atoms))[:, axis]
    if slab is None:
        slab = float(np.mean(calc.arrays.L0_p))
    if np.ndim(slab) == 0:
        thickness = float(slab)
        if not (np.isfinite(thickness) and thickness > 0):
            raise ValueError(f"slab={plain(slab)}: a thickness must be finite and positive")
        centre = 0.5 * (x[:, axis].min() + x[:, axis].max())
        lo, hi = centre - thickness / 2, centre + thickness / 2
    else:
        lo, hi = (float(v) for v in slab)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"slab={plain(slab)}: need finite lo < hi")
    select_p = (mid_p >= lo) & (mid_p <= hi)
    if not select_p.any():
        raise ValueError(f"no spring has its midpoint in the slab {lo:.4g} <= {'xyz'[axis]} <= {hi:.4g}")
    return select_p


def _draw(rows, path, axis, slab, titles, label, vmax, overwrite, cmap="coolwarm", dpi=110):
    """Panels of slab springs, one colour scale and colourbar per row.

    ``rows``: a list of (atoms, [values_p per column], row label).  A row's scale is
    symmetric, +-``vmax`` or (default) the 99th percentile of |value| over its panels, so
    a few extreme springs at the frozen borders do not wash out the rest.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    check_fresh(path, overwrite)
    if axis not in (0, 1, 2):
        raise ValueError(f"axis={axis!r}; choose 0, 1 or 2 (x, y, z)")
    u, v = [c for c in range(3) if c != axis]
    drawn = []  # everything checked before a figure exists
    for atoms, columns, row_label in rows:
        calc = msm_calculator(atoms, "spring forces need")
        select_p = slab_springs(atoms, axis, slab)
        x = atoms.positions
        segments = np.stack([x[calc.arrays.a_p[select_p]][:, [u, v]], x[calc.arrays.b_p[select_p]][:, [u, v]]], axis=1)
        values = [_per_spring(title or "values_p", c, len(select_p))[select_p] for title, c in zip(titles, columns)]
        top = float(np.percentile(np.abs(np.concatenate(values)), 99)) if vmax is None else float(vmax)
        drawn.append((segments, values, row_label, Normalize(-top, top) if top > 0 else Normalize(-1.0, 1.0)))
    n_rows, n_cols = len(rows), len(titles)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(3.3 * n_cols + 1.2, 3.4 * n_rows), squeeze=False,
                             sharex=True, sharey=True, layout="constrained")
    for r, (segments, values, row_label, norm) in enumerate(drawn):
        for c, vals in enumerate(values):
            ax = axes[r, c]
            order = np.argsort(np.abs(vals))  # strongest springs drawn last, on top
            weight = np.clip(np.abs(vals[order]) / norm.vmax, 0.0, 1.0)
            ax.add_collection(LineCollection(segments[order], array=vals[order], cmap=cmap, norm=norm,
                                             linewidths=0.3 + 1.7 * weight, capstyle="round"))
            ax.autoscale_view()
            ax.set_aspect("equal")
            ax.set_facecolor("0.35")
            if r == 0 or not row_label:  # the column's title on top; each row's label on its left
                ax.set_title(titles[c] or row_label)
            if r == n_rows - 1:
                ax.set_xlabel(f"{'xyz'[u]} (Å)")
            if c == 0:
                ax.set_ylabel(f"{row_label}\n{'xyz'[v]} (Å)" if row_label else f"{'xyz'[v]} (Å)", fontsize=9)
        bar = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes[r, :], shrink=0.9, extend="both")
        bar.set_label(label)
    try:
        return write_atomically(path, lambda handle: fig.savefig(handle, format=_format(path), dpi=dpi),
                                overwrite=overwrite, binary=True)
    finally:
        plt.close(fig)


def _format(path):
    ext = os.path.splitext(os.fspath(path))[1].lstrip(".").lower()
    if ext not in ("png", "pdf", "svg"):
        raise ValueError(f"{path}: choose a .png, .pdf or .svg file name")
    return ext


def plot_spring_slab(atoms: Atoms, values_p: np.ndarray, path: PathLike, axis: int = 2, slab: Slab = None,
                     title: str = "", label: str = "value", vmax: float | None = None, cmap: str = "coolwarm",
                     dpi: int = 110, overwrite: bool = False) -> str:
    """Draw the springs of a slab (see ``slab_springs``) coloured by ``values_p`` (P,) to ``path``.

    The springs are line segments in the current positions, projected on the two axes
    other than ``axis``; the colour scale is symmetric about 0 (``vmax``: its end, default
    the 99th percentile of |value| drawn; beyond it the colours saturate).  Written atomically; an existing file raises
    FileExistsError unless ``overwrite``.
    """
    _format(path)
    return _draw([(atoms, [values_p], "")], path, axis, slab, [title], label, vmax, overwrite, cmap, dpi)


def plot_force_parts(atoms: Atoms | Sequence[Atoms], path: PathLike, axis: int = 2, slab: Slab = None,
                     labels: Sequence[str] | None = None, vmax: float | None = None, dpi: int = 110,
                     overwrite: bool = False) -> str:
    """Figure 3: total, direct and dispersive spring force of a slab, side by side.

    ``atoms``: one Atoms (one row) or a list of them (one row each, with ``labels``,
    e.g. the paper's nu = 0.49, 0.25, 0, -0.99).  The three panels of a row share one
    symmetric colour scale and colourbar (eV/Å): red expansive (the spring pushes), blue
    compressive (it pulls).
    """
    _format(path)
    images = [atoms] if isinstance(atoms, Atoms) else list(atoms)
    labels = [""] * len(images) if labels is None else list(labels)
    if len(labels) != len(images):
        raise ValueError(f"{len(labels)} labels for {len(images)} rows")
    rows = []
    for image, row_label in zip(images, labels):
        parts = spring_force_parts(image)
        rows.append((image, [parts[name] for name in PARTS], row_label))
    label = "spring force (eV/Å)\nred: expansive (pushes)\nblue: compressive (pulls)"
    return _draw(rows, path, axis, slab, [TITLES[name] for name in PARTS], label, vmax, overwrite, dpi=dpi)


def scalar_arrays(name_values: Mapping[str, np.ndarray], count: int) -> dict[str, np.ndarray]:
    """{name without the _p / _n suffix: (count,) float array}, checked."""
    out = {}
    for name, values in name_values.items():
        values = np.asarray(values)
        if values.shape != (count,):
            raise ValueError(f"{name} has shape {values.shape}; ase gui colours only by scalars, ({count},)")
        out[name[:-2] if name.endswith(("_p", "_n")) else name] = values
    return out


def write_spring_midpoints(path: PathLike, atoms: Atoms, parts: Mapping[str, np.ndarray], *,
                           select_p: np.ndarray | None = None, overwrite: bool = False) -> str:
    """An extxyz with one "X" at each spring's midpoint and the (P,) arrays of ``parts``.

    ``parts`` as from ``spring_force_parts`` or ``spring_values`` (keys lose their "_p");
    the nodes each spring joins travel as the integer arrays node_a and node_b.
    ``select_p`` (a bool mask or indices, e.g. ``slab_springs(atoms)``) writes only
    those springs, which keeps ase gui's view of a large network readable.
    """
    calc = msm_calculator(atoms, "spring forces need")
    x = finite_points(atoms.positions)
    arrays = scalar_arrays(parts, len(calc.springs))
    index_p = np.arange(len(calc.springs))
    if select_p is not None:
        index_p = index_p[np.asarray(select_p)]
        if not index_p.size:
            raise ValueError("select_p selects no spring")
    a_p, b_p = calc.arrays.a_p[index_p], calc.arrays.b_p[index_p]
    mid_p3 = calc.springs.midpoints(x, calc.spring_cell(atoms))[index_p]
    frame = Atoms(symbols=["X"] * len(a_p), positions=mid_p3, cell=atoms.cell, pbc=atoms.pbc)
    for name, values in arrays.items():
        frame.set_array(name, values[index_p])
    frame.set_array("node_a", a_p.astype(np.int64))
    frame.set_array("node_b", b_p.astype(np.int64))
    return write_frames(path, [frame], "extxyz", overwrite)


def node_fields(atoms: Atoms, reference_positions: np.ndarray,
                hardy_stress: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Scalar per-node fields: disp (|u|, Å) and disp_x, disp_y, disp_z of u = x - reference;
    with ``hardy_stress`` (N, 6 Voigt, eV/Å³) also hardy_xx ... hardy_xy and von_mises."""
    x = finite_points(atoms.positions)
    reference = finite_points(reference_positions, "reference positions")
    if reference.shape != x.shape:
        raise ValueError(f"reference positions have shape {reference.shape}, the atoms {x.shape}")
    u_n3 = x - reference
    fields = {"disp": np.linalg.norm(u_n3, axis=1)}
    fields.update({f"disp_{c}": u_n3[:, i] for i, c in enumerate("xyz")})
    if hardy_stress is not None:
        stress_n6 = np.asarray(hardy_stress, dtype=np.float64)
        if stress_n6.shape != (len(x), 6):
            raise ValueError(f"hardy_stress has shape {stress_n6.shape}, expected ({len(x)}, 6) Voigt rows")
        fields.update({f"hardy_{name}": stress_n6[:, i] for i, name in enumerate(VOIGT_NAMES)})
        fields["von_mises"] = von_mises(stress_n6)
    return fields


def result_frame(atoms: Atoms, fields: Mapping[str, np.ndarray] | None = None) -> Atoms:
    """A copy of ``atoms`` holding this state's calculator results and the scalar ``fields``.

    Energy and forces (unconstrained, as ASE's calculators store them; the copy's
    constraints apply on reading) are computed if need be; stress is kept when the
    calculator has it for this state.  Frames made this way give trajectories that ase gui can plot
    (``ase gui -g "i, e, fmax"``) and colour.
    """
    frame = atoms.copy()
    for name, values in scalar_arrays(fields or {}, len(atoms)).items():
        frame.set_array(name, values)
    if atoms.calc is not None:
        results = dict(energy=atoms.get_potential_energy(), forces=atoms.get_forces(apply_constraint=False))
        if "stress" in atoms.calc.results:
            results["stress"] = atoms.calc.results["stress"].copy()
        frame.calc = SinglePointCalculator(frame, **results)
    return frame


def write_node_extxyz(path: PathLike, atoms: Atoms, fields: Mapping[str, np.ndarray], overwrite: bool = False) -> str:
    """Write ``result_frame(atoms, fields)`` as extxyz (constraints travel as ase's move_mask)."""
    return write_frames(path, [result_frame(atoms, fields)], "extxyz", overwrite)
