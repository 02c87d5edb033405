"""A scene as data: dataclasses <-> TOML, validated with errors that name the file and key."""
import dataclasses
import itertools
import json
import sys
from dataclasses import dataclass, field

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


@dataclass
class NetworkSpec:
    kind: str = "random"
    box: list = field(default_factory=lambda: [10.0, 10.0, 10.0])
    min_dist: float = 0.46
    cutoff: float = 0.885
    seed: int = 1
    max_rejections: int = 10_000
    shape: list = field(default_factory=lambda: [10, 10, 10])
    spacing: float = 1.0
    path: str = ""
    pbc: bool = False  # random or lattice: a periodic network (every node inner; outputs kl_score, elastic)


@dataclass
class MaterialSpec:
    K: float = 100.0
    nu: float = 0.25
    E: float = 0.0  # 0: not given; E and nu then define the material instead of K and nu


@dataclass
class StiffnessSpec:
    variant: str = "k const"
    density: str = "bulk"
    options: dict = field(default_factory=dict)


@dataclass
class LoadSpec:
    kind: str = "expand"
    strain: float = 0.01
    borders: str = "frozen"


@dataclass
class SolverSpec:
    name: str = "newton"
    fmax: float = 1e-8
    max_steps: int = 1000


@dataclass
class HardySpec:
    radius: float = 1.5  # in units of the mean spring length <L>
    points: int = 61
    axis: int = 0
    through: list = field(default_factory=list)  # a point of the line; empty: the box centre
    component: int = 1


@dataclass
class FractureSpec:  # the fracture output's test (ase_msm.analysis.fracture; docs/fracture.md)
    criterion: str = "strain"
    compression: bool = False  # springs break in compression too
    distribution: str = "uniform"
    strength: float = 0.01  # the characteristic strength (strain, or force in eV/Å)
    width: float = 0.5  # uniform: relative width, in [0, 2)
    modulus: float = 4.0  # weibull: the modulus m
    seed: int = 1  # the strengths' own seed
    protocol: str = "weakest"
    control: str = "displacement"
    scaling: str = "linear"
    pull: str = "tension"  # the grips pull (tension) or push (compression) along x
    notch_depth: float = 0.25  # edge notch from y = 0 at x = L/2, as a fraction of the box's y
    notch_angle: float = 0.0  # degrees from the mode I orientation (the y axis), toward +x
    max_breaks: int = 0  # the break budget (0: none)
    drop_fraction: float = 0.1  # stop when the load falls below this fraction of its peak
    frames: int = 0  # a damage frame every this many breaks (0: the last only)


@dataclass
class FilesSpec:
    prefix: str = "scene"
    slab: float = 1.0  # spring_forces: thickness of the slab through the middle (z), in Angstrom


@dataclass
class LimitsSpec:
    memory_gb: float = 0.0  # the most a run may need at its peak (GB); 0: the memory free when it starts


@dataclass
class Scene:
    """One experiment as data: a network, a material, a stiffness variant, a load, a solver, outputs.

    ``load_scene`` reads one from TOML (the tables below are its sections); ``scene_from_dict``
    validates a dict; ``run_scene`` runs only the effects its outputs need.  Units are ASE's
    (Å, eV/Å^3 for the moduli, eV/Å for ``solver.fmax``).

    Attributes
    ----------
    name : str
        Printed in the log and the report.
    outputs : list of str
        What to measure, from ``OUTPUTS`` (bulk_stress, hardy_line, hardy_nodes, strain_line,
        kl_score, young, poisson, spring_forces, trajectory, elastic).
    network : NetworkSpec
        ``kind`` "random", "lattice" or "file"; box (Å), min_dist, cutoff (Å), seed,
        max_rejections; shape, spacing (lattice); path (file); pbc.
    material : MaterialSpec
        K (eV/Å^3) and nu, or E (eV/Å^3, > 0) and nu.
    stiffness : StiffnessSpec
        ``variant`` from ``VARIANTS``, ``density`` "bulk" or "body" (Eq. 15), tuning ``options``.
    load : LoadSpec
        ``kind`` "expand" or "uniaxial", ``strain``, ``borders``.
    solver : SolverSpec
        ``name`` "newton", "fire" or "lbfgs", ``fmax`` (eV/Å), ``max_steps``.
    hardy : HardySpec
        Probe ``radius`` (in <L>), ``points``, ``axis`` and ``through`` of the line, stress ``component``.
    files : FilesSpec
        File ``prefix`` and the ``slab`` thickness (Å) of spring_forces.
    limits : LimitsSpec
        ``memory_gb``: the peak memory allowed (0: the machine's free memory).
    fracture : FractureSpec
        The fracture output's test: criterion, strength distribution, protocol, control,
        notch, budget (``ase_msm.analysis.fracture``; docs/fracture.md).
    sweep : dict
        {"dotted.key": [values]}: a grid of scenes (``run_sweep``).
    """

    name: str = "scene"
    outputs: list = field(default_factory=lambda: ["bulk_stress"])
    network: NetworkSpec = field(default_factory=NetworkSpec)
    material: MaterialSpec = field(default_factory=MaterialSpec)
    stiffness: StiffnessSpec = field(default_factory=StiffnessSpec)
    load: LoadSpec = field(default_factory=LoadSpec)
    solver: SolverSpec = field(default_factory=SolverSpec)
    hardy: HardySpec = field(default_factory=HardySpec)
    files: FilesSpec = field(default_factory=FilesSpec)
    limits: LimitsSpec = field(default_factory=LimitsSpec)
    fracture: FractureSpec = field(default_factory=FractureSpec)
    sweep: dict = field(default_factory=dict)

    def to_dict(self):
        return dataclasses.asdict(self)

    def to_toml(self):
        return to_toml(self.to_dict())


SECTIONS = {"network": NetworkSpec, "material": MaterialSpec, "stiffness": StiffnessSpec, "load": LoadSpec,
            "solver": SolverSpec, "hardy": HardySpec, "files": FilesSpec, "limits": LimitsSpec,
            "fracture": FractureSpec}
CHOICES = {"network.kind": ("random", "lattice", "file"), "stiffness.variant": VARIANTS,
           "stiffness.density": ("bulk", "body"), "load.kind": ("expand", "uniaxial"),
           "load.borders": BORDERS, "solver.name": ("newton", "fire", "lbfgs"),
           "hardy.axis": (0, 1, 2), "hardy.component": (0, 1, 2, 3, 4, 5),
           "fracture.criterion": CRITERIA, "fracture.distribution": DISTRIBUTIONS, "fracture.protocol": PROTOCOLS,
           "fracture.control": CONTROLS, "fracture.scaling": SCALINGS, "fracture.pull": ("tension", "compression")}
POSITIVE = ("network.min_dist", "network.cutoff", "network.max_rejections", "network.spacing", "material.K",
            "solver.fmax", "solver.max_steps", "hardy.radius", "hardy.points", "files.slab",
            "fracture.strength", "fracture.modulus")
RANGES = {"fracture.width": (0.0, 2.0), "fracture.notch_depth": (0.0, 1.0), "fracture.drop_fraction": (0.0, 1.0)}  # [lo, hi)


def _fail(source, key, value, reason):
    """A SceneError naming the file, the key and the value as TOML writes it (true, not True)."""
    try:
        shown = _toml_value(value)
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
    if scene.network.pbc and loaded(scene):
        _fail(source, "network.pbc", True, f"outputs {loaded(scene)} load the body at its borders; a periodic network "
              f"has none (it takes {', '.join(UNLOADED)})")
    if "fracture" in scene.outputs:
        _check_fracture(scene, source)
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


def _toml_value(value):
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {value!r} as TOML")


def to_toml(data):
    """A scene dict (``Scene.to_dict``) as TOML text that ``tomllib`` reads back to the same dict."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict) or k == "sweep"]
    for name, table in data.items():
        if isinstance(table, dict) and name != "sweep":
            lines.append(f"\n[{name}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"
