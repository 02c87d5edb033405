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
    fig, axes = plt.subplots(1, len(VARIANT_METRICS), figsize=(12, 3.6))
    for ax, (where, _, label) in zip(axes, VARIANT_METRICS):
        values = np.array([[metric(reports[name], where) for name in names] for reports in reports_by_seed])
        ax.bar(names, values.mean(axis=0), yerr=values.std(axis=0) if len(values) > 1 else None, capsize=3)
        ax.set_title(label)
        ax.tick_params(axis="x", labelrotation=20)
    fig.tight_layout()
    write_atomically(path, lambda handle: fig.savefig(handle, dpi=120, format=image_format(path)), overwrite, binary=True)
    plt.close(fig)


def plot_sweep(rows, path, overwrite=False):
    """Figure 14: E / E_theory against <S>, one line per variant, to a new file ``path``."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for name in dict.fromkeys(row["variant"] for row in rows):
        mine = [row for row in rows if row["variant"] == name]
        ax.plot([r["S"] for r in mine], [r["ratio"] for r in mine], "o-", label=name)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("springs per inner node <S>")
    ax.set_ylabel("E / E_theory (Eq. 24)")
    ax.legend()
    fig.tight_layout()
    write_atomically(path, lambda handle: fig.savefig(handle, dpi=120, format=image_format(path)), overwrite, binary=True)
    plt.close(fig)


def plot_pareto(rows, path, overwrite=False):
    """Each measure's error against its scene's time, log axes, the front drawn, one panel each."""
    plt = pyplot()

    fig, axes = plt.subplots(3, 3, figsize=(13, 11))
    for ax, (name, kind, _, error) in zip(axes.flat, MEASURES):
        for variant in dict.fromkeys(r["variant"] for r in rows):
            mine = [r for r in rows if r["variant"] == variant]
            ax.scatter([r[f"t_{kind}"] for r in mine], [max(error(r[name]), 1e-16) for r in mine], s=10,
                       label=variant, alpha=0.7)
        front = sorted((r for r in rows if name in r["front"]), key=lambda r: r[f"t_{kind}"])
        ax.step([r[f"t_{kind}"] for r in front], [max(error(r[name]), 1e-16) for r in front], "k-", where="post",
                lw=1, marker="o", mfc="none", ms=7, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"{kind} scene CPU time (s)")
        ax.set_ylabel(name if error is abs else f"|{name} - 1|")
    axes.flat[0].legend(fontsize=8)
    fig.tight_layout()
    write_atomically(path, lambda handle: fig.savefig(handle, dpi=110, format=image_format(path)), overwrite=overwrite,
                     binary=True)
    plt.close(fig)
