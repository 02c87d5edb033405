"""Figures 4-5 of the paper: sigma_22 and eps_22 along the line (x, 5, 5) of the uniformly
expanded cube, scaled vs relaxed vs theory, for k const and kL const.

Run: python examples/cube_profiles.py   (writes cube_profiles.png; needs matplotlib)
"""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ase_msm import Material, random_network  # noqa: E402
from ase_msm.scenes import cube_scene  # noqa: E402

network = random_network(seed=1)
material = Material(K=100.0, nu=0.25)
fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
for column, rule in enumerate(["k", "kL"]):
    report = cube_scene(network, material, rule=rule)
    for row, (name, label) in enumerate([("eps", r"$\epsilon_{22}$"), ("sigma", r"$\sigma_{22}$ [k0/a0]")]):
        ax = axes[row, column]
        ax.plot(report["x"], report[f"{name}_scaled"], ":", label="scaled")
        ax.plot(report["x"], report[f"{name}_relaxed"], "-", label="relaxed")
        ax.axhline(report[f"theory_{name}"], color="k", lw=0.8, label="theory")
        ax.set_ylabel(label)
        ax.set_title(f"{rule} const: $\\Delta_t$ = {report[f'Delta_t_{name}_relaxed']:.4f}, "
                     f"$\\Delta_r$ = {report[f'Delta_r_{name}']:.4f}", fontsize=9)
        ax.legend(fontsize=8)
    axes[1, column].set_xlabel("x [a0]")
fig.tight_layout()
fig.savefig("cube_profiles.png", dpi=120)
print("wrote cube_profiles.png")
