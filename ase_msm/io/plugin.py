"""ase_msm's hooks into ASE's public plugin interfaces: the io format and the calculator name.

``network_format`` (entry-point group ``ase.ioformats``) registers the io format
``msm-network``: ``ase.io.read("net.npz")``, ``ase gui net.npz`` and ``ase convert net.npz
net.traj`` open a file written by ``Network.save`` (reader and writer in ``ase_msm.io.aseio``);
ASE 3.30 lists it under ase_msm in ``ase info --plugins``.

``register_calculator()`` puts the name "msm" into ASE's calculator registry
(``register_calculator_class``; ASE 3.30 has no calculator entry point).  ``import ase_msm``
calls it, and so does every ``import ase.io`` (its entry point imports the package), so
``get_calculator_class("msm")`` works in any process that has ase_msm installed.  Until
``ase_msm.kernel.calculator`` is imported the name holds ``MSMCalculatorLoader``, a stand-in that
loads it on first use: calling it builds an MSMCalculator, ``isinstance`` and class
attributes answer for MSMCalculator.  Importing ``ase_msm.kernel.calculator`` (directly, or through
any ase_msm use that builds a calculator, e.g. ``ase.io.read("net.npz")``) replaces the
stand-in with the class itself.  This module imports only ASE, as ASE loads it whenever it
sets up its io formats: numba and the kernel load on first use.
"""
from ase.calculators.calculator import external_calculators, register_calculator_class
from ase.utils.plugins import ExternalIOFormat

NAME = "msm"

network_format = ExternalIOFormat(
    desc="ase_msm mass-spring network (Network.save .npz: nodes, springs, inner mask)",
    code="1S",
    module="ase_msm.io.aseio",
    ext="npz",
)


class _LoadOnUse(type):
    """Metaclass of the stand-in: each use imports ase_msm.kernel.calculator and forwards to MSMCalculator."""

    def _target(cls):
        from ..kernel.calculator import MSMCalculator

        return MSMCalculator

    def __call__(cls, *args, **kwargs):
        return cls._target()(*args, **kwargs)

    def __instancecheck__(cls, instance):
        return isinstance(instance, cls._target())

    def __subclasscheck__(cls, subclass):
        return issubclass(subclass, cls._target())

    def __getattr__(cls, name):
        return getattr(cls._target(), name)


class MSMCalculatorLoader(metaclass=_LoadOnUse):
    """What ``get_calculator_class("msm")`` gives before ``ase_msm.kernel.calculator`` is
    imported: calling it returns an ``MSMCalculator`` (see the module docstring)."""

    stand_in = True  # the mark by which ase_msm.kernel.calculator replaces it with the class


def register_calculator() -> None:
    """Register the stand-in as ASE's calculator "msm" unless the name is taken (by the
    class itself, once ``ase_msm.kernel.calculator`` is imported)."""
    if external_calculators.get(NAME) is None:
        register_calculator_class(NAME, MSMCalculatorLoader)


register_calculator()
