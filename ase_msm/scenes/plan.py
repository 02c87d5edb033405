"""Outputs -> the effects (computations) they need, in run order, with a cost estimate.

``cache_keys`` says what each shareable effect depends on: the runner reuses a sweep's
earlier result under the same key, and the estimate of a sweep counts each key once.
"""
import functools
import json
import math
import os
import time

import numpy as np

from ..base.memory import free_memory, gigabytes
from ..tuning.registry import VARIANTS
from .effects import EFFECTS
from .outputs import OUTPUTS, loaded
from .spec import SceneError, material_of


class MemoryLimitError(SceneError):
    """A scene whose estimated peak memory exceeds what it may use (the message has both figures)."""

CUBE_SPRINGS = 54_000  # the paper cube, on which EFFECTS' seconds were measured
# the relaxation on the paper cube by solver (seconds; FIRE / LBFGS to fmax 1e-5), growing as
# springs x the longest side in node spacings (Newton: its Krylov iterations; FIRE / LBFGS: its
# steps grow with the distance a disturbance travels): 16^3 cube 0.61-0.81 s / 0.66 s estimated,
# the 35 x 7.5 x 7.5 block 1.1 / 0.69, docs/scale.md's 60^3 108 / 133 and 97^3 808 / 914 (CPU s)
RELAX_SECONDS = {"newton": 0.1, "fire": 0.3, "lbfgs": 0.3}
MIN_EFFECT_SECONDS = 0.005  # the interpreter's share of any effect (a 4^3 cube: 0.18 s CPU for 12 effects)
CUBE_SIDE = 10.0 / 0.46  # the paper cube's side in node spacings (min_dist)
NETWORK_GROWTH = 1.25  # RSA to 10^4 consecutive rejections: 0.4-0.55 s at 10^3, 2.7-3.0 s at 16^3 (CPU, load 11)


PROBE_SECONDS = 0.053  # machine_speed's probe, CPU s, on the machine and at the speed the figures here were fitted


@functools.lru_cache(maxsize=None)
def machine_speed() -> float:
    """How many times slower this machine runs now than the one the effects' seconds were
    measured on (> 1: slower): a probe of the same kinds of work (a small network's RSA and pair
    search, kernel passes at D != 0), best of 3, once per process (~0.1 s).  A shared or
    virtual machine's speed wanders by up to 2x over minutes (the paper cube 0.30-0.45 s here),
    which the fixed figures cannot follow."""
    from ..kernel.forces import KernelPass, SpringArrays
    from ..model.network import random_network

    network = random_network(box=(4.0, 4.0, 4.0), seed=1)
    arrays = SpringArrays(network.springs, 0.3)
    best = float("inf")
    for _ in range(3):
        start = time.process_time()
        random_network(box=(4.0, 4.0, 4.0), seed=2)
        for _ in range(100):
            KernelPass(network.positions, arrays)
        best = min(best, time.process_time() - start)
    return best / PROBE_SECONDS


def key(*parts) -> str:
    return json.dumps(parts, sort_keys=True, default=str)


def cache_keys(scene) -> dict:
    """{effect: key} for the effects a sweep shares: the spec sections each one reads."""
    net = key(scene.network)
    variant = VARIANTS[scene.stiffness.variant]
    table = key(net, scene.material, variant.rule, scene.stiffness.density)
    tuned = key(table, scene.stiffness)
    keys = {"network": net, "stiffness": table, "bonds line": key(net, scene.hardy),
            "relax": key(tuned, scene.load, scene.solver), "bonds nodes": key(net, "nodes", scene.hardy.radius)}
    if variant.method is not None:
        keys[f"tuning {variant.name}"] = tuned
    return keys


def effects(scene):
    """The names of the effects ``scene`` needs, in the order the runner takes them: the
    network, its table, the variant's tuning, each output's effects, and the load and the
    relaxation when an output loads the body (``outputs.OUTPUTS``)."""
    variant = VARIANTS[scene.stiffness.variant]
    needed = {"network", "stiffness"} | ({f"tuning {variant.name}"} if variant.method is not None else set())
    for output in scene.outputs:
        needed.update(OUTPUTS[output].effects)
    if loaded(scene):
        needed.update(("load", "relax"))
    return [name for name in EFFECTS if name in needed]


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


def _side(scene):
    """The network's longest side in node spacings."""
    net = scene.network
    if net.kind == "lattice":
        return float(max(net.shape))
    if net.kind == "file":
        return CUBE_SIDE * (size(scene)[1] / CUBE_SPRINGS) ** (1 / 3)
    return max(net.box) / net.min_dist


def _relax_factor(scene):
    """How much harder than the paper cube's 1 % expansion at nu = 0.25 the relaxation is: D != 0
    (a second pass per force call: x1.8), a uniaxial load (it shears: x2), a large K / G towards
    nu = 0.5 (more Krylov iterations: x (K/G ratio)^0.6 under a uniaxial load; under an
    expansion from x1 at 1 % strain to that at 10 %), a small K / G towards nu = -1 (x its
    inverse to the power 1/4) and a large strain (1 + log10(strain / 1 %)).  Fitted to CPU
    seconds measured / estimated on a quiet machine (AMD EPYC, 2026-12-21, before the speed
    probe's correction): the cube at 1 % expansion, nu 0.25 0.10 / 0.10, 8^3 nu 0.4 0.09 / 0.07;
    the block nu 0.25 1.31 / 1.38, nu 0.4 4.8 / 4.6, 20 x 5 x 5 nu 0.25, 0.4, -0.5 0.23 / 0.20,
    0.59 / 0.67, 0.74 / 0.64; Figure 3's 10 % compression on 8^3, nu 0.25 0.16 / 0.16, nu 0.4
    0.67 / 0.55, and on 10^3 at nu 0.49 9.0 / 5.5."""
    nu = material_of(scene).nu
    decades = min(max(np.log10(abs(scene.load.strain) / 0.01), 0.0), 1.0)
    uniaxial = scene.load.kind == "uniaxial"
    exponent = 1.0 if uniaxial else decades
    ratio = (1 + nu) / (1 - 2 * nu) / 2.5  # (K / G) / (K / G at nu = 0.25)
    stiffness_ratio = ratio ** (0.6 * exponent) if ratio >= 1.0 else (1.0 / ratio) ** (0.25 * exponent)
    dispersive = 1.0 if abs(nu - 0.25) < 1e-12 else 1.8
    return (dispersive * (2.0 if uniaxial else 1.0) * stiffness_ratio
            * (1.0 + max(np.log10(abs(scene.load.strain) / 0.01), 0.0)))


FRACTURE_SECONDS_PER_SPRING = 9e-6  # per break and spring (relaxations, ratios, component search): docs/fracture.md
FRACTURE_BREAKS = 63.0  # breaks to failure of a notched bar of 1,000 springs; x (springs / 1000)^(2/3): its section


def fracture_seconds(scene, springs):
    """The fracture test: seconds per break (~ the springs) times the breaks, ``max_breaks`` or
    those of a crack across the section (the 12k-spring notched bar: 332; 20 breaks there 1.9
    CPU s measured / 2.2 estimated); x1.5 at D != 0."""
    breaks = FRACTURE_BREAKS * (springs / 1000.0) ** (2.0 / 3.0)
    if scene.fracture.max_breaks:
        breaks = min(breaks, scene.fracture.max_breaks)
    dispersive = 1.0 if abs(material_of(scene).nu - 0.25) < 1e-12 else 1.5
    return FRACTURE_SECONDS_PER_SPRING * springs * breaks * dispersive


SHRINKAGE_BREAK_FRACTION = 0.1  # breaks per spring as a front crosses a slab (8-10 %: docs/fracture.md)
SHRINKAGE_SECONDS_PER_SPRING = 1.7e-6  # per break and spring (a thin slab relaxes in few Krylov iterations)


def shrinkage_seconds(scene, springs):
    """The shrinkage test: breaks (a fraction of the springs, or ``max_breaks``) times seconds per break."""
    breaks = SHRINKAGE_BREAK_FRACTION * springs
    if scene.fracture.max_breaks:
        breaks = min(breaks, scene.fracture.max_breaks)
    return SHRINKAGE_SECONDS_PER_SPRING * springs * breaks


def estimate(scene, seen=None):
    """[(effect, CPU seconds)]: the cube's figures scaled by the spring count (``Effect.base`` does
    not scale: the Hardy line's, a plot's) and by this machine's speed now (``machine_speed``);
    with ``seen`` (a set of cache keys) an effect a sweep already ran costs 0."""
    nodes, springs = size(scene)
    scale, speed = springs / CUBE_SPRINGS, machine_speed()
    keys = cache_keys(scene)
    rows = []
    for name in effects(scene):
        if seen is not None and name in keys:
            if keys[name] in seen:
                rows.append((name, 0.0))
                continue
            seen.add(keys[name])
        if name == "relax":
            seconds = RELAX_SECONDS[scene.solver.name] * scale * _side(scene) / CUBE_SIDE * _relax_factor(scene)
            if scene.solver.name != "newton":  # first-order steps ~ the decades of force reduction (1e-5: 5)
                seconds *= max(np.log10(1.0 / scene.solver.fmax), 1.0) / 5.0
        elif name == "network" and scene.network.kind == "random":  # a fixed rejection count: slower per node as it grows
            seconds = EFFECTS[name].base + EFFECTS[name].seconds * scale ** NETWORK_GROWTH
        elif name == "fracture":
            seconds = fracture_seconds(scene, springs)
        elif name == "shrinkage":
            seconds = shrinkage_seconds(scene, springs)
        else:
            seconds = EFFECTS[name].base + EFFECTS[name].seconds * scale
        rows.append((name, max(seconds, MIN_EFFECT_SECONDS) * speed))
    return rows


# Peak memory: the interpreter with numpy, scipy, ase and the compiled kernels loaded
# (BASE_BYTES; matplotlib adds PLOT_BYTES for an output that draws), plus bytes per spring
# at the peak of each effect (the network, its table and the atoms alive then included),
# fitted to the peak RSS of fresh processes on the example scenes at two sizes
# (``benchmarks/bench_memory.py``; the table is in docs/scenes.md) and, for the network and
# the Newton relaxation, to docs/scale.md's 12M-spring peak (226 B per spring).  An effect
# not listed holds no more than the network does.
BASE_BYTES = 230e6
PLOT_BYTES = 60e6
BYTES_PER_SPRING = {"network": 200.0, "tuning kL-tune": 400.0, "tuning ikL-tune": 1500.0,
                    "tuning elastic-tune": 1500.0, "elastic": 1500.0, "bonds nodes": 1800.0, "node stress": 1800.0,
                    "spring_forces": 400.0, "trajectory": 300.0}
RELAX_BYTES_PER_SPRING = {"newton": 230.0, "fire": 200.0, "lbfgs": 500.0}


def peak_memory(scene) -> float:
    """Estimated peak resident memory (bytes) of running ``scene``: ``BASE_BYTES`` (and
    ``PLOT_BYTES`` if an output draws) plus the largest per-spring figure among the effects
    it needs (the Hardy node matrix grows with the probe radius cubed)."""
    _, springs = size(scene)
    per_spring = max(_bytes_per_spring(scene, name) for name in effects(scene))
    draws = any(suffix.endswith(".png") for o in scene.outputs for suffix in OUTPUTS[o].files)
    return BASE_BYTES + (PLOT_BYTES if draws else 0.0) + per_spring * springs


def _bytes_per_spring(scene, name):
    if name == "relax":
        return RELAX_BYTES_PER_SPRING[scene.solver.name]
    figure = BYTES_PER_SPRING.get(name, BYTES_PER_SPRING["network"])
    if name in ("bonds nodes", "node stress"):
        figure = BYTES_PER_SPRING["network"] + (figure - BYTES_PER_SPRING["network"]) * (scene.hardy.radius / 1.5) ** 3
    return figure


def check_memory(scene, free=None):
    """Refuse (MemoryLimitError) a scene whose estimated peak exceeds the memory allowed:
    ``limits.memory_gb`` if set, else the machine's free memory (``free``: bytes, for tests)."""
    need = peak_memory(scene)
    limit_gb = scene.limits.memory_gb
    allowed = limit_gb * 1e9 if limit_gb > 0 else (free_memory() if free is None else free)
    if need > allowed:
        nodes, springs = size(scene)
        where = (f"the limit limits.memory_gb = {limit_gb:g}" if limit_gb > 0 else
                 f"the {gigabytes(allowed)} this machine has free")
        raise MemoryLimitError(
            f"scene {scene.name!r}: ~{nodes} nodes, ~{springs} springs need about {gigabytes(need)} at the peak "
            f"(estimate, plan.peak_memory), more than {where}; make the network smaller, or set "
            f"limits.memory_gb = {math.ceil(need / 1e8 * 1.2) / 10:g} (--memory-limit GB) to run it anyway")
    return need


def wall_seconds(cpu_seconds: float) -> float:
    """What ``cpu_seconds`` of single-threaded work takes in wall time at the current load:
    x (load average + 1) / cores when the cores are oversubscribed."""
    return cpu_seconds * max(1.0, (os.getloadavg()[0] + 1.0) / (os.cpu_count() or 1))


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
    lines.append(f"  {'total':<22} ~{sum(s for _, s in rows):8.3f} s  (CPU; figures of the paper cube scaled by the "
                 "spring count and, for the relaxation, by nu, D and the strain, and by this machine's speed now: "
                 f"x{machine_speed():.2f})")
    lines.append(f"  {'wall time now':<22} ~{wall_seconds(sum(s for _, s in rows)):8.3f} s  (at the load average "
                 f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores: the estimate x max(1, (load + 1) / cores))")
    lines.append(f"  {'peak memory':<22} ~{peak_memory(scene) / 1e9:8.3f} GB (estimate; {gigabytes(free_memory())} free "
                 "now" + (f", limit {scene.limits.memory_gb:g} GB" if scene.limits.memory_gb > 0 else "") + ")")
    try:
        check_memory(scene)
    except MemoryLimitError as error:
        lines.append(f"  REFUSED at run time: {error}")
    return "\n".join(lines)
