"""Fracture: springs that break under a quasi-static load.

``driver`` (the quasi-static test, FractureRun), ``loading`` (Loading, FractureResult), ``topology``
(load path, fragments, loose nodes), ``history`` (the break rows, written as they happen),
``specimens`` (notched bars, fibre bundles, chains), ``cracks`` (anisotropy of the broken
springs, crack kink angle, burst-size law).  The strengths live beside the spring table
(``model.strengths``); breaking itself is ``kernel.breakable``.  See docs/fracture.md.
"""
