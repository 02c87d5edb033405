"""The model layer: what a network *is*.

``material`` (K, nu, E <-> C, D: Eqs 5-13), ``geometry`` (the one place spring vectors are
formed, free or periodic), ``springs`` (the spring table, Eq. 15 rules), ``network``
(random and lattice networks, save/load), ``rsa`` (random sequential addition), ``pairs``
(cell-list pair search).  Imports only ``base``.
"""
