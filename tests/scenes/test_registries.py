"""The registries: scene outputs and their effects, tuning variants, and what derives from them
(plan and run cannot drift; a variant's D reaches the calculator)."""
import pytest

from ase_msm.base.counters import COUNTS
from ase_msm.scenes import SceneError, run_scene, scene_from_dict
from ase_msm.scenes.effects import EFFECTS
from ase_msm.scenes.outputs import OUTPUTS
from ase_msm.scenes.plan import effects, estimate
from ase_msm.tuning.registry import OPTIONS, PAPER_VARIANTS, VARIANTS, variant

SMALL = dict(network=dict(box=[5.0, 5.0, 5.0], seed=5), files=dict(prefix="reg"))


def test_every_output_names_registered_effects_and_every_effect_is_used():
    used = {"network", "stiffness", "load", "relax"} | {f"tuning {v.name}" for v in VARIANTS.values() if v.method}
    for output in OUTPUTS.values():
        assert set(output.effects) <= set(EFFECTS), output.name
        used |= set(output.effects)
    assert used == set(EFFECTS)  # no effect that no scene can ask for


@pytest.mark.parametrize("name", [o for o in OUTPUTS if not OUTPUTS[o].periodic])
def test_run_takes_exactly_the_planned_effects_of_each_output(name, tmp_path, monkeypatch):
    """For each output alone: the effects that ran are the plan's, in its order, the
    estimate covers the same list, and only that output's metrics are filed."""
    monkeypatch.chdir(tmp_path)
    load = dict(kind="uniaxial") if OUTPUTS[name].load == "uniaxial" else {}
    budget = dict(fracture=dict(max_breaks=3)) if name == "fracture" else {}  # a few breaks show the contract
    scene = scene_from_dict(dict(SMALL, outputs=[name], load=load, solver=dict(fmax=1e-6), **budget))
    report = run_scene(scene)
    assert report["effects"] == effects(scene) == [e for e, _ in estimate(scene)]
    assert list(report["metrics"]) == [name]
    assert sorted(report["files"]) == ([name] if OUTPUTS[name].files else [])
    assert ("relax" in report["effects"]) == (not (OUTPUTS[name].unloaded or OUTPUTS[name].own_load))


def test_metrics_are_filed_in_the_order_their_effects_finish():
    scene = scene_from_dict(dict(SMALL, outputs=["strain_line", "bulk_stress", "kl_score", "hardy_line"]))
    assert list(run_scene(scene)["metrics"]) == ["kl_score", "bulk_stress", "hardy_line", "strain_line"]


def test_the_variant_registry_names_what_scenes_accept():
    assert PAPER_VARIANTS == ("k const", "kL const", "kL-tune", "ikL-tune") and set(PAPER_VARIANTS) < set(VARIANTS)
    assert set(OPTIONS) == {o for v in VARIANTS.values() for o in v.options}
    with pytest.raises(ValueError, match="variant='kl-tune'; choose one of k const, kL const"):
        variant("kl-tune")
    with pytest.raises(SceneError, match="stiffness.variant = .kl-tune.: allowed values: k const, kL const, kL-tune"):
        scene_from_dict(dict(SMALL, stiffness=dict(variant="kl-tune")))


def test_elastic_tune_needs_a_periodic_network():
    with pytest.raises(SceneError, match="stiffness.variant = 'elastic-tune' needs a periodic network"):
        scene_from_dict(dict(SMALL, outputs=["kl_score"], stiffness=dict(variant="elastic-tune")))


@pytest.mark.parametrize("nu", [0.4, -0.5])
def test_elastic_tune_scene_carries_its_calibrated_D_into_the_calculator(nu):
    """The scene variant: the relaxed tensor of the tuned periodic network, computed with the
    calibrated D (not the material's), gives the material's K and nu."""
    scene = scene_from_dict(dict(name="cell", outputs=["elastic"], network=dict(box=[4.0, 4.0, 4.0], seed=3, pbc=True),
                                 material=dict(K=100.0, nu=nu), stiffness=dict(variant="elastic-tune")))
    tunings = COUNTS["tuning"]
    report = run_scene(scene)
    assert report["effects"] == ["network", "stiffness", "tuning elastic-tune", "elastic"] == effects(scene)
    assert COUNTS["tuning"] == tunings + 1
    elastic, D = report["metrics"]["elastic"], report["tuning"]["D"]
    assert report["state"]["D"] == D and abs(D - report["state"]["material"].D) > 1e-3
    assert elastic["K_ratio"] == pytest.approx(1.0, rel=1e-6) and elastic["nu"] == pytest.approx(nu, abs=1e-5)
    untuned = run_scene(scene_from_dict(dict(scene.to_dict(), stiffness=dict(variant="kL const"))))
    assert abs(untuned["metrics"]["elastic"]["K_ratio"] - 1) > 0.01


def test_surface_tune_scene_reads_the_sliding_block_with_its_calibrated_D():
    """A free bar under sliding holds with surface-tune (a small calibration through the scene's
    options): the calculator gets the calibrated D, and the 'uniaxial' output reads E and nu."""
    scene = scene_from_dict(dict(name="bar", outputs=["uniaxial", "young"], network=dict(box=[12.0, 4.0, 4.0], seed=2),
                                 material=dict(K=100.0, nu=-0.5), load=dict(kind="uniaxial", borders="sliding"),
                                 stiffness=dict(variant="surface-tune", options=dict(cell_side=4.0,
                                                                                    slab=[9.0, 5.0, 2.5]))))
    report = run_scene(scene)
    assert report["state"]["D"] == report["tuning"]["D"] != pytest.approx(report["state"]["material"].D, abs=1e-3)
    uniaxial = report["metrics"]["uniaxial"]
    assert uniaxial["E_ratio"] == pytest.approx(1.0, abs=0.1) and uniaxial["nu"] == pytest.approx(-0.5, abs=0.03)
    assert set(report["metrics"]) == {"uniaxial", "young"}
