"""What a crack pattern measures: lattice anisotropy, crack plane, kink angle, burst-size law.

``anisotropy(u_s3)``: the excess fraction of broken-spring directions within ``half_angle``
of a lattice direction (the 3 axes and 6 face diagonals of the cubic lattice with its nearest
and next-nearest springs) over that of isotropic directions, A = (f - f_iso) / (1 - f_iso):
1 when every direction is a lattice direction, 0 within its sampling error
sqrt(f_iso (1 - f_iso) / n) / (1 - f_iso) for isotropic ones.  The crack-plane normal (the
least-spread axis of the broken springs' midpoints) has its angle to the nearest lattice direction, and the local normals
(``local_normals``: the same fit within a radius of each broken spring) their anisotropy A:
the number that tells a crack following the lattice's easy planes from one that does not.

``kink_angle``: the crack's direction beyond the notch tip (the principal axis of the broken
springs' midpoints projected on the x-y plane within ``reach`` of the tip) against the notch
direction, positive toward the plane normal to the load.  ``mts_kink_angle(beta)``: Erdogan
and Sih's maximum-tangential-stress prediction for a crack inclined at beta from the mode I
orientation under uniaxial tension, K_II / K_I = tan beta (infinite plate):
theta_0 = 2 arctan[(1 - sqrt(1 + 8 tan^2 beta)) / (4 tan beta)], given as |theta_0|.

``planar_anisotropy``: the same number for a top-view pattern (a shrinking slab): local crack
lines in x-y against the lattice's in-plane axes and diagonals.

``burst_exponent(sizes)``: the slope of the burst-size distribution D(Delta) on logarithmic
bins (counts over bin width, weighted least squares with Poisson errors), with its error.
"""
import numpy as np
from scipy.spatial import cKDTree

LATTICE_DIRECTIONS = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1],
                               [0, 1, 1], [0, 1, -1]], float)
LATTICE_DIRECTIONS /= np.linalg.norm(LATTICE_DIRECTIONS, axis=1)[:, None]


def _unit(v_s3):
    v_s3 = np.atleast_2d(np.asarray(v_s3, float))
    return v_s3 / np.linalg.norm(v_s3, axis=1)[:, None]


def isotropic_fraction(half_angle_deg=10.0, axes=LATTICE_DIRECTIONS) -> float:
    """The fraction of isotropic directions within ``half_angle_deg`` of one of ``axes`` (caps at +-axis)."""
    return float(len(axes) * (1.0 - np.cos(np.radians(half_angle_deg))))


def anisotropy(u_s3, half_angle_deg=10.0, axes=LATTICE_DIRECTIONS) -> tuple[float, float]:
    """(A, its isotropic sampling error) of the directions ``u_s3`` (module docstring); NaNs for none."""
    if len(u_s3) == 0:
        return float("nan"), float("nan")
    u_s3 = _unit(u_s3)
    f0 = isotropic_fraction(half_angle_deg, axes)
    aligned = np.max(np.abs(u_s3 @ axes.T), axis=1) >= np.cos(np.radians(half_angle_deg))
    f = float(np.mean(aligned))
    return (f - f0) / (1.0 - f0), float(np.sqrt(f0 * (1.0 - f0) / len(u_s3)) / (1.0 - f0))


def crack_normal(midpoints_s3, axes=LATTICE_DIRECTIONS) -> tuple[np.ndarray, float]:
    """(the unit normal of the plane best fitting ``midpoints_s3``, its angle in degrees to the
    nearest of ``axes``, the lattice directions)."""
    centred = midpoints_s3 - midpoints_s3.mean(axis=0)
    normal = np.linalg.eigh(centred.T @ centred)[1][:, 0]
    angle = float(np.degrees(np.arccos(min(1.0, np.max(np.abs(axes @ normal))))))
    return normal, angle


def local_normals(midpoints_s3, radius, least=5) -> np.ndarray:
    """The crack surface's local unit normals: at each broken spring's midpoint, the least-spread
    axis of the midpoints within ``radius`` (where at least ``least`` lie)."""
    tree = cKDTree(midpoints_s3)
    normals = []
    for near in tree.query_ball_point(midpoints_s3, radius):
        if len(near) >= least:
            c_k3 = midpoints_s3[near] - midpoints_s3[near].mean(axis=0)
            normals.append(np.linalg.eigh(c_k3.T @ c_k3)[1][:, 0])
    return np.array(normals).reshape(-1, 3)


def planar_anisotropy(midpoints_s3, radius, angle_deg=0.0, half_angle_deg=10.0, least=5, elongation=2.0):
    """(A, its isotropic sampling error, directions used) of a top-view crack pattern: at each broken
    spring's midpoint the x-y principal axis of the midpoints within ``radius`` (where at least
    ``least`` lie and the spread along it is ``elongation`` times that across: a crack line, not a
    blob), against the lattice's in-plane directions (its x and y axes and diagonals, turned by
    ``angle_deg``): A = (f - f0) / (1 - f0) with f the fraction within ``half_angle_deg`` of one
    of them and f0 = 4 (2 half_angle) / 180 that of isotropic lines; NaNs without lines."""
    xy_s2 = np.asarray(midpoints_s3, float)[:, :2]
    tree = cKDTree(xy_s2)
    angles = []
    for near in tree.query_ball_point(xy_s2, radius):
        if len(near) >= least:
            c_k2 = xy_s2[near] - xy_s2[near].mean(axis=0)
            w, v = np.linalg.eigh(c_k2.T @ c_k2)
            if w[1] >= elongation**2 * max(w[0], 1e-300):
                angles.append(np.degrees(np.arctan2(v[1, 1], v[0, 1])))
    if not angles:
        return float("nan"), float("nan"), 0
    off = np.mod(np.asarray(angles) - angle_deg, 45.0)  # four lattice lines per 180 degrees
    f = float(np.mean(np.minimum(off, 45.0 - off) <= half_angle_deg))
    f0 = 4.0 * 2.0 * half_angle_deg / 180.0
    return (f - f0) / (1.0 - f0), float(np.sqrt(f0 * (1.0 - f0) / len(angles)) / (1.0 - f0)), len(angles)


def mts_kink_angle(beta_deg) -> float:
    """|theta_0| in degrees (module docstring): 0 for a mode I notch, 70.5 in the pure mode II limit."""
    t = np.tan(np.radians(beta_deg))
    if t == 0.0:
        return 0.0
    return float(abs(np.degrees(2.0 * np.arctan((1.0 - np.sqrt(1.0 + 8.0 * t * t)) / (4.0 * t)))))


def kink_angle(midpoints_s3, tip_2, notch_deg, reach) -> float:
    """The crack's turn in degrees at the notch tip ``tip_2`` (x, y) of a notch at ``notch_deg``
    from the y axis toward +x, measured toward the plane normal to x (the load); NaN if fewer
    than 3 broken springs lie within ``reach`` beyond the tip."""
    t = np.array([np.sin(np.radians(notch_deg)), np.cos(np.radians(notch_deg))])
    r_s2 = midpoints_s3[:, :2] - np.asarray(tip_2, float)
    ahead = (np.linalg.norm(r_s2, axis=1) <= reach) & (r_s2 @ t > 0)
    if np.count_nonzero(ahead) < 3:
        return float("nan")
    r_a2 = r_s2[ahead]
    d = np.linalg.eigh(r_a2.T @ r_a2)[1][:, 1]  # the principal axis through the tip
    d = d if d @ r_a2.mean(axis=0) > 0 else -d
    turn = np.degrees(np.arctan2(t[0] * d[1] - t[1] * d[0], t @ d))
    return float(turn if notch_deg >= 0 else -turn)


def els_burst_density(delta, x_c=0.5, points=20001) -> np.ndarray:
    """Hemmer and Hansen's exact burst-size distribution D(Delta) / N of the equal-load-sharing
    bundle with thresholds uniform on [0, 1] (x_c = 1/2):
    (Delta^(Delta-1) / Delta!) int_0^x_c (1 - r) r^(Delta-1) exp(-Delta r) dx, r = x / (1 - x);
    asymptotically ~ Delta^-5/2."""
    from scipy.special import gammaln

    x = np.linspace(0.0, x_c, points)[1:]
    r = x / (1.0 - x)
    out = []
    for d in np.atleast_1d(delta).astype(float):
        log_pre = (d - 1.0) * np.log(d) - gammaln(d + 1.0)
        integrand = (1.0 - r) * np.exp(log_pre + (d - 1.0) * np.log(r) - d * r)
        out.append(np.trapezoid(integrand, x))
    return np.array(out)


def burst_exponent(sizes, smallest=1, largest=None, bins_per_decade=5):
    """(exponent, its standard error, bins (lo, hi) of integer sizes lo..hi-1, D per unit size)
    of the burst sizes ``sizes`` over [smallest, largest] (module docstring); D is per burst."""
    sizes = np.asarray(sizes)
    largest = sizes.max() if largest is None else largest
    edges = np.unique(np.floor(np.logspace(np.log10(smallest), np.log10(largest + 1),
                                           int(bins_per_decade * np.log10((largest + 1) / smallest)) + 1)))
    counts, edges = np.histogram(sizes, edges)
    edges = edges.astype(np.int64)
    width = np.diff(edges)
    keep = counts > 0
    centre = np.sqrt(edges[:-1] * (edges[1:] - 1))[keep]  # the geometric middle of lo..hi-1
    x, y = np.log(centre), np.log(counts[keep] / width[keep])
    w = counts[keep].astype(float)  # 1 / var(log count) for Poisson counts
    A = np.stack([np.ones_like(x), x], axis=1)
    cov = np.linalg.inv(A.T @ (w[:, None] * A))
    coef = cov @ (A.T @ (w * y))
    bins = np.stack([edges[:-1], edges[1:]], axis=1)[keep]
    return float(coef[1]), float(np.sqrt(cov[1, 1])), bins, counts[keep] / width[keep] / sizes.size
