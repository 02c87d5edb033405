"""The shrinkage output's effect: the scene's network as a slab on a held substrate, dried by a front.

The test (``analysis.fracture.shrinkage``): the nodes below ``shrinkage.substrate`` held, a front
moving along x shrinking the rest lengths behind it by ``shrinkage.strain`` (ramped over
``front_width``) in ``steps`` positions, strengths and protocol from [fracture].  Files (after
``files.prefix``): ``_shrinkage.csv`` (the break history as it happens: ``control`` is the front
position), ``_shrinkage.json`` (history, per-position record, metrics), ``_pattern.png`` (the top
view of the broken springs by break order), ``_cracks.png`` (crack count and breaks against the
front position), ``_shrinkage.extxyz`` (damage frames), ``_shrinkage.vtp`` / ``.data`` / ``.dump``
(every spring with its break order, for ParaView and OVITO).
"""
import json

import numpy as np

from ..analysis.fracture.cracks import LATTICE_DIRECTIONS, anisotropy, planar_anisotropy
from ..analysis.fracture.driver import FractureError
from ..analysis.fracture.history import KINDS, HistoryFile
from ..analysis.fracture.shrinkage import ShrinkageRun
from ..base.atomic import write_atomically
from ..io import fractureview
from ..model.network import rotated_lattice_directions
from .fracture_effect import breaking_setup, db_history, write_broken_files
from .spec import SceneError


def _pattern_measures(ctx, run, broken_p, table):
    """Lattice anisotropy of the broken springs' rest directions and of the top view's local crack lines
    (``planar_anisotropy``, from the broken springs more than its radius inside the slab's x-y edges, where
    the free faces' damage runs along the box, not the lattice)."""
    out = dict(anisotropy=None, anisotropy_error=None, line_anisotropy=None, line_anisotropy_error=None, lines=0)
    if broken_p.size < 3:
        return out
    pairs = table.pairs_p2[broken_p]
    axes = rotated_lattice_directions(LATTICE_DIRECTIONS, ctx.scene.network.angle)
    out["anisotropy"], out["anisotropy_error"] = anisotropy(run.reference_n3[pairs[:, 1]] - run.reference_n3[pairs[:, 0]],
                                                            axes=axes)
    radius = 2.0 * float(np.mean(table.rest_length_p))
    mid_s3, box = run.broken_midpoints(), np.asarray(ctx.network.box, float)
    inner_s = np.all((mid_s3[:, :2] > radius) & (mid_s3[:, :2] < box[:2] - radius), axis=1)  # off the free edges
    a, error, lines = planar_anisotropy(mid_s3[inner_s], radius, ctx.scene.network.angle)
    if lines:
        out.update(line_anisotropy=a, line_anisotropy_error=error, lines=lines)
    return out


def _plot_counts(path, result, title, overwrite):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.step(result.front_x, result.counts, where="post", color="C0", label="cracks crossing x = front - lag")
    ax.set_xlabel("front position (Å)")
    ax.set_ylabel("cracks")
    twin = ax.twinx()
    twin.plot(result.front_x, result.breaks_x, ".-", ms=3, color="C3", label="breaks so far")
    twin.set_ylabel("breaks")
    fig.legend(loc="upper left", bbox_to_anchor=(0.12, 0.88))
    ax.set_title(title)
    return fractureview.save_figure(fig, path, overwrite)


def shrinkage_test(ctx):
    """Run the test, write its files, return its metrics (module docstring)."""
    f, s = ctx.scene.fracture, ctx.scene.shrinkage
    csv_path, json_path, pattern_png, counts_png, damage_path, vtp_path, data_path, dump_path = ctx.paths["shrinkage"]
    table = ctx.springs
    strengths, D, frames, on_state = breaking_setup(ctx, table)
    atoms = ctx.network.make_atoms(constrained=False)
    with HistoryFile(csv_path, ctx.overwrite) as history:
        try:
            run = ShrinkageRun(atoms, table, strengths, D, s.strain, s.front_width, s.steps, s.substrate, f.protocol,
                               f.max_breaks or None, history=history, on_state=on_state)
            result = run.run()
        except FractureError as error:
            raise SceneError(f"outputs shrinkage: {error}") from error
    count, spacing = run.final_pattern()
    arrays = db_history(result.rows)
    record = dict(front_x=result.front_x.tolist(), crack_counts=result.counts.tolist(),
                  breaks_x=result.breaks_x.tolist(), tension=result.tension.tolist())
    metrics = dict(status=result.status, reason=result.reason, breaks=result.breaks,
                   removed=len(result.rows) - result.breaks, fragments=len(result.fragments),
                   relaxations=result.relaxations, newton_steps=result.newton_steps, springs=len(table),
                   max_ratio=result.max_ratio, crack_count=count, crack_spacing=None if np.isnan(spacing) else spacing,
                   thickness=run.thickness,
                   spacing_over_thickness=None if np.isnan(spacing) else spacing / run.thickness,
                   **_pattern_measures(ctx, run, result.broken_p, table))
    payload = dict(metrics, kinds=list(KINDS), **record, history={k: v.tolist() for k, v in arrays.items()},
                   strengths=strengths.source)
    write_atomically(json_path, lambda h: json.dump(payload, h, indent=1), overwrite=ctx.overwrite)
    title = f"{ctx.scene.name}: {result.breaks} breaks"
    fractureview.plot_crack(pattern_png, run.reference_n3, table.pairs_p2, result.broken_p, title, ctx.overwrite,
                            xlabel="x (Å, the front moves along +x)")
    _plot_counts(counts_png, result, title, ctx.overwrite)
    write_broken_files(ctx, run, table, result.broken_p, frames, damage_path, vtp_path, data_path, dump_path)
    metrics.update(files=list(ctx.paths["shrinkage"]), frames=len(frames), **record,
                   history={k: v.tolist() for k, v in arrays.items()}, threshold_p=strengths.threshold_p.tolist())
    return metrics
