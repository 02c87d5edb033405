"""Outputs -> the effects (computations) they need, in run order, with a cost estimate.

``cache_keys`` says what each shareable effect depends on: the runner reuses a sweep's
earlier result under the same key, and the estimate of a sweep counts each key once.
"""
import json

import numpy as np

from .spec import UNLOADED_OUTPUTS, material_of

SCALED = {"bulk_stress": "bulk_stress scaled", "hardy_line": "line stress scaled",
          "strain_line": "line strain scaled"}
RELAXED = {"bulk_stress": "bulk_stress", "hardy_line": "line stress", "strain_line": "line strain",
           "hardy_nodes": "node stress", "young": "young", "poisson": "poisson",
           "spring_forces": "spring_forces", "trajectory": "trajectory"}
# seconds per effect on the paper cube (6,860 nodes, 54k springs), this machine, one BLAS thread
CUBE_SPRINGS = 54_000
SECONDS = {"network": 0.2, "stiffness": 0.01, "tuning kL-tune": 0.1, "tuning ikL-tune": 0.8, "kl_score": 0.007,
           "bonds line": 0.035, "load": 0.002, "bulk_stress scaled": 0.003, "line stress scaled": 0.012,
           "line strain scaled": 0.01, "relax newton": 0.1, "relax fire": 0.6, "relax lbfgs": 0.6,
           "bonds nodes": 0.5, "bulk_stress": 0.003, "line stress": 0.012, "line strain": 0.01,
           "node stress": 0.04, "young": 0.003, "poisson": 0.002, "spring_forces": 1.0, "trajectory": 0.03,
           "elastic": 0.8}  # elastic: a periodic 10^3 cell (49k springs), Krylov, D = 0
FIXED = ("bonds line", "line stress scaled", "line strain scaled", "line stress", "line strain")
# relaxation time ~ springs^GROWTH (Newton: its Krylov iterations grow too; FIRE / LBFGS: steps ~ the box side)
GROWTH = {"newton": 1.3, "fire": 4.0 / 3.0, "lbfgs": 4.0 / 3.0}


def key(*parts) -> str:
    return json.dumps(parts, sort_keys=True, default=str)


def cache_keys(scene) -> dict:
    """{effect: key} for the effects a sweep shares: the spec sections each one reads."""
    net = key(scene.network)
    variant = scene.stiffness.variant
    table = key(net, scene.material, variant if variant == "k const" else "kL const", scene.stiffness.density)
    tuned = key(table, scene.stiffness)
    keys = {"network": net, "stiffness": table, "bonds line": key(net, scene.hardy),
            "relax": key(tuned, scene.load, scene.solver), "bonds nodes": key(net, "nodes", scene.hardy.radius)}
    if variant in ("kL-tune", "ikL-tune"):
        keys[f"tuning {variant}"] = tuned
    return keys


def effects(scene):
    """The names of the effects ``scene`` needs, in the order the runner takes them."""
    outputs = scene.outputs
    plan = ["network", "stiffness"]
    if scene.stiffness.variant in ("kL-tune", "ikL-tune"):
        plan.append(f"tuning {scene.stiffness.variant}")
    plan += [o for o in UNLOADED_OUTPUTS if o in outputs]
    if not [o for o in outputs if o not in UNLOADED_OUTPUTS]:
        return plan
    if "hardy_line" in outputs or "strain_line" in outputs:
        plan.append("bonds line")
    plan.append("load")
    plan += [SCALED[o] for o in SCALED if o in outputs]
    plan.append("relax")
    if "hardy_nodes" in outputs:
        plan.append("bonds nodes")
    plan += [RELAXED[o] for o in RELAXED if o in outputs]
    return plan


def size(scene):
    """Estimated (nodes, springs) of the scene's network."""
    net = scene.network
    if net.kind == "lattice":
        nodes = int(np.prod(net.shape))
        return nodes, 9 * nodes
    if net.kind == "file":
        from ..model.network import Network

        network = Network.load(net.path)
        return len(network), len(network.springs)
    nodes = 6.86 * float(np.prod(net.box)) * (0.46 / net.min_dist) ** 3
    return int(nodes), int(nodes * 7.88 * (net.cutoff / net.min_dist * 0.46 / 0.885) ** 3)


def _relax_factor(scene):
    """How much harder than the paper cube's 1 % expansion at nu = 0.25 the relaxation is: D != 0
    (a second pass per force call), a large K / G towards nu = 0.5 (more Krylov iterations and
    Newton steps) and a large strain (more Newton steps).  Fitted to the Figure 3 sweep (10 %
    compression; CPU s measured / estimated: nu 0.49 11.0 / 11.9, 0.25 0.20 / 0.20, 0 0.36 /
    0.40, -0.99 0.49 / 0.40)."""
    nu = material_of(scene).nu
    stiffness_ratio = (1 + nu) / (1 - 2 * nu) / 2.5  # (K / G) / (K / G at nu = 0.25)
    factor = max(stiffness_ratio, 1.0) * (1.0 if abs(nu - 0.25) < 1e-12 else 2.0)
    return factor * (1.0 + max(np.log10(abs(scene.load.strain) / 0.01), 0.0))


def estimate(scene, seen=None):
    """[(effect, seconds)]: the cube's figures scaled by the spring count (the Hardy line's are
    fixed); with ``seen`` (a set of cache keys) an effect a sweep already ran costs 0."""
    nodes, springs = size(scene)
    scale = springs / CUBE_SPRINGS
    keys = cache_keys(scene)
    rows = []
    for name in effects(scene):
        if seen is not None and name in keys:
            if keys[name] in seen:
                rows.append((name, 0.0))
                continue
            seen.add(keys[name])
        if name == "relax":
            seconds = SECONDS[f"relax {scene.solver.name}"] * scale ** GROWTH[scene.solver.name] * _relax_factor(scene)
        else:
            seconds = SECONDS[name] * (1.0 if name in FIXED else scale)
        rows.append((name, seconds))
    return rows


def sweep_seconds(scenes) -> float:
    """The estimated seconds of a sweep's scenes, each shared effect counted once."""
    seen = set()
    return sum(seconds for scene in scenes for _, seconds in estimate(scene, seen))


def describe(scene):
    """The --plan text: what would run, and roughly how long it takes here."""
    nodes, springs = size(scene)
    rows = estimate(scene)
    mechanics = (f"; load {scene.load.kind} {scene.load.strain}; solver {scene.solver.name} to fmax "
                 f"{scene.solver.fmax:g}" if "relax" in effects(scene) else "; no load, no relaxation")
    lines = [f"scene {scene.name!r}: outputs {', '.join(scene.outputs)}",
             f"network ~{nodes} nodes, ~{springs} springs{' (periodic)' if scene.network.pbc else ''}; "
             f"variant {scene.stiffness.variant}{mechanics}"]
    lines += [f"  {name:<22} ~{seconds:8.3f} s" for name, seconds in rows]
    lines.append(f"  {'total':<22} ~{sum(s for _, s in rows):8.3f} s  (estimate from the paper cube on this "
                 "machine, scaled by the spring count and, for the relaxation, by nu, D and the strain)")
    return "\n".join(lines)
