"""A results database: one ``ase.db`` row per state of a run, rebuilt exactly by ``read_row``.

Write a state (any ase.db backend; a path ending in .db is SQLite)::

    from ase_msm import results
    row_id = results.write_row("results.db", network, springs, atoms, material=material,
                               scene="cube", variant="kL-tune", seed=1, metrics=report)
    network, springs, atoms = results.read_row("results.db", row_id)   # or "variant=kL-tune"

and list runs with ASE's own tool: ``ase db results.db variant=kL-tune``.

Variant names with a space ("k const", "kL const") need no quotes inside the query:
``read_row(db, "variant=k const,seed=1")`` or ``read_row(db, variant="k const", seed=1)``;
on the command line, quote the whole query for the shell: ``ase db results.db 'variant=k
const'``.  (Quotes inside the query, ``variant="k const"``, become part of the value and
match nothing.)

A row holds
  * the atoms (positions, cell, constraints) with the energy, forces (without constraints)
    and stress that the MSMCalculator gives at that state, as a SinglePointCalculator named
    "msm" with the calculator's small ``todict()`` (material or D, volume) as its parameters;
  * key-value pairs: ``scene``, ``variant``, ``seed``, ``cutoff``, ``nodes``, ``springs``,
    ``material_K``, ``material_nu``, ``material_C`` (when a material is given) and ``D``,
    ``stress_volume`` (when the calculator has ``volume=`` set), then ``metrics``: every finite real-number, string or bool entry of the dict, nested dicts
    flattened with ``_`` (``{"times": {"relax": 1.2}}`` -> ``times_relax``; dataclasses such
    as a TuningReport likewise: ``tuning_iterations``).  Keys that
    ase.db reserves or that are element symbols (``fmax``, ``S``) get a ``metric_``
    prefix; arrays and lists of numbers go to ``data["arrays"]``; other objects are left out;
  * ``data``: the spring table (``pairs``, ``stiffness``, ``rest_length``, ``n_nodes``) and
    the network (``reference_positions``, ``inner``, ``box``, ``cutoff``), and with
    ``provenance`` what made the row (a scene run's resolved scene, overrides, seeds and
    versions: ``ase-msm run results.db@ID`` reruns it).

``write_failure`` records a run that raised (its reason under ``failed``, no atoms);
``finished_keys`` lists the ``scene_key`` of the finished rows, for a resumed run.

Each row is written in its own transaction (``with db:``): a run that fails or is
interrupted leaves the database readable, holding the rows of the states that finished.
"""
import dataclasses
import numbers

import numpy as np
from ase import Atoms
from ase.calculators.singlepoint import SinglePointCalculator
from ase.data import atomic_numbers
from ase.db import connect
from ase.db.core import Database, reserved_keys, word

from ..kernel.calculator import MSMCalculator
from ..model.material import Material
from ..model.network import Network
from ..model.springs import SpringTable

KEYS = ("scene", "variant", "seed", "cutoff", "nodes", "springs", "material_K", "material_nu", "material_C", "D",
        "stress_volume", "scene_key", "failed")


def _database(db) -> Database:
    return db if isinstance(db, Database) else connect(db)


def flat_metrics(metrics: dict, prefix: str = "") -> tuple[dict, dict]:
    """(key-value pairs, arrays) from a report dict, as the module docstring describes."""
    pairs, arrays = {}, {}
    for key, value in metrics.items():
        key = f"{prefix}{key}"
        if dataclasses.is_dataclass(value) and not isinstance(value, type):  # e.g. a TuningReport
            value = {field.name: getattr(value, field.name) for field in dataclasses.fields(value)}
        if isinstance(value, (list, tuple)) and value and all(isinstance(v, numbers.Real) for v in value):
            value = np.asarray(value, dtype=np.float64)
        if isinstance(value, dict):
            sub_pairs, sub_arrays = flat_metrics(value, f"{key}_")
            pairs.update(sub_pairs)
            arrays.update(sub_arrays)
        elif isinstance(value, (bool, np.bool_, str)) or (isinstance(value, numbers.Real) and np.isfinite(value)):
            if key in reserved_keys or key in atomic_numbers or key in KEYS or not word.match(key):
                key = "metric_" + key
            pairs[key] = value.item() if isinstance(value, np.generic) else value
        elif isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
            arrays[key] = value
    return pairs, arrays


def write_row(db, network: Network, springs: SpringTable, atoms: Atoms, material: Material | None = None,
              D: float | None = None, scene: str | None = None, variant: str | None = None,
              seed: int | None = None, metrics: dict | None = None, scene_key: str | None = None,
              provenance: dict | None = None) -> int:
    """Write the state ``atoms`` of ``network`` with ``springs`` as one row; returns its id.

    ``provenance``: what the row was made with (a scene run's resolved scene, overrides,
    seeds and versions), kept whole in ``data["provenance"]`` (``read_provenance``); its
    ``versions["ase_msm"]`` also becomes the key ``ase_msm_version``.

    Give ``material`` or ``D`` (default: those of ``atoms.calc`` if it is an
    MSMCalculator, whose ``volume`` is kept in any case); ``scene_key`` (a stable key of the
    scene that made the state, ``ase_msm.scenes.executor.scene_key``) lets a resumed run
    skip it (``finished_keys``).  The energy, forces and stress are evaluated here with a fresh
    MSMCalculator, so they belong to exactly the stored table and dispersion.
    """
    if material is None and D is None:
        if not isinstance(atoms.calc, MSMCalculator):
            raise ValueError("write_row needs material= or D= (atoms.calc is not an MSMCalculator)")
        material, D = atoms.calc.material, atoms.calc.D
    if material is not None:
        D = None
    if len(atoms) != len(network) or springs.n_nodes != len(network):
        raise ValueError(f"atoms ({len(atoms)}), network ({len(network)}) and springs ({springs.n_nodes}) "
                         "must have the same number of nodes")
    volume = atoms.calc.volume if isinstance(atoms.calc, MSMCalculator) else None
    state = atoms.copy()
    state.calc = MSMCalculator(springs, material=material, D=D, volume=volume)
    results = dict(energy=state.get_potential_energy(), forces=state.get_forces(apply_constraint=False),
                   stress=state.get_stress())
    parameters = state.calc.todict()
    state.calc = SinglePointCalculator(state, **results)
    state.calc.name, state.calc.parameters = "msm", parameters  # `ase db` shows "msm" and D, not "unknown"
    pairs = dict(cutoff=network.cutoff, nodes=len(network), springs=len(springs),
                 D=float(material.D if material is not None else D))
    if material is not None:
        pairs.update(material_K=material.K, material_nu=material.nu, material_C=material.C)
    if volume is not None:
        pairs["stress_volume"] = volume
    pairs.update({k: v for k, v in dict(scene=scene, variant=variant, seed=seed, scene_key=scene_key).items()
                  if v is not None})
    extra, arrays = flat_metrics(metrics or {})
    pairs.update(extra)
    data = dict(springs.todict(), reference_positions=network.positions, inner=network.inner,
                box=network.box, cutoff=network.cutoff, arrays=arrays)
    if provenance is not None:
        data["provenance"] = provenance
        if "ase_msm" in provenance.get("versions", {}):
            pairs["ase_msm_version"] = provenance["versions"]["ase_msm"]
    return _write(db, state, pairs, data)


def _write(db, atoms, pairs, data):
    db = _database(db)
    if getattr(db, "connection", None) is not None:  # already inside the caller's transaction
        return db.write(atoms, key_value_pairs=pairs, data=data)
    with db:
        return db.write(atoms, key_value_pairs=pairs, data=data)


def write_failure(db, scene: str, failed: str, scene_key: str | None = None, variant: str | None = None,
                  seed: int | None = None) -> int:
    """One row (no atoms, in its own transaction) for a run that did not finish: ``failed``
    holds the reason (the error's type and message); returns its id.  ``finished_keys``
    leaves it out, so a resumed run tries it again."""
    pairs = {k: v for k, v in dict(scene=scene, failed=failed, scene_key=scene_key, variant=variant,
                                   seed=seed).items() if v is not None}
    return _write(db, Atoms(), pairs, {})


def finished_keys(db) -> set:
    """The ``scene_key`` of every row of ``db`` that holds a finished state (not ``failed``);
    empty if ``db`` is a file that does not exist yet."""
    import os

    if isinstance(db, (str, os.PathLike)) and "://" not in str(db) and not os.path.exists(db):
        return set()
    return {row.scene_key for row in _database(db).select("scene_key") if "failed" not in row}


def read_provenance(db, row_id: int) -> dict:
    """The ``provenance`` dict that ``write_row`` stored in row ``row_id`` (ValueError if none)."""
    db = _database(db)
    try:
        row = db.get(id=int(row_id))
    except KeyError:
        raise ValueError(f"{db.filename} has no row {row_id}") from None
    if "provenance" not in row.data:
        raise ValueError(f"row {row_id} of {db.filename} holds no provenance (written without a scene run)")
    return row.data["provenance"]


def read_row(db, selection=None, **query) -> tuple[Network, SpringTable, Atoms]:
    """(network, springs, atoms with an MSMCalculator) of the one row that ``selection``
    (an id or an ase.db query string) and ``query`` (key=value) pick."""
    db = _database(db)
    rows = list(db.select(selection, limit=2, **query))
    if len(rows) != 1:
        asked = " ".join([f"selection {selection!r}"] + [f"{key}={value!r}" for key, value in query.items()])
        raise ValueError(f"{asked} matches {'no' if not rows else 'more than one'} row of {db.filename}")
    row = rows[0]
    data = row.data
    if "pairs" not in data or "reference_positions" not in data:
        raise ValueError(f"row {row.id} of {db.filename} holds no ase_msm spring table")
    springs = SpringTable.fromdict(data)
    network = Network(data["reference_positions"], springs, data["box"], data["cutoff"], data["inner"])
    atoms = row.toatoms()
    atoms.set_array("inner", network.inner.astype(np.int8))
    volume = row.get("stress_volume")
    if "material_C" in row:
        atoms.calc = MSMCalculator(springs, material=Material(C=row.material_C, D=row.D), volume=volume)
    else:
        atoms.calc = MSMCalculator(springs, D=row.D, volume=volume)
    return network, springs, atoms
