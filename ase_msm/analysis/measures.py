"""What the scenes and the tuning measure, one named function per quantity.

    kl_score                   Eq. 20, the kL-score of the inner nodes
    deviation                  Eqs 17-19, RMS deviation about the mean or a reference
    uniform_expansion_theory   Section 4, the stress of a uniform expansion
    young_modulus              Eq. 24, E from the forces through the three mid-planes
    plain_modulus              E as F_x / A over the imposed strain (no lateral correction)
    plane_forces               the normal force through each mid-plane
    lateral_poisson            nu from the lateral strain in the middle of a compressed block
    displacement_gradient      the least-squares affine displacement gradient of some nodes
    bulk_stress                the virial stress of the bulk springs over the bulk volume
"""
import numpy as np

from ..base.checks import plain


def balance_score(vector_n3, scale_n, inner_n):
    """The mean over inner nodes with scale_n > 0 of |vector_n| / scale_n (Eq. 20's ratio)."""
    use = np.flatnonzero(inner_n & (scale_n > 0))
    if not use.size:
        raise ValueError("the network has no inner node with a stiff spring; S_kL is undefined")
    v_u3 = vector_n3[use]
    return float(np.mean(np.sqrt(np.einsum("ij,ij->i", v_u3, v_u3)) / scale_n[use]))


def check_table(network, springs):
    """ValueError unless the spring table is for the network's nodes."""
    if springs.n_nodes != len(network):
        raise ValueError(f"spring table is for {springs.n_nodes} nodes, the network has {len(network)}")


def kl_score(network, springs) -> float:
    """S_kL of Eq. 20: the mean over inner nodes n of |sum_b k_b L_b| / sum_b k_b |L_b|.

    L_b is the vector from n to the other node of spring b at the network's positions;
    inner nodes without a stiff spring are left out.
    """
    check_table(network, springs)
    a_p, b_p = springs.pairs_p2.T
    n = springs.n_nodes
    d_p3 = springs.vectors(network.positions, network.cell)
    kd_p3 = springs.stiffness_p[:, None] * d_p3
    kl_p = springs.stiffness_p * np.linalg.norm(d_p3, axis=1)
    sum_n3 = np.stack([np.bincount(a_p, kd_p3[:, c], n) - np.bincount(b_p, kd_p3[:, c], n)
                       for c in range(3)], axis=1)
    return balance_score(sum_n3, np.bincount(a_p, kl_p, n) + np.bincount(b_p, kl_p, n), network.inner)


def deviation(values, reference=None):
    """Eq. 17 (reference None: about the mean) or Eqs 18-19 (about ``reference``): an RMS."""
    values = np.asarray(values, dtype=np.float64)
    reference = values.mean() if reference is None else reference
    return float(np.sqrt(np.mean((values - reference) ** 2)))


def uniform_expansion_theory(material, strain):
    """Cauchy stress of a uniform expansion by ``strain`` of an isotropic MSM.

    sigma = 3 K eps (1 + eps) / (1 + eps)^3: the spring forces grow with the rest
    length (factor 1 + eps), the volume with (1 + eps)^3.  First order: 3 K eps.
    """
    return 3.0 * material.K * strain / (1.0 + strain) ** 2


def plane_forces(atoms, axis_position=None):
    """Normal force through the mid-plane of each axis, (F_x, F_y, F_z), tension positive.

    The force that the part beyond the plane x_i = c exerts on the part before it, summed
    over the springs that cross the plane: F_i = -sum_p S_p |u_p,i| (u_p the unit vector).
    ``axis_position`` defaults to the cell's mid-planes.
    """
    calc = atoms.calc
    S_p, L_p = calc.spring_tensions(atoms)
    x = atoms.positions
    a, b = calc.arrays.a_p, calc.arrays.b_p
    c = 0.5 * atoms.cell.lengths() if axis_position is None else np.asarray(axis_position, dtype=np.float64)
    forces = np.empty(3)
    for i in range(3):
        crossing = (x[a, i] - c[i]) * (x[b, i] - c[i]) < 0
        forces[i] = -np.sum(S_p[crossing] * np.abs(x[b, i] - x[a, i])[crossing] / L_p[crossing])
    return forces


def young_modulus(forces, box, strain, nu):
    """Eq. 24: E = (F_x/A_yz - nu (F_y/A_xz + F_z/A_xy)) / (dx/L_x), reference areas."""
    Lx, Ly, Lz = box
    return (forces[0] / (Ly * Lz) - nu * (forces[1] / (Lx * Lz) + forces[2] / (Lx * Ly))) / strain


def plain_modulus(forces, box, strain):
    """E as the axial force over the reference cross-section, F_x / A_yz, over the strain."""
    return forces[0] / (box[1] * box[2]) / strain


def lateral_poisson(reference_n3, positions_n3, box, middle=1.0 / 3.0):
    """nu = -(eps_yy + eps_zz) / (2 eps_xx) in the middle of a block loaded along x.

    The displacement gradient G is the least-squares affine fit u = G X + c over the nodes
    whose reference x lies in the central ``middle`` fraction of the block (far from the
    clamps, so close to uniaxial stress); eps_ii = G_ii.  Returns (nu, eps_xx, eps_lateral).
    """
    X = np.asarray(reference_n3, dtype=np.float64)
    centre = 0.5 * float(box[0])
    mid = np.abs(X[:, 0] - centre) <= 0.5 * middle * float(box[0])
    if np.count_nonzero(mid) < 4:
        raise ValueError(f"middle={plain(middle)} leaves {np.count_nonzero(mid)} nodes; need at least 4 to fit a strain")
    G = displacement_gradient(X, positions_n3, mid)
    eps_xx, eps_lateral = G[0, 0], 0.5 * (G[1, 1] + G[2, 2])
    if eps_xx == 0:
        raise ValueError("the block has no axial strain in its middle; nu is undefined")
    return float(-eps_lateral / eps_xx), float(eps_xx), float(eps_lateral)


def displacement_gradient(reference_n3, positions_n3, select_n):
    """G (3, 3) of the least-squares affine fit u = G X + c over the nodes ``select_n``
    (u = positions - reference); ValueError if fewer than 4 nodes are selected."""
    X = np.asarray(reference_n3, dtype=np.float64)[select_n]
    if len(X) < 4:
        raise ValueError(f"{len(X)} nodes selected; need at least 4 to fit a strain")
    u = np.asarray(positions_n3, dtype=np.float64)[select_n] - X
    design = np.hstack([X - X.mean(axis=0), np.ones((len(X), 1))])
    return np.linalg.lstsq(design, u, rcond=None)[0][:3].T  # u_i = G_ij X_j + c_i


def bulk_stress(atoms, network, strain=0.0):
    """Virial stress (Voigt) of the springs with midpoints in the bulk region over its volume,
    the region scaled by 1 + ``strain`` (a uniform expansion)."""
    lo, hi = network.bulk_region()
    volume = float(np.prod(hi - lo)) * (1.0 + strain) ** 3
    return atoms.calc.region_stress(atoms, network.bulk_springs(), volume)
