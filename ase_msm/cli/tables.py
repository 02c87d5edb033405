"""The printed tables: a scene's report, the Pareto grid, the elastic tensor."""
from ..analysis.elastic import moduli
from ..scenes.pareto import HEADLINE


def scene_report(report, point=None):
    """The readable report: effects with times, then each output's scalar metrics."""
    lines = [f"== {report['scene']}"]
    if "failed" in report:
        return "\n".join(lines + [f"   failed: {report['failed']}"])
    net = report.get("network", {})
    if net:
        lines.append(f"   network {net['nodes']} nodes, {net['springs']} springs, <S> {net['S']:.2f}")
    if "relaxation" in report:
        r = report["relaxation"]
        lines.append(f"   relaxation {r['steps']} steps, max |F| {r['fmax']:.2e}"
                     + ("" if r["converged"] else "  NOT CONVERGED"))
    times = report["times"]
    lines.append("   effects: " + ", ".join(f"{name} {times[name]:.3f} s" for name in report["effects"]))
    if report.get("cached"):
        lines.append("   reused: " + ", ".join(report["cached"]))
    lines.append(f"   total {times['total']:.3f} s")
    for output, values in report["metrics"].items():
        scalars = {k: v for k, v in values.items() if isinstance(v, (int, float, str)) and not isinstance(v, bool)}
        lines.append(f"   {output:<13} " + "  ".join(
            f"{k} {v:.6g}" if isinstance(v, float) else f"{k} {v}" for k, v in scalars.items()))
    return "\n".join(lines)


COLUMNS = [("variant", "{:>9}"), ("cutoff", "{:6.3f}"), ("radius", "{:4.1f}"), ("solver", "{:>6}"),
           ("fmax", "{:6.0e}"), ("nu", "{:5.2f}"), ("Dt_e22", "{:9.2e}"), ("Dr_s22", "{:8.4f}"),
           ("Dt_s22", "{:7.4f}"), ("Dt_s22_rel", "{:7.4f}"), ("bulk_ratio", "{:7.4f}"), ("fmax_cube", "{:8.1e}"), ("E_ratio", "{:7.4f}"),
           ("nu_err", "{:7.4f}"), ("fmax_block", "{:8.1e}"), ("t_cube", "{:6.2f}"), ("t_block", "{:7.2f}"),
           ("t_total", "{:7.2f}")]


def format_table(rows, markdown=False):
    """The rows as a text (or markdown) table; '*' marks a row on the front of the headline
    measure (``pareto.HEADLINE``: the cube's Delta_t sigma_22 against its time),
    the last column names every front the row is on.  Values are means over the seeds."""
    head = [name for name, _ in COLUMNS] + ["front"]
    lines = []
    if markdown:
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    else:
        lines.append("  ".join(f"{h:>9}" for h in head))
    for row in rows:
        cells = [fmt.format(row[name]).strip() if markdown else fmt.format(row[name]) for name, fmt in COLUMNS]
        front = ",".join(row["front"])
        if markdown:
            lines.append("| " + " | ".join(cells + [front]) + " |")
        else:
            lines.append(("*" if set(row["front"]) & set(HEADLINE) else " ") + " ".join(cells) + "  " + front)
    return "\n".join(lines)


def elastic_report(result) -> str:
    """The tensors (relaxed first, when computed) and their moduli as text."""
    lines, unstable = [], []
    for name, C in (("relaxed", result.relaxed), ("affine", result.affine)):
        if C is not None:
            lines.append(f"{name} d sigma / d e (eV/Å^3; Voigt xx yy zz yz xz xy, engineering shear strain):")
            lines += ["  " + " ".join(f"{c:11.5g}" for c in row) for row in C]
    lines.append(f"{'':8s} {'K':>10s} {'G':>10s} {'E':>10s} {'nu':>9s} {'Zener':>8s} {'A^U':>9s}  (Hill averages)")
    for name, C in (("relaxed", result.relaxed), ("affine", result.affine)):
        if C is not None:
            m = moduli(C)
            if m["min_eigenvalue"] <= 0:
                unstable.append((name, m["min_eigenvalue"]))
            lines.append(f"{name:8s} {m['K']:10.5g} {m['G']:10.5g} {m['E']:10.5g} {m['nu']:9.5f} {m['zener']:8.4f} "
                         f"{m['universal_anisotropy']:9.3g}")
    lines.append("reference stress (eV/Å^3): " + " ".join(f"{s:.4g}" for s in result.stress))
    for name, smallest in unstable:
        lines.append(f"UNSTABLE: the {name} stiffness is not positive definite (smallest eigenvalue "
                     f"{smallest:.4g} eV/Å^3): no stable solid has these moduli")
    return "\n".join(lines)
