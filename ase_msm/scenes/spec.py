"""A scene as data: dataclasses <-> TOML, validated with errors that name the file and key."""
import dataclasses
import itertools
import json
import sys

from ..analysis.fracture.driver import CONTROLS, PROTOCOLS, SCALINGS
from ..analysis.loads import BORDERS
from ..base.checks import FMAX_FLOOR
from ..model.material import Material
from ..model.strengths import CRITERIA, DISTRIBUTIONS
from ..tuning.registry import OPTIONS as TUNING_OPTIONS
from ..tuning.registry import VARIANTS as VARIANT_REGISTRY
from .outputs import OUTPUTS as OUTPUT_REGISTRY
from .outputs import UNLOADED, loaded
from .provenance import is_report, report_scene
from .sections import (  # noqa: F401
    SECTIONS,
    FilesSpec,
    FractureSpec,
    HardySpec,
    LimitsSpec,
    LoadSpec,
    MaterialSpec,
    NetworkSpec,
    Scene,
    SolverSpec,
    StiffnessSpec,
    to_toml,
    toml_value,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

OUTPUTS = tuple(OUTPUT_REGISTRY)  # the vocabulary of ``outputs = [...]`` (``outputs.OUTPUTS``)
VARIANTS = tuple(VARIANT_REGISTRY)  # ``stiffness.variant`` (``ase_msm.tuning.registry``)


class SceneError(ValueError):
    """A scene file or override that cannot be run; the message names the source and key.

    Parameters
    ----------
    message : str
        "<file or source>: <key> = <value>: <what is wrong>".
    """


CHOICES = {"network.kind": ("random", "lattice", "file"), "stiffness.variant": VARIANTS,
           "stiffness.density": ("bulk", "body"), "load.kind": ("expand", "uniaxial"),
           "load.borders": BORDERS, "solver.name": ("newton", "fire", "lbfgs"),
           "hardy.axis": (0, 1, 2), "hardy.component": (0, 1, 2, 3, 4, 5),
           "fracture.criterion": CRITERIA, "fracture.distribution": DISTRIBUTIONS, "fracture.protocol": PROTOCOLS,
           "fracture.control": CONTROLS, "fracture.scaling": SCALINGS, "fracture.pull": ("tension", "compression")}
POSITIVE = ("network.min_dist", "network.cutoff", "network.max_rejections", "network.spacing", "material.K",
            "solver.fmax", "solver.max_steps", "hardy.radius", "hardy.points", "files.slab",
            "fracture.strength", "fracture.modulus", "shrinkage.strain", "shrinkage.front_width", "shrinkage.steps",
            "shrinkage.substrate")
RANGES = {"fracture.width": (0.0, 2.0), "fracture.notch_depth": (0.0, 1.0), "fracture.drop_fraction": (0.0, 1.0),
          "shrinkage.strain": (0.0, 0.5)}  # [lo, hi)


def _fail(source, key, value, reason):
    """A SceneError naming the file, the key and the value as TOML writes it (true, not True)."""
    try:
        shown = toml_value(value)
    except TypeError:
        shown = repr(value)
    raise SceneError(f"{source}: {key} = {shown}: {reason}")


def _check_value(source, key, value, default):
    if key in CHOICES:
        if value not in CHOICES[key]:
            _fail(source, key, value, f"allowed values: {', '.join(map(str, CHOICES[key]))}")
        return value
    if isinstance(default, bool) or isinstance(default, str):
        if type(value) is not type(default):
            _fail(source, key, value, f"must be a {type(default).__name__}")
        return value
    if isinstance(default, (int, float)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
            _fail(source, key, value, "must be a number")
        if not abs(value) < float("inf"):
            _fail(source, key, value, "must be a finite number")
        if isinstance(default, int) and not isinstance(value, int):
            _fail(source, key, value, "must be an integer")
        if key in POSITIVE and not value > 0:
            _fail(source, key, value, "must be > 0")
        if key == "limits.memory_gb" and not value >= 0:
            _fail(source, key, value, "must be >= 0 (0: the memory free when the run starts)")
        if key in RANGES and not RANGES[key][0] <= value < RANGES[key][1]:
            _fail(source, key, value, f"must lie in [{RANGES[key][0]}, {RANGES[key][1]})")
        if key in ("fracture.max_breaks", "fracture.frames") and value < 0:
            _fail(source, key, value, "must be >= 0")
        if key == "solver.fmax" and value < FMAX_FLOOR:
            _fail(source, key, value, f"must be >= {FMAX_FLOOR:g} eV/Å (round-off keeps the forces above it)")
        return type(default)(value)
    if isinstance(default, list):
        kind = type(default[0]) if default else float
        if not (isinstance(value, list) and len(value) in (3, len(default)) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and (v > 0 or not default) for v in value)):
            _fail(source, key, value, "must be a list of three positive numbers" if default else
                  "must be [] or a point [x, y, z]")
        if not all(abs(v) < float("inf") for v in value):
            _fail(source, key, value, "must hold finite numbers")
        if kind is int and not all(float(v).is_integer() for v in value):
            _fail(source, key, value, "must be a list of three positive integers (nodes along each axis)")
        return [kind(v) for v in value]
    if isinstance(default, dict):
        if not isinstance(value, dict):
            _fail(source, key, value, "must be a table")
        return dict(value)
    raise AssertionError(key)  # pragma: no cover - every field has one of the types above


def _section(source, name, raw):
    cls = SECTIONS[name]
    if not isinstance(raw, dict):
        _fail(source, name, raw, "must be a table")
    defaults = cls()
    allowed = [f.name for f in dataclasses.fields(cls)]
    values = {}
    for key, value in raw.items():
        if key not in allowed:
            _fail(source, f"{name}.{key}", value, f"unknown key; allowed keys of [{name}]: {', '.join(allowed)}")
        values[key] = _check_value(source, f"{name}.{key}", value, getattr(defaults, key))
    return cls(**values)


def scene_from_dict(raw, source="<scene>"):
    """Validate a raw (TOML-shaped) dict and return a Scene."""
    allowed = [f.name for f in dataclasses.fields(Scene)]
    for key, value in raw.items():
        if key not in allowed:
            _fail(source, key, value, f"unknown key; allowed top-level keys: {', '.join(allowed)}")
    values = {name: _section(source, name, raw[name]) for name in SECTIONS if name in raw}
    name = raw.get("name", "scene")
    if not isinstance(name, str) or not name:
        _fail(source, "name", name, "must be a non-empty string")
    outputs = raw.get("outputs", Scene().outputs)
    if isinstance(outputs, str):
        outputs = [o.strip() for o in outputs.split(",") if o.strip()]
    if not isinstance(outputs, list):
        _fail(source, "outputs", outputs, f"must be a list of names from: {', '.join(OUTPUTS)}")
    for output in outputs:
        if output not in OUTPUTS:
            _fail(source, "outputs", output, f"unknown output; the vocabulary is: {', '.join(OUTPUTS)}")
    sweep = raw.get("sweep", {})
    if not isinstance(sweep, dict):
        _fail(source, "sweep", sweep, "must be a table of dotted keys -> lists of values")
    scene = Scene(name=name, outputs=list(dict.fromkeys(outputs)), sweep=dict(sweep), **values)
    _check_scene(scene, source)
    for key, values_ in sweep.items():
        if not isinstance(values_, list) or not values_:
            _fail(source, f"sweep.{key}", values_, "must be a non-empty list of values")
        for value in values_:  # each value must make a valid scene on its own
            override(dict(raw, sweep={}), key, value, source, f"sweep.{key}")
    return scene


def _check_scene(scene, source):
    for kind in dict.fromkeys(OUTPUT_REGISTRY[o].load for o in scene.outputs if OUTPUT_REGISTRY[o].load):
        if scene.load.kind != kind:
            needing = [o for o in scene.outputs if OUTPUT_REGISTRY[o].load == kind]
            _fail(source, "load.kind", scene.load.kind, f"outputs {needing} need load.kind = {kind!r}")
    periodic = [f"output {o}" for o in scene.outputs if OUTPUT_REGISTRY[o].periodic]
    variant = VARIANT_REGISTRY[scene.stiffness.variant]
    if variant.periodic:
        periodic.append(f"stiffness.variant = {variant.name!r}")
    if periodic and scene.network.kind != "file" and not scene.network.pbc:
        _fail(source, "network.pbc", scene.network.pbc, f"{', '.join(periodic)} needs a periodic network: network.pbc "
              "= true, or network.kind = 'file' with a periodic network file (random_network(..., pbc=True).save)")
    if scene.network.pbc and scene.network.kind == "file":
        _fail(source, "network.pbc", True, "applies to random and lattice networks; a file is periodic or not as saved")
    if scene.network.pbc and scene.network.angle != 0.0 and scene.network.kind == "lattice":
        _fail(source, "network.angle", scene.network.angle, "a rotated lattice does not tile its box: it is free only "
              "(network.pbc = false)")
    if scene.network.pbc and loaded(scene):
        _fail(source, "network.pbc", True, f"outputs {loaded(scene)} load the body at its borders; a periodic network "
              f"has none (it takes {', '.join(UNLOADED)})")
    if "fracture" in scene.outputs:
        _check_fracture(scene, source)
    if "shrinkage" in scene.outputs and scene.network.pbc:
        _fail(source, "network.pbc", True, "the shrinkage output holds a slab on its substrate at z = 0; a periodic "
              "network has no bottom face")
    if not -1.0 < scene.load.strain < 1.0:
        _fail(source, "load.strain", scene.load.strain, "must lie in (-1, 1)")
    if scene.network.kind == "file" and not scene.network.path:
        _fail(source, "network.path", "", "network.kind = 'file' needs a path")
    for key, value in scene.stiffness.options.items():  # every variant's options: a variant takes its own,
        if key not in TUNING_OPTIONS:                     # so one table serves a sweep over variants
            _fail(source, f"stiffness.options.{key}", value,
                  f"not a tuning option; allowed: {', '.join(TUNING_OPTIONS)}")
    try:
        material_of(scene)
    except ValueError as error:
        key = "material.E" if scene.material.E else "material.nu"
        _fail(source, key, getattr(scene.material, key.split(".")[1]), str(error))


def _check_fracture(scene, source):
    """The fracture output's test must be able to run and to break something."""
    if scene.network.pbc:
        _fail(source, "network.pbc", True, "the fracture output pulls the body at its x borders; a periodic "
              "network has none")
    f = scene.fracture
    if f.pull == "compression" and not f.compression:
        _fail(source, "fracture.pull", f.pull, "this load cannot break anything: springs break in tension only "
              "(set fracture.compression = true)")


def material_of(scene):
    """The scene's Material: from K and nu, or from E and nu when E is given."""
    m = scene.material
    return Material.from_E_nu(m.E, m.nu) if m.E else Material(K=m.K, nu=m.nu)


def parse_value(text):
    """A --set value: TOML syntax (0.4, true, [1, 2, 3], "x") or else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def override(raw, key, value, source="<scene>", label=None):
    """A validated Scene from ``raw`` with the dotted ``key`` set to ``value`` (raw is not changed)."""
    raw = _assign(json.loads(json.dumps(raw)), key, value, source, label)
    return raw, scene_from_dict(raw, source)


def _assign(raw, key, value, source, label=None):
    """``raw`` with the dotted ``key`` set to ``value`` (in place), the path checked, the value not."""
    parts = key.split(".")
    node = raw
    for part in parts[:-1]:
        if part not in node and part not in SECTIONS and part != "options":
            _fail(source, label or key, value, f"unknown section {part!r}; sections: {', '.join(SECTIONS)}")
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            _fail(source, label or key, value, f"{part!r} is not a table")
    node[parts[-1]] = value
    return raw


def load_scene(path, sets=(), outputs=None):
    """Read a scene file (TOML, or the scene stored in a JSON report or a row ``results.db@ID``,
    ``provenance.report_scene``); apply ``sets`` ("dotted.key=value" strings) and an ``outputs``
    list, then validate once (so the order of the sets does not matter).

    Parameters
    ----------
    path : str or path-like
        A TOML scene file, a JSON report or ``results.db@ID``.
    sets : sequence of str
        Overrides "dotted.key=value" (the value in TOML syntax), as ``ase-msm run --set``.
    outputs : list of str, optional
        Replaces the file's outputs.

    Returns
    -------
    raw : dict
        The file's content with the overrides applied (a sweep expands from it).
    scene : Scene
        The validated scene.

    Raises
    ------
    SceneError
        For a file that cannot be read or is not TOML, a malformed override, or any
        invalid key or value (the message names the file and key).
    """
    path = str(path)
    try:
        if is_report(path):  # a JSON report or a database row (FILE.db@ID): the scene it ran
            raw = report_scene(path)
        else:
            with open(path, "rb") as handle:
                raw = tomllib.load(handle)
    except OSError as error:
        raise SceneError(f"{path}: cannot read: {error.strerror}") from error
    except tomllib.TOMLDecodeError as error:
        raise SceneError(f"{path}: not valid TOML: {error}") from error
    except ValueError as error:
        raise SceneError(str(error)) from error
    if outputs is not None:
        raw["outputs"] = outputs
    for item in sets:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise SceneError(f"{path}: --set {item!r}: expected dotted.key=value")
        raw = _assign(raw, key.strip(), parse_value(text.strip()), f"{path} (--set {item})")
    return raw, scene_from_dict(raw, path)


def sweep_points(raw, scene, source="<scene>"):
    """[(point, Scene)] over the product of the sweep's value lists (one point without a sweep)."""
    keys = list(scene.sweep)
    base = dict(raw, sweep={})
    points = []
    for combo in itertools.product(*(scene.sweep[k] for k in keys)):
        current = base
        for key, value in zip(keys, combo):
            current, _ = override(current, key, value, source, f"sweep.{key}")
        points.append((dict(zip(keys, combo)), scene_from_dict(current, source)))
    return points
