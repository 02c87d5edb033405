"""Shared plumbing with no physics: value checks (``checks``), atomic file writes
(``atomic``), BLAS thread pinning (``threads``).  Imports nothing from ase_msm."""
