"""The io layer: files, databases and viewers.

``aseio`` (the ``msm-network`` format), ``plugin`` (ASE's entry points: the io format and the
"msm" calculator name), ``results`` (ase.db rows), ``springview`` (force parts per spring,
fields and plots for ase gui), ``springexport`` (springs as bonds for OVITO / ParaView).
"""
