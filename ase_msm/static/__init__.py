"""The static-solution layer: equilibrium under a load.

``newton`` (MSMNewton, the ASE optimizer on the linearised forces), ``krylov`` (compiled CG
and BiCGSTAB), ``operator`` (the matrix-free Newton operator), ``multigrid`` (the optional
pyamg preconditioner), ``guards`` (inverted springs, zero modes, condition estimates).
"""
