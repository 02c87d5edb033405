"""ase_msm: disordered mass-spring models of amorphous solids for ASE (Kot 2021).

The names below are imported on first use (PEP 562), so ``import ase_msm`` and the ASE
plugin hook (``ase_msm.io.plugin``, loaded whenever ASE reads or writes a file) stay cheap.

The package is in layers, each importing only from those below it (docs/architecture.md):
``base`` (checks, atomic files, threads) <- ``model`` (material, geometry, springs,
networks, RSA, pair search) <- ``kernel`` (backends, the linearised forces, the ASE
calculator) <- ``static`` (Krylov, multigrid, MSMNewton, guards) <- ``analysis`` (Hardy,
measures, elastic tensor, loads) <- ``tuning`` <- ``io`` (ASE io format, plugin, ase.db
rows, spring export and views) <- ``scenes`` <- ``cli``.
``import ase_msm`` registers the calculator name: ``get_calculator_class("msm")`` works.

Array names carry their shape as a suffix (matscipy's convention): ``_n`` per node, ``_p``
per spring, ``_m`` per probe, ``_f`` per free node; trailing digits are the component
axes, e.g. ``positions_n3``, ``pairs_p2``, ``virial_p6`` (Voigt), ``blocks_f33``.
"""
import importlib
from typing import TYPE_CHECKING

from . import _moved
from .io import plugin  # noqa: F401  (registers "msm" with ASE; imports only ASE)

_EXPORTS = {
    "ConvergenceError": "static.newton", "MSMNewton": "static.newton", "curvature_scale": "static.newton",
    "SolveError": "static.policy", "SingularError": "static.policy", "IllConditionedError": "static.policy",
    "UnstableError": "static.policy", "UnreachableError": "static.policy", "NotConvergedError": "static.policy",
    "HardyProbes": "analysis.hardy", "hardy_stresses": "analysis.hardy", "node_probes": "analysis.hardy",
    "von_mises": "analysis.hardy",
    "ElasticTensor": "analysis.elastic", "elastic_tensor": "analysis.elastic", "moduli": "analysis.elastic",
    "MSMCalculator": "kernel.calculator", "SpringCollapseError": "kernel.calculator",
    "Material": "model.material", "SpringTable": "model.springs",
    "Network": "model.network", "cubic_lattice_network": "model.network", "random_network": "model.network",
    "Scene": "scenes.spec", "SceneError": "scenes.spec", "load_scene": "scenes.spec", "run_scene": "scenes.run",
}
_MODULES = {"results": "io.results", "tuning": "tuning", "scenes": "scenes", "springview": "io.springview",
            "springexport": "io.springexport"}
_moved.install()  # ase_msm.static.newton, ase_msm.analysis.hardy, ...: the 0.1 paths, with a DeprecationWarning

__all__ = sorted([*_EXPORTS, *_MODULES, "__version__"])


def __getattr__(name):
    if name == "__version__":
        from .base.versions import package_version

        globals()[name] = package_version()
        return globals()[name]
    if name in _MODULES:
        return importlib.import_module(f".{_MODULES[name]}", __name__)
    if name in _moved.MOVED:  # ase_msm.analysis.hardy after a bare ``import ase_msm``: the 0.1 attribute
        _moved.warn(name, _moved.MOVED[name])
        return importlib.import_module(f".{_moved.MOVED[name]}", __name__)
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ase_msm' has no attribute {name!r}")


def __dir__():
    return __all__


if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from . import scenes, tuning  # noqa: F401
    from .analysis.elastic import ElasticTensor, elastic_tensor, moduli  # noqa: F401
    from .analysis.hardy import HardyProbes, hardy_stresses, node_probes, von_mises  # noqa: F401
    from .io import results, springexport, springview  # noqa: F401
    from .kernel.calculator import MSMCalculator, SpringCollapseError  # noqa: F401
    from .model.material import Material  # noqa: F401
    from .model.network import Network, cubic_lattice_network, random_network  # noqa: F401
    from .model.springs import SpringTable  # noqa: F401
    from .scenes.run import run_scene  # noqa: F401
    from .scenes.spec import Scene, SceneError, load_scene  # noqa: F401
    from .static.newton import ConvergenceError, MSMNewton, curvature_scale  # noqa: F401
    from .static.policy import (  # noqa: F401
        IllConditionedError,
        NotConvergedError,
        SingularError,
        SolveError,
        UnreachableError,
        UnstableError,
    )
