"""The plots of the paper's commands and of ``ase-msm pareto`` (matplotlib on Agg).  The
image format follows the file's suffix (``.png``, ``.svg``, ``.pdf``: what matplotlib writes)."""
import os

import numpy as np

from ..base.atomic import write_atomically
from ..scenes.paper import metric
from ..scenes.pareto import MEASURES

VARIANT_METRICS = [(("strain_line", "Delta_t_relaxed"), "Delta_t_eps_r", r"$\Delta_t\,\epsilon_{22}$ (Fig. 11)"),
                   (("hardy_line", "Delta_r"), "Delta_r_sigma", r"$\Delta_r\,\sigma_{22}$ (Fig. 12)"),
                   (("hardy_line", "Delta_t_relaxed"), "Delta_t_sigma", r"$\Delta_t\,\sigma_{22}$ (Fig. 13)")]
VARIANT_UNITS = ("RMS deviation from theory (strain, 1)", r"RMS change on relaxing (eV/Å$^3$)",
                 r"RMS deviation from theory (eV/Å$^3$)")
VARIANTS_TITLE = ("Figures 11-13: paper cube 10 x 10 x 10 Å, K = 100 eV/Å$^3$, nu = 0.25 (D = 0), 1 % expansion; "
                  "Hardy probes along (x, 5, 5), R = 1.5 <L>")


def image_format(path):
    """The matplotlib format of ``path`` from its suffix (``x.svg`` -> "svg"); png without one."""
    return os.path.splitext(str(path))[1][1:].lower() or "png"


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_variants(reports_by_seed, path, overwrite=False):
    """Bar plot of the VARIANT_METRICS per variant (mean and spread over seeds) to a new ``path``."""
    plt = pyplot()
    names = list(reports_by_seed[0])
    n_seeds = len(reports_by_seed)
    fig, axes = plt.subplots(1, len(VARIANT_METRICS), figsize=(13, 4.2))
    for ax, (where, _, label), unit in zip(axes, VARIANT_METRICS, VARIANT_UNITS):
        values = np.array([[metric(reports[name], where) for name in names] for reports in reports_by_seed])
        ax.bar(names, values.mean(axis=0), yerr=values.std(axis=0, ddof=1) if n_seeds > 1 else None, capsize=3,
               color="C0", label=f"mean over {n_seeds} seed(s)" if n_seeds > 1 else "seed 1 network")
        if n_seeds > 1:
            ax.errorbar([], [], yerr=[], fmt="none", ecolor="k", capsize=3, label="error bar: 1 std over seeds")
        ax.set_title(label)
        ax.set_ylabel(unit)
        ax.set_xlabel("stiffness variant")
        ax.tick_params(axis="x", labelrotation=20)
    axes[0].legend(fontsize=8)
    fig.suptitle(VARIANTS_TITLE, fontsize=10)
    fig.tight_layout()
    write_atomically(path, lambda handle: fig.savefig(handle, dpi=120, format=image_format(path)), overwrite, binary=True)
    plt.close(fig)


def plot_sweep(rows, path, overwrite=False, title="Figure 14"):
    """Figure 14: E / E_theory against <S>, one line per variant, to a new file ``path``."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.set_title(title, fontsize=9)
    for name in dict.fromkeys(row["variant"] for row in rows):
        mine = [row for row in rows if row["variant"] == name]
        ax.plot([r["S"] for r in mine], [r["ratio"] for r in mine], "o-", label=name)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("springs per inner node <S> (cutoff varied, min_dist 0.46 Å)")
    ax.set_ylabel("E / E_theory (Eq. 24; E_theory from K = 100 eV/Å$^3$, nu)")
    ax.legend(title="stiffness variant")
    fig.tight_layout()
    write_atomically(path, lambda handle: fig.savefig(handle, dpi=120, format=image_format(path)), overwrite, binary=True)
    plt.close(fig)


RADIUS_SIZES = {1.0: 14, 1.5: 30, 2.5: 60}


def plot_pareto(rows, path, overwrite=False):
    """Each measure's error against its scene's CPU time, log axes, one panel each: colour the
    variant, marker the solver and tolerance, size the probe radius (cube measures), black
    steps the Pareto front; the legends name every encoding."""
    from matplotlib.lines import Line2D

    plt = pyplot()
    fig, axes = plt.subplots(3, 3, figsize=(14, 12))
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    solvers = list(dict.fromkeys((r["solver"], r["fmax"]) for r in rows))
    marker_of = {s: "o^sDv<>"[i % 7] for i, s in enumerate(solvers)}
    for ax, (name, kind, _, error) in zip(axes.flat, MEASURES):
        for i, variant in enumerate(variants):
            for solver in solvers:
                mine = [r for r in rows if r["variant"] == variant and (r["solver"], r["fmax"]) == solver]
                if mine:
                    ax.scatter([r[f"t_{kind}"] for r in mine], [max(error(r[name]), 1e-16) for r in mine],
                               s=[RADIUS_SIZES.get(r["radius"], 30) if kind == "cube" else 30 for r in mine],
                               color=f"C{i}", marker=marker_of[solver], alpha=0.7)
        front = sorted((r for r in rows if name in r["front"]), key=lambda r: r[f"t_{kind}"])
        ax.step([r[f"t_{kind}"] for r in front], [max(error(r[name]), 1e-16) for r in front], "k-", where="post",
                lw=1, marker="o", mfc="none", ms=9)
        ax.set_xscale("log")
        ax.set_yscale("log")
        _readable_log_ticks(ax)
        ax.set_xlabel(f"{kind} scene CPU time (s)")
        ax.set_ylabel(MEASURE_LABELS.get(name, name if error is abs else f"|{name} - 1|"), fontsize=9)
        ax.set_title(f"{name}: {len(front)} of {len(rows)} settings on the front", fontsize=9)
    handles = [Line2D([], [], color=f"C{i}", marker="o", ls="", label=v) for i, v in enumerate(variants)]
    handles += [Line2D([], [], color="0.4", marker=marker_of[s], ls="", label=f"{s[0]} to fmax {s[1]:g} eV/Å")
                for s in solvers]
    handles += [Line2D([], [], color="0.4", marker="o", ls="", ms=np.sqrt(size), label=f"probe radius {r:g} <L>")
                for r, size in RADIUS_SIZES.items() if any(row["radius"] == r for row in rows)]
    handles.append(Line2D([], [], color="k", marker="o", mfc="none", label="Pareto front"))
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=8, frameon=False)
    nus = sorted({r["nu"] for r in rows})
    cutoffs = sorted({r["cutoff"] for r in rows})
    fig.suptitle(f"What accuracy costs: {len(rows)} settings, nu in {nus}, cutoffs {cutoffs} Å, "
                 f"means over {max(r.get('seeds', 1) for r in rows)} seed(s); cube 10^3 Å (1 % expansion), "
                 "block 35 x 7.5 x 7.5 Å (1 % compression)", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    write_atomically(path, lambda handle: fig.savefig(handle, dpi=110, format=image_format(path)), overwrite=overwrite,
                     binary=True)
    plt.close(fig)


def _readable_log_ticks(ax):
    """Ticks at 1, 2, 5 x 10^n, labelled as plain numbers, on a log axis spanning under two
    decades (matplotlib labels only the powers of ten: one or two labels there)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        if lo > 0 and hi / lo < 100:
            axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:.3g}"))
            axis.set_minor_formatter(NullFormatter())


MEASURE_LABELS = {"Dt_e22": r"$\Delta_t\,\epsilon_{22}$ (RMS strain error, 1)",
                  "Dr_s22": r"$\Delta_r\,\sigma_{22}$ (RMS change on relaxing, eV/Å$^3$)",
                  "Dt_s22": r"$\Delta_t\,\sigma_{22}$ (RMS stress error, eV/Å$^3$)",
                  "Dt_s22_rel": r"$\Delta_t\,\sigma_{22}$ / theory (relative, 1)",
                  "bulk_ratio": "|bulk stress / theory - 1| (1)",
                  "fmax_cube": "cube: max |F| left (eV/Å)",
                  "E_ratio": "|E / E_theory - 1| (Eq. 24, 1)",
                  "nu_err": "|nu measured - nu set| (1)",
                  "fmax_block": "block: max |F| left (eV/Å)"}
