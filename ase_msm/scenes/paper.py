"""The paper's experiments as scenes (the same as examples/scenes/*.toml) and the tables of
``ase-msm demo / cube / variants / young``, which are thin wrappers of the scene runner."""
import os
import sys

import numpy as np

from .run import run_scene
from .spec import VARIANTS, scene_from_dict
from .sweep import run_sweep

BLOCK = [35.0, 7.5, 7.5]
CUTOFFS = (0.70, 0.75, 0.80, 0.85, 0.885, 0.95, 1.0)
CUBE_COLUMNS = [(("kl_score", "S_kL"), "S_kL"), (("hardy_line", "mean_scaled"), "<s22>s"),
                (("hardy_line", "mean_relaxed"), "<s22>r"), (("strain_line", "Delta_t_relaxed"), "Dt_e22"),
                (("hardy_line", "Delta_t_relaxed"), "Dt_s22"), (("hardy_line", "Delta_relaxed"), "D_s22"),
                (("hardy_line", "Delta_r"), "Dr_s22")]
VARIANT_METRICS = [(("strain_line", "Delta_t_relaxed"), "Delta_t_eps_r", r"$\Delta_t\,\epsilon_{22}$ (Fig. 11)"),
                   (("hardy_line", "Delta_r"), "Delta_r_sigma", r"$\Delta_r\,\sigma_{22}$ (Fig. 12)"),
                   (("hardy_line", "Delta_t_relaxed"), "Delta_t_sigma", r"$\Delta_t\,\sigma_{22}$ (Fig. 13)")]


def cube(seed=1, variant="k const", K=100.0, nu=0.25, strain=0.01, fmax=1e-8,
         outputs=("kl_score", "bulk_stress", "hardy_line", "strain_line")):
    """examples/scenes/cube.toml: Section 4's cube (Figures 4-5)."""
    return scene_from_dict(dict(name="cube", outputs=list(outputs), files=dict(prefix="cube"),
                                network=dict(kind="random", box=[10.0, 10.0, 10.0], min_dist=0.46, cutoff=0.885,
                                             seed=seed),
                                material=dict(K=K, nu=nu), stiffness=dict(variant=variant),
                                load=dict(kind="expand", strain=strain),
                                solver=dict(name="newton", fmax=fmax, max_steps=1000)))


def block(seed=1, variant="kL const", nu=0.25, strain=-0.01, cutoff=0.885, outputs=("young", "poisson")):
    """examples/scenes/block.toml: Section 6's block (E by Eq. 24, nu measured)."""
    return scene_from_dict(dict(name="block", outputs=list(outputs),
                                network=dict(box=BLOCK, min_dist=0.46, cutoff=cutoff, seed=seed),
                                material=dict(K=100.0, nu=nu), stiffness=dict(variant=variant),
                                load=dict(kind="uniaxial", strain=strain, borders="frozen"),
                                solver=dict(name="newton", fmax=1e-8, max_steps=1000)))


def metric(report, path):
    return report["metrics"][path[0]][path[1]]


def _swept(scene, sweep):
    raw = scene.to_dict()
    raw["sweep"] = sweep
    return raw, scene_from_dict(raw)


def demo_scene(seed=1, fmax=1e-6, prefix="cube"):
    """``ase-msm demo``: the paper cube, k const, 1 % expansion, FIRE; bulk stress and trajectory."""
    return scene_from_dict(dict(name="demo", outputs=["bulk_stress", "trajectory"], files=dict(prefix=prefix),
                                network=dict(seed=seed), solver=dict(name="fire", fmax=fmax, max_steps=100_000)))


def _db_row(args, report, variant, seed):
    if getattr(args, "db", None):
        from .cli import write_state

        write_state(args.db, dict(report, variant=variant, seed=seed))


def demo(args):
    prefix, ext = os.path.splitext(args.output)
    if ext != ".traj":
        args.command_parser.error(f"--output {args.output} must end in .traj")
    print(f"paper cube 10 x 10 x 10, minL 0.46, maxL 0.885, seed {args.seed}")
    report = run_scene(demo_scene(args.seed, args.fmax, prefix), logfile=None if args.quiet else sys.stdout,
                       overwrite=args.overwrite)
    _db_row(args, report, "k const", args.seed)
    net, bulk, relax = report["network"], report["metrics"]["bulk_stress"], report["relaxation"]
    print(f"nodes {net['nodes']}  springs {net['springs']}  springs per inner node {net['S']:.2f}")
    print(f"mean diagonal bulk virial stress: scaled {bulk['mean_diagonal_scaled']:.4f}  "
          f"relaxed {bulk['mean_diagonal']:.4f}  (theory {bulk['theory']:.4f}; "
          f"first order 3 K eps = {3 * 100.0 * 0.01:.1f}; paper: about 3.0 -> 2.8)")
    print(f"relaxed in {relax['steps']} FIRE steps to max |F| {relax['fmax']:.2e}; "
          f"trajectory {args.output} ({report['metrics']['trajectory']['frames']} frames); "
          f"wall time {report['times']['total']:.2f} s")
    return 0 if relax["converged"] else 1


def cube_table(args):
    print(f"cube scene (Section 4): K={args.K}, nu={args.nu}, strain {args.strain}, seeds {args.seeds}")
    print(f"{'rule':>4} {'seed':>4} " + " ".join(f"{label:>8}" for _, label in CUBE_COLUMNS) + f" {'t_relax':>7}")
    for rule in args.rules:
        rows = []
        for seed in args.seeds:
            scene = cube(seed, f"{rule} const", args.K, args.nu, args.strain, args.fmax,
                         outputs=("kl_score", "hardy_line", "strain_line"))
            report = run_scene(scene)
            _db_row(args, report, f"{rule} const", seed)
            rows.append([metric(report, path) for path, _ in CUBE_COLUMNS])
            print(f"{rule:>4} {seed:4d} " + " ".join(f"{v:8.4f}" for v in rows[-1])
                  + f" {report['times']['relax']:7.2f}")
        if len(rows) > 1:
            rows = np.array(rows)
            print(f"{rule:>4} mean " + " ".join(f"{v:8.4f}" for v in rows.mean(0)))
            print(f"{rule:>4}  std " + " ".join(f"{v:8.4f}" for v in rows.std(0, ddof=1)))
    theory = metric(report, ("hardy_line", "theory"))
    print(f"theory: s22 = {theory:.4f} (3 K eps / (1 + eps)^2), e22 = {args.strain}")
    return 0


def _tuning_time(report):
    return report["times"].get("stiffness", 0.0) + sum(v for k, v in report["times"].items() if k.startswith("tuning"))


def variants_table(args):
    print("Figures 11-13: the cube scene for the four variants (K=100, nu=0.25, 1 % expansion)")
    print(f"{'variant':>9} {'seed':>4} {'S_kL':>8} " + " ".join(f"{m[1][:13]:>13}" for m in VARIANT_METRICS)
          + f" {'t_tune s':>8} {'t_relax s':>9}")
    by_seed = []
    for seed in args.seeds:
        raw, scene = _swept(cube(seed, outputs=("kl_score", "hardy_line", "strain_line")),
                            {"stiffness.variant": list(VARIANTS)})
        reports = {point["stiffness.variant"]: r for point, r in run_sweep(raw, scene)}
        by_seed.append(reports)
        for name, r in reports.items():
            _db_row(args, r, name, seed)
            print(f"{name:>9} {seed:4d} {metric(r, ('kl_score', 'S_kL')):8.5f} "
                  + " ".join(f"{metric(r, m[0]):13.5f}" for m in VARIANT_METRICS)
                  + f" {_tuning_time(r):8.3f} {r['times']['relax']:9.2f}")
    if len(by_seed) > 1:
        for name in by_seed[0]:
            values = np.array([[metric(r[name], m[0]) for m in VARIANT_METRICS] for r in by_seed])
            print(f"{name:>9} mean {'':8} " + " ".join(f"{v:13.5f}" for v in values.mean(0)))
    print("paper: kL const Dt_eps 0.0023, Dr_sigma 0.4, Dt_sigma 0.17; ikL-tune Delta sigma 0.067")
    if args.plot:
        plot_variants(by_seed, args.plot, args.overwrite)
        print(f"wrote {args.plot}")
    return 0


def young_table(args):
    from ..material import Material

    print(f"Section 6: block {tuple(BLOCK)} compressed {args.strain} along x, x-borders frozen; "
          f"E_theory = {Material(K=100.0, nu=args.nu).E:.2f}")
    sweep = {"stiffness.variant": list(VARIANTS)}
    if args.sweep:
        sweep = {"network.cutoff": list(CUTOFFS), **sweep}
    raw, scene = _swept(block(args.seed, nu=args.nu, strain=args.strain, outputs=("young",)), sweep)
    results = run_sweep(raw, scene)
    if not args.sweep:
        net = results[0][1]["network"]
        print(f"Network({net['nodes']} nodes, {net['springs']} springs, {net['S']:.2f} springs per inner node)")
        print(f"{'variant':>9} {'E Eq.24':>8} {'E/E_th':>7} {'F/A E/E_th':>10} {'t s':>6}")
        for point, r in results:
            _db_row(args, r, point["stiffness.variant"], args.seed)
            y = r["metrics"]["young"]
            print(f"{point['stiffness.variant']:>9} {y['E']:8.2f} {y['E_ratio']:7.4f} {y['E_plain_ratio']:10.4f} "
                  f"{_tuning_time(r) + r['times']['relax']:6.2f}")
        return 0
    rows = []
    print(f"{'cutoff':>6} {'<S>':>6} {'variant':>9} {'E/E_th':>7} {'F/A':>7} {'t s':>6}")
    for point, r in results:
        cutoff, name = point["network.cutoff"], point["stiffness.variant"]
        if "failed" in r:
            print(f"{cutoff:6.3f} {'':>6} {name:>9}  failed: {r['failed'][:90]}")
            continue
        _db_row(args, r, name, args.seed)
        y, S = r["metrics"]["young"], r["network"]["S"]
        rows.append(dict(S=S, variant=name, ratio=y["E_ratio"]))
        print(f"{cutoff:6.3f} {S:6.2f} {name:>9} {y['E_ratio']:7.4f} {y['E_plain_ratio']:7.4f} "
              f"{_tuning_time(r) + r['times']['relax']:6.2f}" + ("" if r["relaxation"]["converged"] else
                                                                 "  not converged"))
    if args.plot:
        plot_sweep(rows, args.plot, args.overwrite)
        print(f"wrote {args.plot}")
    return 0


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_variants(reports_by_seed, path, overwrite=False):
    """Bar plot of the VARIANT_METRICS per variant (mean and spread over seeds) to a new ``path``."""
    from ..files import write_atomically

    plt = pyplot()
    names = list(reports_by_seed[0])
    fig, axes = plt.subplots(1, len(VARIANT_METRICS), figsize=(12, 3.6))
    for ax, (where, _, label) in zip(axes, VARIANT_METRICS):
        values = np.array([[metric(reports[name], where) for name in names] for reports in reports_by_seed])
        ax.bar(names, values.mean(axis=0), yerr=values.std(axis=0) if len(values) > 1 else None, capsize=3)
        ax.set_title(label)
        ax.tick_params(axis="x", labelrotation=20)
    fig.tight_layout()
    write_atomically(path, lambda handle: fig.savefig(handle, dpi=120, format="png"), overwrite, binary=True)
    plt.close(fig)


def plot_sweep(rows, path, overwrite=False):
    """Figure 14: E / E_theory against <S>, one line per variant, to a new file ``path``."""
    from ..files import write_atomically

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
    write_atomically(path, lambda handle: fig.savefig(handle, dpi=120, format="png"), overwrite, binary=True)
    plt.close(fig)
