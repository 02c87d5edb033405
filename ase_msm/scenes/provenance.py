"""What a result was made with, and the scene read back from it.

Every scene report holds ``scene_spec`` (the resolved scene: every field, defaults and
``--set`` overrides applied), ``seeds`` and ``versions`` (ase_msm, ase, numpy, scipy,
numba, matscipy); the command line adds ``input`` (the file as given, the overrides as
given, the outputs asked for, and the whole resolved scene with its sweep).  A database row
keeps the same in ``data["provenance"]``.

``report_scene(source)`` reads the scene back from a JSON report (``REPORT.json``: its
``input.scene``, the sweep included, else its ``scene_spec``) or a database row
(``results.db@ID``: the row's ``scene_spec``), so ``ase-msm run REPORT.json`` reruns it.
"""
import json
import os

from ..base.versions import versions

REPORT_SUFFIXES = (".json",)


def is_report(source) -> bool:
    """Whether ``source`` names a JSON report or a database row (``FILE.db@ID``) rather than a scene file."""
    source = str(source)
    return source.lower().endswith(REPORT_SUFFIXES) or _row(source) is not None


def _row(source):
    """(database, row id) of ``FILE@ID``, or None."""
    path, sep, row_id = str(source).rpartition("@")
    if sep and row_id.isdigit() and os.path.splitext(path)[1].lower() in (".db", ".json"):
        return path, int(row_id)
    return None


def stamp(report, scene):
    """Add ``scene_spec``, ``seeds`` and ``versions`` to a run's ``report`` (in place)."""
    report["scene_spec"] = scene.to_dict()
    report["seeds"] = {"network.seed": scene.network.seed}
    report["versions"] = versions()
    return report


def for_row(report):
    """The provenance a database row keeps of a scene ``report``."""
    return {k: report[k] for k in ("scene_spec", "seeds", "versions", "input") if k in report}


def report_scene(source):
    """The raw scene dict (TOML-shaped) stored in a JSON report or a database row.

    Raises
    ------
    ValueError
        The file cannot be read, is not an ase_msm report, or holds no scene.
    """
    row = _row(source)
    if row is not None:
        from ..io.results import read_provenance

        if not os.path.exists(row[0]):
            raise ValueError(f"{source}: {row[0]} does not exist")
        spec = read_provenance(*row).get("scene_spec")
        if not isinstance(spec, dict):
            raise ValueError(f"{source}: the row holds no scene")
        return json.loads(json.dumps(spec))
    try:
        with open(source) as handle:
            data = json.load(handle)
    except OSError as error:
        raise ValueError(f"{source}: cannot read: {error.strerror}") from None
    except json.JSONDecodeError as error:
        raise ValueError(f"{source}: not valid JSON: {error}") from None
    first = data[0] if isinstance(data, list) and data else data
    if not isinstance(first, dict):
        raise ValueError(f"{source}: not an ase-msm run report")
    spec = first.get("input", {}).get("scene") or first.get("scene_spec")
    if not isinstance(spec, dict):
        raise ValueError(f"{source}: holds no resolved scene (a report written before ase_msm recorded them, "
                         "or not an ase-msm run report)")
    return spec
