"""The kernel layer: forces from positions.

``forces`` holds the spring arrays, ``KernelPass`` (forces, energy, virial in one pass) and
the backend registry ``BACKENDS``: ``compiled`` (numba, the default), ``simd`` (numba in
blocks with vectorised square roots and divisions) and ``reference`` (numpy).  A new backend is one module with ``evaluate()`` and one line in ``BACKENDS``.
``jacobian`` is the linearised forces (Newton, elastic tensor), ``calculator`` the ASE
calculator over them, ``state`` ASE's change detection.  Imports ``model`` and ``base``.
"""
import importlib as _importlib
import warnings as _warnings


def __getattr__(name):  # ase_msm.kernel was the compiled module in 0.1: its names, deprecated
    compiled = _importlib.import_module(".compiled", __name__)
    if name.startswith("__") or not hasattr(compiled, name):
        raise AttributeError(f"module 'ase_msm.kernel' has no attribute {name!r}")
    _warnings.warn(f"ase_msm.kernel.{name} moved to ase_msm.kernel.compiled.{name}; the old name goes in the "
                   "next release", DeprecationWarning, stacklevel=2)
    return getattr(compiled, name)
