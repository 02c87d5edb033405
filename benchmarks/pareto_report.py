"""docs/pareto.md's tables from a samples file of ``ase-msm pareto --samples FILE``.

Prints the full markdown table (Pareto-optimal rows marked), the fronts of Dt_s22 and E,
and, in plain words, the cheapest setting that reaches each accuracy.

Run: python benchmarks/pareto_report.py SAMPLES.jsonl [SAMPLES2.jsonl ...]
"""
from common import argument_parser

from ase_msm.cli.tables import format_table
from ase_msm.model.network import random_network
from ase_msm.scenes.pareto import cheapest, rows_from_samples

GOALS = [("Dt_s22_rel", 0.05, "5 % in Delta_t sigma_22 (Delta_t / sigma_theory)"),
         ("Dt_s22_rel", 0.03, "3 % in Delta_t sigma_22"),
         ("Dt_s22_rel", 0.015, "1.5 % in Delta_t sigma_22"),
         ("Dr_s22", 0.01, "Delta_r sigma_22 below 0.01"),
         ("Dt_e22", 1e-4, "Delta_t eps_22 below 1e-4"),
         ("bulk_ratio", 0.02, "the relaxed bulk stress within 2 % of theory"),
         ("E_ratio", 0.10, "E within 10 % of E_theory (Eq. 24)"),
         ("E_ratio", 0.06, "E within 6 %"),
         ("nu_err", 0.01, "nu within 0.01 of the nu set")]


def setting(row, S, kind):
    radius = f", probe radius {row['radius']} <L>" if kind == "cube" else ""
    return (f"{row['variant']}, cutoff {row['cutoff']} (<S> {S[row['cutoff']]:.1f}){radius}, "
            f"{row['solver']} to fmax {row['fmax']:g}")


def main(paths):
    lines = [line for path in paths for line in open(path).read().splitlines()]
    rows = rows_from_samples(lines)
    S = {c: random_network(cutoff=c, seed=1).springs_per_inner_node for c in sorted({r["cutoff"] for r in rows})}
    print(f"{len(rows)} rows from {len(lines)} scene runs; <S> per cutoff (cube, seed 1): "
          + ", ".join(f"{c}: {s:.1f}" for c, s in S.items()))
    print()
    print(format_table(rows, markdown=True))
    print()
    for nu in sorted({r["nu"] for r in rows}, reverse=True):
        for measure, bound, words in GOALS:
            best = cheapest(rows, measure, bound, nu=nu)
            kind = "block" if measure in ("E_ratio", "nu_err") else "cube"
            if best is None:
                print(f"- nu = {nu}: {words}: no setting of the grid reaches it")
            else:
                print(f"- nu = {nu}: for {words} you need {setting(best, S, kind)}: {best[f't_{kind}']:.2f} s "
                      f"(the {kind} scene; value {best[measure]:.4g} +- {best[measure + '_sd']:.2g})")


if __name__ == "__main__":
    options = argument_parser(__doc__)
    options.add_argument("samples", nargs="+", metavar="SAMPLES.jsonl", help="files of ase-msm pareto --samples")
    main(options.parse_args().samples)
