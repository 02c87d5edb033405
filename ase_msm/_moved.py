"""The module paths of ase_msm 0.1 (a flat package), kept for one release.

``import ase_msm.solve`` (or ``from ase_msm.hardy import ...``) still works and gives the
module at its new place, with a DeprecationWarning naming that place.  A finder on
``sys.meta_path`` answers only the old names below; nothing else is touched.
"""
import importlib
import importlib.abc
import importlib.util
import sys
import warnings

MOVED = {
    "checks": "base.checks", "files": "base.atomic", "threads": "base.threads",
    "material": "model.material", "geometry": "model.geometry", "springs": "model.springs",
    "network": "model.network", "rsa": "model.rsa", "pairs": "model.pairs",
    "state": "kernel.state", "forces": "kernel.forces", "reference": "kernel.reference",
    "jacobian": "kernel.jacobian", "calculator": "kernel.calculator",
    "krylov": "static.krylov", "multigrid": "static.multigrid", "solve": "static.newton", "guards": "static.guards",
    "hardy": "analysis.hardy", "measures": "analysis.measures", "elastic": "analysis.elastic",
    "loads": "analysis.loads", "tuning.elastic": "tuning.calibrate",
    "aseio": "io.aseio", "plugin": "io.plugin", "results": "io.results", "springexport": "io.springexport",
    "springview": "io.springview", "cli_args": "cli.args", "scenes.cli": "cli.scene_commands",
    "scenes.files": "scenes.writers",
}  # old name -> new name, both below ``ase_msm.``; ase_msm.kernel and ase_msm.cli are packages now


def warn(old, new, stacklevel=3):
    warnings.warn(f"ase_msm.{old} moved to ase_msm.{new}; the old name goes in the next release",
                  DeprecationWarning, stacklevel=stacklevel)


class _Alias(importlib.abc.Loader):
    def __init__(self, old, new):
        self.old, self.new = old, new

    def create_module(self, spec):
        warn(self.old, self.new, stacklevel=8)
        module = importlib.import_module(f"ase_msm.{self.new}")
        self.spec = module.__spec__
        return module

    def exec_module(self, module):
        module.__spec__ = self.spec  # already executed at its new place; the import machinery set the alias's spec


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        old = fullname[len("ase_msm."):] if fullname.startswith("ase_msm.") else None
        if old not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, _Alias(old, MOVED[old]))


def install():
    if not any(isinstance(finder, _Finder) for finder in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
