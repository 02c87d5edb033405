"""The paper's experiments as scenes (the same as examples/scenes/*.toml): Section 4's cube,
Section 6's block and the demo.  ``ase-msm demo / cube / variants / young`` run them
(``ase_msm.cli.paper_commands``)."""
from .spec import scene_from_dict

BLOCK = [35.0, 7.5, 7.5]
CUTOFFS = (0.70, 0.75, 0.80, 0.85, 0.885, 0.95, 1.0)



def cube(seed=1, variant="k const", K=100.0, nu=0.25, strain=0.01, fmax=1e-8,
         outputs=("kl_score", "bulk_stress", "hardy_line", "strain_line")):
    """examples/scenes/cube.toml: Section 4's cube (Figures 4-5)."""
    return scene_from_dict(dict(name="cube", outputs=list(outputs), files=dict(prefix="cube"),
                                network=dict(kind="random", box=[10.0, 10.0, 10.0], min_dist=0.46, cutoff=0.885,
                                             seed=seed),
                                material=dict(K=K, nu=nu), stiffness=dict(variant=variant),
                                load=dict(kind="expand", strain=strain),
                                solver=dict(name="newton", fmax=fmax, max_steps=1000)))


def block(seed=1, variant="kL const", nu=0.25, strain=-0.01, cutoff=0.885, outputs=("young", "poisson")):
    """examples/scenes/block.toml: Section 6's block (E by Eq. 24, nu measured)."""
    return scene_from_dict(dict(name="block", outputs=list(outputs),
                                network=dict(box=BLOCK, min_dist=0.46, cutoff=cutoff, seed=seed),
                                material=dict(K=100.0, nu=nu), stiffness=dict(variant=variant),
                                load=dict(kind="uniaxial", strain=strain, borders="frozen"),
                                solver=dict(name="newton", fmax=1e-8, max_steps=1000)))


def metric(report, path):
    """``report["metrics"][section][name]`` for ``path = (section, name)``."""
    return report["metrics"][path[0]][path[1]]


def swept(scene, sweep):
    """(raw, Scene) of ``scene`` with ``sweep`` ({dotted key: values}) added."""
    raw = scene.to_dict()
    raw["sweep"] = sweep
    return raw, scene_from_dict(raw)


def demo_scene(seed=1, fmax=1e-6, prefix="cube"):
    """``ase-msm demo``: the paper cube, k const, 1 % expansion, FIRE; bulk stress and trajectory."""
    return scene_from_dict(dict(name="demo", outputs=["bulk_stress", "trajectory"], files=dict(prefix=prefix),
                                network=dict(seed=seed), solver=dict(name="fire", fmax=fmax, max_steps=100_000)))
