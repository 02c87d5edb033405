"""A scene's sections as dataclasses (``Scene`` and its tables), and TOML written from them.

Reading and validating a scene is ``spec``; the defaults and the meaning of each key are here.
"""
import dataclasses
import json
from dataclasses import dataclass, field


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
    angle: float = 0.0  # lattice: turned about z (degrees); the fracture measures' lattice axes turn with it (any kind)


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
class ShrinkageSpec:  # the shrinkage output's front (ase_msm.analysis.fracture.shrinkage; docs/fracture.md)
    strain: float = 0.011  # the shrinkage behind the front, in (0, 0.5)
    front_width: float = 1.0  # the shrinkage ramps up over this length behind the front (Å)
    steps: int = 24  # front positions from x = 0 to x = L + front_width
    substrate: float = 0.46  # nodes less than this above the lowest node are held: the substrate (Å)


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
        notch, budget (``ase_msm.analysis.fracture``; docs/fracture.md); the strengths and
        protocol of the shrinkage output too.
    shrinkage : ShrinkageSpec
        The shrinkage output's front: strain, front width, steps, substrate layer.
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
    shrinkage: ShrinkageSpec = field(default_factory=ShrinkageSpec)
    sweep: dict = field(default_factory=dict)

    def to_dict(self):
        return dataclasses.asdict(self)

    def to_toml(self):
        return to_toml(self.to_dict())


SECTIONS = {"network": NetworkSpec, "material": MaterialSpec, "stiffness": StiffnessSpec, "load": LoadSpec,
            "solver": SolverSpec, "hardy": HardySpec, "files": FilesSpec, "limits": LimitsSpec,
            "fracture": FractureSpec, "shrinkage": ShrinkageSpec}


def toml_value(value):
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {value!r} as TOML")


def to_toml(data):
    """A scene dict (``Scene.to_dict``) as TOML text that ``tomllib`` reads back to the same dict."""
    lines = [f"{k} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict) or k == "sweep"]
    for name, table in data.items():
        if isinstance(table, dict) and name != "sweep":
            lines.append(f"\n[{name}]")
            lines += [f"{k} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"
