"""The displacements ASE's constraints allow, per node: the projectors MSMNewton solves on."""
import numpy as np
from ase.constraints import FixAtoms, FixCartesian, FixedLine, FixedPlane

SUPPORTED = (FixAtoms, FixCartesian, FixedPlane, FixedLine)


def _removed_directions(constraint):
    """Unit vectors of the displacements ``constraint`` forbids (k, 3)."""
    if isinstance(constraint, FixCartesian):
        return np.eye(3)[constraint.mask]
    if isinstance(constraint, FixedPlane):
        return constraint.dir[None, :]
    return np.linalg.svd(constraint.dir[None, :])[2][1:]  # FixedLine: the plane normal to the line


def allowed_projectors(atoms):
    """Per-node orthogonal projectors (N, 3, 3) onto the displacements atoms' constraints allow.

    Constraints on the same node combine by intersecting their allowed subspaces.
    """
    P_n33 = np.tile(np.eye(3), (len(atoms), 1, 1))
    for constraint in atoms.constraints:
        if not isinstance(constraint, SUPPORTED):
            names = ", ".join(c.__name__ for c in SUPPORTED)
            raise ValueError(f"MSMNewton supports the constraints {names}; got {constraint!r}")
        index = np.unique(constraint.index)
        if isinstance(constraint, FixAtoms):
            P_n33[index] = 0.0
            continue
        for r in _removed_directions(constraint):
            q_k3 = P_n33[index] @ r  # r's part inside the allowed subspace
            qq_k = np.einsum("ki,ki->k", q_k3, q_k3)
            cut = qq_k > 1e-12
            P_n33[index[cut]] -= q_k3[cut, :, None] * q_k3[cut, None, :] / qq_k[cut, None, None]
    return P_n33
