"""What a disordered two-pass network delivers across nu, without surfaces (issue 11, item 4).

Periodic random networks (box ``--side`` cubed, min_dist 0.46, cutoffs giving <S> about 12,
17 and 24), Material(K=100, nu) for nu in NUS, stiffness by each variant (k const, kL const,
kL-tune, ikL-tune; elastic-tune with ``--elastic``), seeds SEEDS.  For each: the affine and
the relaxed elastic tensor (``ase_msm.analysis.elastic``), their isotropic K, G, E and nu, as
K / K_set, nu_measured - nu_set and E / E_set.  Prints one table row per (cutoff, variant,
nu): means over the seeds and the seed spread (std) of the relaxed values; writes all rows
as CSV with ``--csv``.

Run: OPENBLAS_NUM_THREADS=1 python benchmarks/network_delivers.py [--side 7] [--seeds 1 2 3]
     [--cutoffs 0.78 0.885 0.985] [--variants ...] [--elastic] [--csv rows.csv] [--plot fig.png]
     [--markdown]; or --from-csv a.csv b.csv to tabulate and plot earlier rows
"""
import csv
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import argument_parser, machine  # noqa: E402

from ase_msm import Material, MSMCalculator, random_network  # noqa: E402
from ase_msm.analysis.elastic import elastic_tensor, moduli  # noqa: E402
from ase_msm.tuning import elastic_tune, ikl_tune, kl_const, kl_tune  # noqa: E402

NUS = (0.45, 0.4, 0.25, 0.0, -0.5, -0.9)
VARIANTS = ("k const", "kL const", "kL-tune", "ikL-tune")
FIELDS = ("cutoff", "S", "variant", "nu_set", "seed", "D", "K_aff", "nu_aff", "E_aff", "K_rel", "nu_rel", "E_rel",
          "anisotropy", "seconds")


def table(network, material, variant):
    """(springs, D the calculator uses) for one variant."""
    if variant == "k const":
        return network.with_stiffness(material, "k"), material.D
    springs = kl_const(network, material)[0]
    if variant == "kL-tune":
        springs = kl_tune(network, springs, material)[0]
    elif variant == "ikL-tune":
        springs = ikl_tune(network, springs, material)[0]
    elif variant == "elastic-tune":
        springs, report = elastic_tune(network, springs, material)
        return springs, report.D
    return springs, material.D


def measure(network, springs, D):
    """The tensor by Krylov, else by sparse LU (an ill-conditioned tuned table); None if the
    relaxation is singular (floppy nodes: a tuning drove springs towards 0)."""
    atoms = network.make_atoms(constrained=False)
    atoms.calc = MSMCalculator(springs, D=D)
    for solver in ("krylov", "direct"):
        try:
            return elastic_tensor(atoms, solver=solver)
        except ValueError as error:
            reason = error
    print(f"   no relaxed tensor ({reason})")
    return None


def rows(args):
    for cutoff in args.cutoffs:
        for seed in args.seeds:
            network = random_network(box=(args.side,) * 3, cutoff=cutoff, seed=seed, pbc=True)
            S = network.springs_per_inner_node
            for nu in NUS:
                material = Material(K=100.0, nu=nu)
                for variant in args.variants:
                    t0 = time.perf_counter()
                    springs, D = table(network, material, variant)
                    tensor = measure(network, springs, D)
                    if tensor is None:
                        continue
                    aff, rel = moduli(tensor.affine), moduli(tensor.relaxed)
                    yield dict(cutoff=cutoff, S=S, variant=variant, nu_set=nu, seed=seed, D=D,
                               K_aff=aff["K"] / material.K, nu_aff=aff["nu"], E_aff=aff["E"] / material.E,
                               K_rel=rel["K"] / material.K, nu_rel=rel["nu"], E_rel=rel["E"] / material.E,
                               anisotropy=rel["universal_anisotropy"], seconds=time.perf_counter() - t0)


def summary(all_rows):
    print(f"{'cutoff':>6} {'<S>':>5} {'variant':>12} {'nu set':>6} | {'K/K_set':>7} {'nu':>7} {'E/E_set':>7} "
          f"(affine) | {'K/K_set':>7} {'+-':>5} {'nu':>7} {'+-':>6} {'E/E_set':>7} {'+-':>5} (relaxed) | {'A^U':>6}")
    keys = sorted({(r["cutoff"], r["variant"], r["nu_set"]) for r in all_rows},
                  key=lambda k: (k[0], VARIANTS.index(k[1]) if k[1] in VARIANTS else 9, -k[2]))
    for cutoff, variant, nu in keys:
        mine = [r for r in all_rows if (r["cutoff"], r["variant"], r["nu_set"]) == (cutoff, variant, nu)]
        get = {name: np.array([r[name] for r in mine]) for name in FIELDS[5:]}
        spread = (lambda v: v.std(ddof=1) if len(v) > 1 else 0.0)
        S = np.mean([r["S"] for r in mine])
        print(f"{cutoff:6.3f} {S:5.1f} {variant:>12} {nu:6.2f} | {get['K_aff'].mean():7.4f} {get['nu_aff'].mean():7.4f} "
              f"{get['E_aff'].mean():7.4f}          | {get['K_rel'].mean():7.4f} {spread(get['K_rel']):5.3f} "
              f"{get['nu_rel'].mean():7.4f} {spread(get['nu_rel']):6.4f} {get['E_rel'].mean():7.4f} "
              f"{spread(get['E_rel']):5.3f}           | {get['anisotropy'].mean():6.3f}")


def markdown(all_rows):
    """The relaxed K / K_set, nu and E / E_set as docs/delivers.md's table (seed means)."""
    nus = sorted({r["nu_set"] for r in all_rows}, reverse=True)
    print("| <S> | variant | nu set | " + " | ".join(f"{nu:g}" for nu in nus) + " |")
    print("|---|---|---|" + "---|" * len(nus))
    for cutoff in sorted({r["cutoff"] for r in all_rows}):
        for variant in [v for v in VARIANTS + ("elastic-tune",) if any(r["variant"] == v for r in all_rows)]:
            mine = [r for r in all_rows if r["cutoff"] == cutoff and r["variant"] == variant]
            if not mine:
                continue
            for name, label in (("K_rel", "K / K_set"), ("nu_rel", "nu"), ("E_rel", "E / E_set")):
                values = [np.mean([r[name] for r in mine if r["nu_set"] == nu] or [np.nan]) for nu in nus]
                head = f"| {np.mean([r['S'] for r in mine]):.1f} | {variant} |" if name == "K_rel" else "| | |"
                print(f"{head} {label} | " + " | ".join(f"{v:.3f}" for v in values) + " |")


def read_csv(path):
    with open(path, newline="") as handle:
        return [{k: (v if k == "variant" else float(v)) for k, v in row.items()} for row in csv.DictReader(handle)]


def plot(all_rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cutoffs = sorted({r["cutoff"] for r in all_rows})
    variants = [v for v in VARIANTS + ("elastic-tune",) if any(r["variant"] == v for r in all_rows)]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    for column, (name, label) in enumerate((("K", "K / K_set"), ("nu", "nu measured - nu set"), ("E", "E / E_set"))):
        for row, kind in enumerate(("aff", "rel")):
            ax = axes[row, column]
            for color, variant in enumerate(variants):
                for cutoff, style in zip(cutoffs, ("-", "--", ":")):
                    mine = [r for r in all_rows if r["variant"] == variant and r["cutoff"] == cutoff]
                    nus = sorted({r["nu_set"] for r in mine})
                    value = [np.mean([r[f"{name}_{kind}"] - (nu if name == "nu" else 0.0)
                                      for r in mine if r["nu_set"] == nu]) for nu in nus]
                    ax.plot(nus, value, style, marker="o", ms=3, color=f"C{color}",
                            label=f"{variant}, <S> {np.mean([r['S'] for r in mine]):.0f}")
            ax.set_title(f"{label} ({'affine' if kind == 'aff' else 'relaxed'})")
            ax.axhline(0.0 if name == "nu" else 1.0, color="k", lw=0.5)
            ax.set_xlabel("nu set")
    axes[0, 0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    parser = argument_parser(__doc__)
    parser.add_argument("--side", type=float, default=7.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--cutoffs", type=float, nargs="+", default=[0.78, 0.885, 0.985])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS))
    parser.add_argument("--elastic", action="store_true", help="add the elastic-tune variant")
    parser.add_argument("--csv", help="write every row here")
    parser.add_argument("--plot", help="draw K, nu and E, affine and relaxed, against nu set")
    parser.add_argument("--from-csv", nargs="+", metavar="CSV", help="tabulate rows written by --csv; compute nothing")
    parser.add_argument("--markdown", action="store_true", help="also print docs/delivers.md's relaxed table")
    args = parser.parse_args()
    if args.elastic:
        args.variants.append("elastic-tune")
    if args.from_csv:
        all_rows = [row for path in args.from_csv for row in read_csv(path)]
    else:
        print(f"machine: {machine()}; periodic box {args.side:g}^3, seeds {args.seeds}, cutoffs {args.cutoffs}")
        t0 = time.perf_counter()
        all_rows = list(rows(args))
        print(f"{len(all_rows)} networks in {time.perf_counter() - t0:.0f} s")
    summary(all_rows)
    if args.markdown:
        markdown(all_rows)
    if args.csv:
        with open(args.csv, "w", newline="") as handle:
            writer = csv.DictWriter(handle, FIELDS)
            writer.writeheader()
            writer.writerows(all_rows)
    if args.plot:
        plot(all_rows, args.plot)


if __name__ == "__main__":
    main()
