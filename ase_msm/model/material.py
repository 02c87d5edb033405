"""Elastic constants of the dispersive mass-spring model (Kot 2021, Eqs 5-13, N = 3).

A material is the pair (C, D): C the total interaction modulus, D the dispersion
fraction in (-0.5, 1).  The usual constants follow from them:

    mu  = C (1 - |D|)                              (Eq. 9)
    lam = C [(1 + 2/N) D - |D| + 1]                (Eq. 10, bracket restored)
    K   = C (1 + 2/N) (D - |D| + 1)                (Eq. 11)
    nu  = lam / (2 (lam + mu))                     (Eq. 12)
    E   = 2 mu (N lam + 2 mu) / ((N - 1) lam + 2 mu)   (Eq. 13)

nu = 0.25 <-> D = 0 (plain springs), nu = 0 <-> D = -3/8; nu -> 0.5 (D -> 1) and
nu -> -1 (D -> -0.5) are unstable limits and are excluded.
"""
from dataclasses import dataclass

from ..base.checks import check_open as _check_open
from ..base.checks import check_positive as _check_positive

NU_RANGE = (-1.0, 0.5)
D_RANGE = (-0.5, 1.0)


def dispersion_from_poisson(nu):
    """D for a Poisson ratio nu: Eq. 12 solved for D on each sign branch."""
    nu = _check_open("nu", nu, NU_RANGE)
    if nu >= 0.25:
        return 3.0 * (4.0 * nu - 1.0) / (2.0 * (1.0 + nu))
    return 3.0 * (4.0 * nu - 1.0) / (8.0 - 22.0 * nu)


def _bulk_factor(D):
    """K / C = (5/3)(1 + D - |D|), Eq. 11."""
    return 5.0 / 3.0 * (1.0 + D - abs(D))


@dataclass(frozen=True)
class Material:
    """An isotropic MSM material, stored as (C, D); build it from any common pair.

    ``Material(K=100, nu=0.25)``, ``Material.from_E_nu(E, nu)``,
    ``Material.from_C_D(C, D)``.  Units: C, K, E, mu, lam in eV/Å^3 (k0/a0).
    The derived constants are properties: ``mu`` (Eq. 9), ``lam`` (Eq. 10), ``K``
    (Eq. 11), ``nu`` (Eq. 12), ``E`` (Eq. 13).

    Parameters
    ----------
    K : float, optional
        Bulk modulus, eV/Å^3 (> 0); give it with ``nu``.
    nu : float, optional
        Poisson ratio, in the open interval (-1, 0.5); D follows from Eq. 12.
    C : float, optional, keyword only
        Total interaction modulus, eV/Å^3 (> 0); give it with ``D`` instead of (K, nu).
    D : float, optional, keyword only
        Dispersion fraction, in the open interval (-0.5, 1).

    Attributes
    ----------
    C : float
        Total interaction modulus, eV/Å^3.
    D : float
        Dispersion fraction (what ``MSMCalculator`` uses of the material).

    Raises
    ------
    ValueError
        For a mix of the two pairs, a missing member of a pair, K or C not positive,
        nu outside (-1, 0.5) or D outside (-0.5, 1) (the message names the value).
    """

    C: float
    D: float

    def __init__(self, K: float | None = None, nu: float | None = None, *,
                 C: float | None = None, D: float | None = None):
        if C is not None or D is not None:
            if K is not None or nu is not None or C is None or D is None:
                raise ValueError("give either (K, nu) or (C, D), not a mix")
            D = _check_open("D", D, D_RANGE)
            C = _check_positive("C", C)
        else:
            if K is None or nu is None:
                raise ValueError("Material needs K and nu (or C and D)")
            K = _check_positive("K", K)
            D = dispersion_from_poisson(nu)
            C = K / _bulk_factor(D)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)

    def __repr__(self) -> str:
        return (f"Material(K={self.K:.6g}, nu={self.nu:.6g}, C={self.C:.6g}, D={self.D:.6g}, "
                f"E={self.E:.6g}, mu={self.mu:.6g})")

    def todict(self) -> dict:
        """{"C": ..., "D": ...}: ``Material(**material.todict())`` rebuilds it exactly."""
        return {"C": self.C, "D": self.D}

    @classmethod
    def from_C_D(cls, C: float, D: float) -> "Material":
        """The material of modulus ``C`` (eV/Å^3) and dispersion ``D``: ``Material(C=C, D=D)``."""
        return cls(C=C, D=D)

    @classmethod
    def from_E_nu(cls, E: float, nu: float) -> "Material":
        """The material of Young's modulus ``E`` (eV/Å^3, > 0) and Poisson ratio ``nu`` in (-1, 0.5).

        E = 3K(1 - 2 nu), so K = E / (3 (1 - 2 nu)).  ValueError for E <= 0 or nu outside.
        """
        E = _check_positive("E", E)
        nu = _check_open("nu", nu, NU_RANGE)
        return cls(K=E / (3.0 * (1.0 - 2.0 * nu)), nu=nu)

    @property
    def mu(self) -> float:
        """Shear modulus, Eq. 9."""
        return self.C * (1.0 - abs(self.D))

    @property
    def lam(self) -> float:
        """First Lamé parameter, Eq. 10."""
        return self.C * (5.0 / 3.0 * self.D - abs(self.D) + 1.0)

    @property
    def K(self) -> float:
        """Bulk modulus, Eq. 11."""
        return self.C * _bulk_factor(self.D)

    @property
    def nu(self) -> float:
        """Poisson ratio, Eq. 12."""
        return self.lam / (2.0 * (self.lam + self.mu))

    @property
    def E(self) -> float:
        """Young's modulus, Eq. 13."""
        lam, mu = self.lam, self.mu
        return 2.0 * mu * (3.0 * lam + 2.0 * mu) / (2.0 * lam + 2.0 * mu)
