"""Outputs -> the effects (computations) they need, in run order, with a cost estimate."""
import numpy as np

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
           "node stress": 0.04, "young": 0.003, "poisson": 0.002, "spring_forces": 1.0, "trajectory": 0.03}
FIXED = ("bonds line", "line stress scaled", "line strain scaled", "line stress", "line strain")


def effects(scene):
    """The names of the effects ``scene`` needs, in the order the runner takes them."""
    outputs = scene.outputs
    plan = ["network", "stiffness"]
    if scene.stiffness.variant in ("kL-tune", "ikL-tune"):
        plan.append(f"tuning {scene.stiffness.variant}")
    if "kl_score" in outputs:
        plan.append("kl_score")
    if not [o for o in outputs if o != "kl_score"]:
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
        from ..network import Network

        network = Network.load(net.path)
        return len(network), len(network.springs)
    nodes = 6.86 * float(np.prod(net.box)) * (0.46 / net.min_dist) ** 3
    return int(nodes), int(nodes * 7.88 * (net.cutoff / net.min_dist * 0.46 / 0.885) ** 3)


def estimate(scene):
    """[(effect, seconds)]: the cube's figures scaled by the spring count (the Hardy line's are fixed)."""
    nodes, springs = size(scene)
    scale = springs / CUBE_SPRINGS
    rows = []
    for name in effects(scene):
        key = f"relax {scene.solver.name}" if name == "relax" else name
        seconds = SECONDS[key] * (1.0 if name in FIXED else scale)
        if name == "relax" and scene.material.nu != 0.25:
            seconds *= 2.0  # D != 0: a dispersive pass per force call and a few more Newton steps
        rows.append((name, seconds))
    return rows


def describe(scene):
    """The --plan text: what would run, and roughly how long it takes here."""
    nodes, springs = size(scene)
    rows = estimate(scene)
    lines = [f"scene {scene.name!r}: outputs {', '.join(scene.outputs)}",
             f"network ~{nodes} nodes, ~{springs} springs; variant {scene.stiffness.variant}; "
             f"load {scene.load.kind} {scene.load.strain}; solver {scene.solver.name} to fmax {scene.solver.fmax:g}"]
    lines += [f"  {name:<22} ~{seconds:8.3f} s" for name, seconds in rows]
    lines.append(f"  {'total':<22} ~{sum(s for _, s in rows):8.3f} s  (estimate from the paper cube on this "
                 "machine, scaled by the spring count)")
    return "\n".join(lines)
