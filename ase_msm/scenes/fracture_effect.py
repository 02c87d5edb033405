"""The fracture output's effect: the scene's network notched, strengths drawn, broken quasi-statically.

The test (``analysis.fracture``): the bar's x borders are the grips (nodes within a cutoff
of x = 0 held, of x = L pulled, or pushed with ``fracture.pull = "compression"``), an edge
notch from y = 0 at x = L / 2 (``notch_depth`` of the box's y, ``notch_angle`` from the mode I
orientation), strengths from [fracture].  The history is written as it happens
(``<prefix>_breaks.csv``: an interrupted run keeps every completed break), the other files
at the end; the metrics go to the report and, through it, the ase.db row (``--db``: the
history and the thresholds land in the row's ``data["arrays"]``).
"""
import json

import numpy as np

from ..analysis.fracture.cracks import (
    LATTICE_DIRECTIONS,
    anisotropy,
    crack_normal,
    kink_angle,
    local_normals,
    mts_kink_angle,
)
from ..analysis.fracture.driver import FractureError, FractureRun
from ..analysis.fracture.history import KINDS, HistoryFile, history_arrays
from ..analysis.fracture.specimens import notched_bar
from ..base.atomic import write_atomically, write_frames
from ..io import fractureview
from ..model.network import rotated_lattice_directions
from ..model.strengths import Strengths
from .spec import SceneError


def _specimen(ctx):
    spec, network = ctx.scene.fracture, ctx.network
    depth = spec.notch_depth * float(network.box[1])
    atoms, table, loading = notched_bar(network, ctx.springs, depth, spec.notch_angle, spec.control)
    if spec.pull == "compression":
        loading.direction = -loading.direction
    return atoms, table, loading, depth


def _shape(ctx, run, result, table, depth):
    """The crack's measures: anisotropy of broken directions and local normals, plane normal, kink angle."""
    spec, network = ctx.scene.fracture, ctx.network
    broken = result.broken_p
    out = dict(anisotropy=None, anisotropy_error=None, normal_anisotropy=None, normal_angle=None, kink_angle=None)
    if broken.size < 3:
        return out
    pairs = table.pairs_p2[broken]
    mid = 0.5 * (run.reference_n3[pairs[:, 0]] + run.reference_n3[pairs[:, 1]])
    u = run.reference_n3[pairs[:, 1]] - run.reference_n3[pairs[:, 0]]  # at rest: which springs broke, not how they turned
    axes = rotated_lattice_directions(LATTICE_DIRECTIONS, ctx.scene.network.angle)  # the lattice's frame
    out["anisotropy"], out["anisotropy_error"] = anisotropy(u, axes=axes)
    normals = local_normals(mid, 2.0 * float(np.mean(table.rest_length_p)))
    if len(normals):
        out["normal_anisotropy"], out["normal_anisotropy_error"] = anisotropy(normals, axes=axes)
    out["normal_angle"] = crack_normal(mid, axes)[1]
    if depth > 0:
        t = np.array([np.sin(np.radians(spec.notch_angle)), np.cos(np.radians(spec.notch_angle))])
        tip = np.array([0.5 * float(network.box[0]), 0.0]) + depth * t
        kink = kink_angle(mid, tip, spec.notch_angle, 0.4 * float(network.box[1]))
        out["kink_angle"] = None if np.isnan(kink) else kink
        out["mts_kink_angle"] = mts_kink_angle(spec.notch_angle)
    return out


def breaking_setup(ctx, table):
    """What a breaking test takes from the scene: (strengths drawn per [fracture], the dispersion,
    the damage frames' list, the ``on_state`` that fills it every ``fracture.frames`` breaks)."""
    spec = ctx.scene.fracture
    try:
        strengths = Strengths.draw(table, spec.strength, spec.distribution, spec.width, spec.modulus, spec.seed,
                                   spec.criterion, spec.compression)
    except ValueError as error:
        raise SceneError(f"[fracture]: {error}") from error
    frames = []

    def on_state(run):
        if spec.frames and len(run.broken) >= spec.frames * (len(frames) + 1):
            frames.append(fractureview.damage_frame(run.atoms, run.damage_n()))

    return strengths, (ctx.D if ctx.D is not None else ctx.material.D), frames, on_state


def db_history(rows):
    """The history rows as arrays, the kinds as numbers (``KINDS``), for the JSON and the ase.db row."""
    arrays = history_arrays(rows)
    arrays["kind"] = np.array([KINDS.index(k) for k in arrays["kind"]], np.int64)
    return arrays


def write_broken_files(ctx, run, table, broken_p, frames, damage_path, vtp_path, data_path, dump_path):
    """The last damage frame joins ``frames``; the frames, and every spring with its break order (VTK,
    LAMMPS data + dump), are written."""
    frames.append(fractureview.damage_frame(run.atoms, run.damage_n()))
    write_frames(damage_path, frames, "extxyz", ctx.overwrite)
    fractureview.write_broken_vtp(vtp_path, run.atoms, table, broken_p, ctx.overwrite)
    fractureview.write_broken_lammps(data_path, dump_path, run.atoms, table, broken_p, ctx.overwrite)


def fracture_test(ctx):
    """Run the test, write its files, return its metrics (module docstring)."""
    spec = ctx.scene.fracture
    csv_path, json_path, crack_png, load_png, damage_path, vtp_path, data_path, dump_path = ctx.paths["fracture"]
    atoms, table, loading, depth = _specimen(ctx)
    strengths, D, frames, on_state = breaking_setup(ctx, table)
    with HistoryFile(csv_path, ctx.overwrite) as history:
        try:
            run = FractureRun(atoms, table, strengths, D, loading, spec.protocol, spec.scaling,
                              spec.max_breaks or None, spec.drop_fraction, history=history, on_state=on_state)
            result = run.run()
        except FractureError as error:
            raise SceneError(f"outputs fracture: {error}") from error
    arrays = db_history(result.rows)
    peak_load, peak_control = result.peak
    metrics = dict(status=result.status, reason=result.reason, peak_load=peak_load, peak_control=peak_control,
                   peak_stress=peak_load / float(ctx.network.box[1] * ctx.network.box[2]), work=result.work(),
                   breaks=result.breaks, removed=len(result.rows) - result.breaks,
                   avalanches=int(result.avalanche_sizes().size),
                   largest_avalanche=int(result.avalanche_sizes().max()) if result.breaks else 0,
                   fragments=len(result.fragments), relaxations=result.relaxations,
                   newton_steps=result.newton_steps, springs=len(table), notch_springs=len(ctx.springs) - len(table),
                   **_shape(ctx, run, result, table, depth))
    payload = dict(metrics, kinds=list(KINDS), control_curve=result.control.tolist(), load_curve=result.load.tolist(),
                   history={k: v.tolist() for k, v in arrays.items()}, strengths=strengths.source)
    write_atomically(json_path, lambda h: json.dump(payload, h, indent=1), overwrite=ctx.overwrite)
    title = f"{ctx.scene.name}: {result.breaks} breaks, {result.status}"
    fractureview.plot_crack(crack_png, run.reference_n3, table.pairs_p2, result.broken_p, title, ctx.overwrite)
    breaks = [r for r in result.rows if r["kind"] == "break"]
    xlabel = "grip displacement (Å)"
    fractureview.plot_load_curve(load_png, result.control if spec.control == "displacement" else
                                 np.array([u for u, _ in run.curve]), result.load,
                                 [r["control"] for r in breaks] if spec.control == "displacement" else (),
                                 [r["load"] for r in breaks] if spec.control == "displacement" else (),
                                 xlabel, title, ctx.overwrite)
    write_broken_files(ctx, run, table, result.broken_p, frames, damage_path, vtp_path, data_path, dump_path)
    metrics.update(files=list(ctx.paths["fracture"]), frames=len(frames),
                   history={k: v.tolist() for k, v in arrays.items()}, control_curve=result.control.tolist(),
                   load_curve=result.load.tolist(), threshold_p=strengths.threshold_p.tolist())
    return metrics
