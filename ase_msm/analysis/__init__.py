"""The analysis layer: what a state measures.

``hardy`` (bond values, Hardy stress and strain at probes: Eq. 16), ``measures`` (kL-score,
deviations, expansion theory, E and nu of a block), ``elastic`` (the 6 x 6 elastic tensor of a
periodic network), ``loads`` (the expansion and uniaxial loads of the paper's scenes).
"""
