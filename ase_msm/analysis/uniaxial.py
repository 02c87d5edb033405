"""A uniaxial measurement that is uniaxial: E and nu of a body whose lateral faces are free.

Section 6 freezes the x-borders of the block: they hold the lateral contraction, so near
them the stress is not uniaxial, and Eq. 24 corrects for the lateral forces with the nu it
assumes.  Here instead

* the load (``sliding_atoms``) holds the nodes within ``cutoff`` of either x-face in x only
  (``FixCartesian``), so every face can contract; three more fixed coordinates (one node in
  x, y, z, one more in y) take away the rigid motions the x-holds leave (translations in y, z,
  rotation about x), and nothing else;
* E and nu are read in a middle window of the body (``middle_response``): the axial stress
  is the normal force through the window's centre plane over the cross-section, the strains
  are the least-squares displacement gradient of the window's nodes (``measures.
  displacement_gradient``).  Neither the imposed strain nor an assumed nu enters.

``window_study`` gives E and nu for windows of several lengths: the distance from the held
faces at which they stop changing is the convergence study of docs/delivers.md.
"""
import numpy as np
from ase.constraints import FixAtoms, FixCartesian

from ..kernel.calculator import MSMCalculator
from .measures import displacement_gradient, plane_forces

MIDDLE = 1.0 / 3.0  # the default window: the middle third of the length


def _nearest(positions_n3, point, exclude=()):
    d = np.linalg.norm(positions_n3 - point, axis=1)
    d[list(exclude)] = np.inf
    return int(np.argmin(d))


def sliding_constraints(positions_n3, box, cutoff):
    """Constraints holding the nodes within ``cutoff`` of the x-faces in x only, plus the
    minimal pin: the held node nearest the centre of the x = 0 face in x, y and z, and the
    held node nearest the top of that face's centre line in y (no rotation about x).
    Returns (constraints, held mask)."""
    box = np.asarray(box, dtype=np.float64)
    x = positions_n3[:, 0]
    held = (x < cutoff) | (x > box[0] - cutoff)
    if np.count_nonzero(x < cutoff) < 2 or np.count_nonzero(x > box[0] - cutoff) < 1:
        raise ValueError(f"box {tuple(box)} with cutoff {cutoff}: an x-face holds fewer than two nodes")
    face = np.where(held & (x < cutoff), 0.0, np.inf)
    pin = _nearest(positions_n3 + face[:, None], np.array([0.0, box[1] / 2, box[2] / 2]))
    spin = _nearest(positions_n3 + face[:, None], np.array([0.0, box[1] / 2, box[2]]), exclude=(pin,))
    slide = held.copy()
    slide[[pin, spin]] = False
    return [FixCartesian(slide, (True, False, False)), FixAtoms(indices=[pin]),
            FixCartesian([spin], (True, True, False))], held


def sliding_atoms(network, springs, strain, D, bending=0.0):
    """The body stretched along x by 1 + ``strain`` between x-faces that hold x only.

    Parameters
    ----------
    network : Network
        A free body spanning [0, box] along x (any cross-section).
    springs : SpringTable
        Its springs.
    strain : float
        The imposed axial strain of the held x-layers (negative: compression).
    D : float
        The kernel's dispersion (a calibrating variant's D, or the material's).
    bending : float
        A curvature kappa (1/Å) imposed as well: the held x-layers are rotated about the
        y axis through the box centre, u_x = -kappa (x - Lx/2)(z - Lz/2) (pure bending,
        the z > Lz/2 side shortened for kappa > 0).

    Returns
    -------
    ase.Atoms
        Scaled (not relaxed), with the constraints and an MSMCalculator.
    """
    if not np.isfinite(strain) or not np.isfinite(bending):
        raise ValueError(f"strain={strain!r}, bending={bending!r} must be finite")
    atoms = network.make_atoms(constrained=False)
    constraints, _ = sliding_constraints(network.positions, network.box, network.cutoff)
    atoms.set_constraint(constraints)
    atoms.calc = MSMCalculator(springs, D=D)
    X = network.positions
    x = X[:, 0] * (1.0 + strain) - bending * (X[:, 0] - network.box[0] / 2) * (X[:, 2] - network.box[2] / 2)
    atoms.positions[:, 0] = x
    return atoms


def window(reference_n3, box, middle=MIDDLE):
    """Bool mask of the nodes whose reference x lies in the central ``middle`` fraction."""
    if not 0.0 < middle <= 1.0:
        raise ValueError(f"middle={middle!r} must be a fraction in (0, 1]")
    centre = 0.5 * float(box[0])
    return np.abs(np.asarray(reference_n3)[:, 0] - centre) <= 0.5 * middle * float(box[0])


def middle_response(atoms, reference_n3, box, area=None, middle=MIDDLE):
    """E and nu of a body loaded along x, read in its middle window.

    Parameters
    ----------
    atoms : ase.Atoms
        The relaxed body with its MSMCalculator.
    reference_n3 : array (N, 3)
        The unloaded positions.
    box : array (3,)
        The body's box (the window is centred at box[0] / 2).
    area : float, optional
        The cross-section the axial force spreads over (default box[1] * box[2]; a cylinder:
        pi R^2).
    middle : float
        The window's length as a fraction of box[0].

    Returns
    -------
    dict
        ``E`` = (F_x / area) / eps_xx, ``nu`` = -(eps_yy + eps_zz) / (2 eps_xx), the window's
        ``eps_xx``, ``eps_yy``, ``eps_zz``, the axial ``stress`` F_x / area and ``nodes``.
    """
    box = np.asarray(box, dtype=np.float64)
    area = float(box[1] * box[2]) if area is None else float(area)
    mask = window(reference_n3, box, middle)
    G = displacement_gradient(reference_n3, atoms.positions, mask)
    stress = plane_forces(atoms, box / 2)[0] / area
    exx, eyy, ezz = G[0, 0], G[1, 1], G[2, 2]
    if exx == 0:
        raise ValueError("the window has no axial strain; E and nu are undefined")
    return dict(E=float(stress / exx), nu=float(-(eyy + ezz) / (2.0 * exx)), eps_xx=float(exx), eps_yy=float(eyy),
                eps_zz=float(ezz), stress=float(stress), nodes=int(np.count_nonzero(mask)))


def window_study(atoms, reference_n3, box, area=None, middles=(0.1, 0.2, 1.0 / 3.0, 0.5, 0.7, 0.9)):
    """``middle_response`` for windows of several lengths: {middle: (E, nu)}."""
    out = {}
    for middle in middles:
        r = middle_response(atoms, reference_n3, box, area, middle)
        out[float(middle)] = (r["E"], r["nu"])
    return out


def bending_modulus(atoms, reference_n3, box, second_moment, middle=MIDDLE):
    """E of a beam in pure bending about y: M / (I kappa), read in the middle window.

    M = sum over the springs crossing the centre plane x = box[0]/2 of the axial force times
    (z - z_c) at the crossing point (z_c the box centre; exact statics in equilibrium); kappa
    from the least-squares fit u_x = c + e x + g z + h y - kappa x z + ... over the window's
    nodes (the x z coefficient of the displacement).
    ``second_moment``: I = int (z - z_c)^2 dA of the cross-section (W h^3 / 12 for a
    rectangle).  Returns (E, kappa, M, nu_anticlastic): the last from u_y = nu kappa y z, the
    lateral curvature a free beam takes (beam theory holds when it is the material's nu).
    """
    box = np.asarray(box, dtype=np.float64)
    X = np.asarray(reference_n3, dtype=np.float64)
    mask = window(X, box, middle)
    c = box / 2
    x, y, z = (X[mask] - c).T
    design = np.stack([np.ones_like(x), x, y, z, x * z, x * y, y * z], axis=1)
    u = (atoms.positions - X)[mask]
    coefficients = np.linalg.lstsq(design, u[:, :2], rcond=None)[0]
    kappa = -float(coefficients[4, 0])
    calc = atoms.calc
    S_p, L_p = calc.spring_tensions(atoms)
    pos = atoms.positions
    a, b = calc.arrays.a_p, calc.arrays.b_p
    crossing = (pos[a, 0] - c[0]) * (pos[b, 0] - c[0]) < 0
    a, b = a[crossing], b[crossing]
    t = (c[0] - pos[a, 0]) / (pos[b, 0] - pos[a, 0])  # where the spring's line of force crosses the plane
    arm = pos[a, 2] + t * (pos[b, 2] - pos[a, 2]) - c[2]
    moment = -float(np.sum(S_p[crossing] * np.abs(pos[b, 0] - pos[a, 0]) / L_p[crossing] * arm))
    if abs(kappa) * float(box.max()) < 1e-12:  # strains below round-off
        raise ValueError(f"the window has no curvature (kappa = {kappa:.3g}); the bending modulus is undefined")
    return -moment / (second_moment * kappa), kappa, moment, float(coefficients[6, 1]) / kappa
