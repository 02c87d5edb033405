import pytest

from ase_msm import Material
from ase_msm.model.material import dispersion_from_poisson


@pytest.mark.parametrize("nu, D", [(0.25, 0.0), (0.0, -3 / 8), (0.49, 0.966443), (-0.99, -0.499664)])
def test_paper_points(nu, D):
    assert dispersion_from_poisson(nu) == pytest.approx(D, abs=1e-6)


@pytest.mark.parametrize("nu", [-0.999, -0.99, -0.5, 0.0, 0.1, 0.25, 0.3, 0.49, 0.4999])
def test_round_trips(nu):
    m = Material(K=37.0, nu=nu)
    assert m.nu == pytest.approx(nu, abs=1e-12)
    assert m.K == pytest.approx(37.0, rel=1e-12)
    assert -0.5 < m.D < 1.0
    assert Material(C=m.C, D=m.D).nu == pytest.approx(nu, abs=1e-12)
    e = Material.from_E_nu(m.E, nu)
    assert e.K == pytest.approx(37.0, rel=1e-9)
    assert e.C == pytest.approx(m.C, rel=1e-9)


def test_isotropic_identities():
    m = Material(K=100.0, nu=0.3)
    assert m.K == pytest.approx(m.lam + 2 * m.mu / 3)  # K = lam + 2 mu / N
    assert m.E == pytest.approx(9 * m.K * m.mu / (3 * m.K + m.mu))
    assert m.mu == pytest.approx(m.C * (1 - abs(m.D)))


def test_plain_springs_are_cauchy_solid():
    """D = 0: lam = mu and K = (5/3) mu (Eq. 14)."""
    m = Material(C=3.0, D=0.0)
    assert m.lam == pytest.approx(m.mu)
    assert m.K == pytest.approx(5 / 3 * m.mu)
    assert m.nu == pytest.approx(0.25)


@pytest.mark.parametrize("nu", [0.5, 0.6, -1.0, -1.5, float("nan")])
def test_bad_nu(nu):
    with pytest.raises(ValueError, match="nu="):
        Material(K=1.0, nu=nu)


@pytest.mark.parametrize("D", [1.0, -0.5, 2.0, float("nan")])
def test_bad_D(D):
    with pytest.raises(ValueError, match=r"D=.*\(-0.5, 1.0\)"):
        Material(C=1.0, D=D)


@pytest.mark.parametrize("kwargs", [dict(K=0.0, nu=0.2), dict(K=-1.0, nu=0.2), dict(K=float("inf"), nu=0.2),
                                    dict(C=0.0, D=0.1), dict(K=1.0), dict(K=1.0, nu=0.2, D=0.1)])
def test_bad_pairs(kwargs):
    with pytest.raises(ValueError):
        Material(**kwargs)
