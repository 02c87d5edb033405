"""Figures 4-5 of the paper: sigma_22 and eps_22 along the line (x, 5, 5) of the uniformly
expanded cube, scaled vs relaxed vs theory, for k const and kL const.

Run: python examples/cube_profiles.py   (writes cube_profiles.png; needs matplotlib)
"""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ase_msm.scenes import run_scene  # noqa: E402
from ase_msm.scenes.paper import cube  # noqa: E402

fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
for column, rule in enumerate(["k", "kL"]):
    metrics = run_scene(cube(variant=f"{rule} const", outputs=("hardy_line", "strain_line")))["metrics"]
    for row, (output, label) in enumerate([("strain_line", r"$\epsilon_{22}$"), ("hardy_line", r"$\sigma_{22}$ [k0/a0]")]):
        ax, report = axes[row, column], metrics[output]
        ax.plot(report["x"], report["scaled"], ":", label="scaled")
        ax.plot(report["x"], report["relaxed"], "-", label="relaxed")
        ax.axhline(report["theory"], color="k", lw=0.8, label="theory")
        ax.set_ylabel(label)
        ax.set_title(f"{rule} const: $\\Delta_t$ = {report['Delta_t_relaxed']:.4f}, "
                     f"$\\Delta_r$ = {report['Delta_r']:.4f}", fontsize=9)
        ax.legend(fontsize=8)
    axes[1, column].set_xlabel("x [a0]")
fig.tight_layout()
fig.savefig("cube_profiles.png", dpi=120)
print("wrote cube_profiles.png")
