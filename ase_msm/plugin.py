"""ase_msm's hook into ASE's public plugin interface (entry-point group ``ase.ioformats``).

``network_format`` registers the io format ``msm-network``: ``ase.io.read("net.npz")``,
``ase gui net.npz`` and ``ase convert net.npz net.traj`` open a file written by
``Network.save`` (reader and writer in ``ase_msm.aseio``).  ASE loads this module whenever
it sets up its io formats, so it imports nothing but ASE's ExternalIOFormat; ASE 3.30
also lists the format under ase_msm in ``ase info --plugins``.  The calculator registers
itself by name (``get_calculator_class("msm")``) when ``ase_msm.calculator`` is imported,
which reading a network file does.  See docs/ase.md for why there is no calculator entry
point.
"""
from ase.utils.plugins import ExternalIOFormat

network_format = ExternalIOFormat(
    desc="ase_msm mass-spring network (Network.save .npz: nodes, springs, inner mask)",
    code="1S",
    module="ase_msm.aseio",
    ext="npz",
)
