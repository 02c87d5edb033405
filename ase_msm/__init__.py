"""ase_msm: disordered mass-spring models of amorphous solids for ASE (Kot 2021).

The names below are imported on first use (PEP 562), so ``import ase_msm`` and the ASE
plugin hook (``ase_msm.plugin``, loaded whenever ASE reads or writes a file) stay cheap.
``import ase_msm`` registers the calculator name: ``get_calculator_class("msm")`` works.

Array names carry their shape as a suffix (matscipy's convention): ``_n`` per node, ``_p``
per spring, ``_m`` per probe, ``_f`` per free node; trailing digits are the component
axes, e.g. ``positions_n3``, ``pairs_p2``, ``virial_p6`` (Voigt), ``blocks_f33``.
"""
import importlib
from typing import TYPE_CHECKING

from . import plugin  # noqa: F401  (registers "msm" with ASE; imports only ASE)

_EXPORTS = {
    "ConvergenceError": "solve", "MSMNewton": "solve", "curvature_scale": "solve",
    "HardyProbes": "hardy", "hardy_stresses": "hardy", "node_probes": "hardy", "von_mises": "hardy",
    "MSMCalculator": "calculator", "SpringCollapseError": "calculator",
    "Material": "material", "SpringTable": "springs",
    "Network": "network", "cubic_lattice_network": "network", "random_network": "network",
}
_MODULES = ("results", "tuning")

__all__ = sorted([*_EXPORTS, *_MODULES, "__version__"])


def _version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ase_msm")  # single source: pyproject.toml
    except PackageNotFoundError:  # a source tree that was never installed
        return "0+unknown"


def __getattr__(name):
    if name == "__version__":
        globals()[name] = _version()
        return globals()[name]
    if name in _MODULES:
        return importlib.import_module(f".{name}", __name__)
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ase_msm' has no attribute {name!r}")


def __dir__():
    return __all__


if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from . import results, tuning  # noqa: F401
    from .calculator import MSMCalculator, SpringCollapseError  # noqa: F401
    from .hardy import HardyProbes, hardy_stresses, node_probes, von_mises  # noqa: F401
    from .material import Material  # noqa: F401
    from .network import Network, cubic_lattice_network, random_network  # noqa: F401
    from .solve import ConvergenceError, MSMNewton, curvature_scale  # noqa: F401
    from .springs import SpringTable  # noqa: F401
