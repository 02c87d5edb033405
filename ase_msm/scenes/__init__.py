"""Scenes: a declarative experiment (network, material, variant, load, solver, outputs) that
computes only what its outputs need.  ``load_scene`` reads a TOML file, ``run_scene`` runs it,
``run_sweep`` runs a sweep's grid, ``plan.describe`` prints what would run.

Which outputs exist and what they need: ``outputs.OUTPUTS``; the effects they are computed
by: ``effects.EFFECTS``.  The loads and measures live below (``loads``, ``measures``); they are re-exported here for
the code that imported them from the former ``scenes`` module.
"""
from ..analysis.loads import expand, uniaxial_atoms
from ..analysis.measures import deviation, uniform_expansion_theory
from ..base.counters import COUNTS
from .effects import line_points
from .run import run_scene
from .spec import OUTPUTS, VARIANTS, Scene, SceneError, load_scene, scene_from_dict
from .sweep import run_sweep

__all__ = ["COUNTS", "OUTPUTS", "VARIANTS", "Scene", "SceneError", "deviation", "expand", "line_points",
           "load_scene", "run_scene", "run_sweep", "scene_from_dict", "uniaxial_atoms", "uniform_expansion_theory"]
