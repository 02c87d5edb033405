"""The static-solution layer: equilibrium under a load.

``newton`` (MSMNewton, the ASE optimizer on the linearised forces), ``policy`` (the one solve
policy of every linear solve: iterative, direct LU fallback, SolveError reasons), ``constraints``
(ASE constraints as per-node projectors), ``krylov`` (compiled CG and BiCGSTAB), ``operator`` (the matrix-free Newton operator), ``multigrid`` (the optional
pyamg preconditioner), ``guards`` (inverted springs, zero modes, condition estimates).
"""
