"""The shrinkage front: rest lengths behind it, the bonded film's analytic strain, breaking at threshold."""
import numpy as np
import pytest

from ase_msm.analysis.fracture.cracks import planar_anisotropy
from ase_msm.analysis.fracture.loading import FractureError
from ase_msm.analysis.fracture.shrinkage import ShrinkageRun, crack_crossings, shrunk_rest_lengths
from ase_msm.model.material import Material
from ase_msm.model.network import cubic_lattice_network
from ase_msm.model.strengths import Strengths


def test_rest_lengths_shrink_behind_the_front_only():
    rest_t = np.full(5, 2.0)
    mid_x_t = np.array([-1.0, 0.0, 0.5, 1.0, 3.0])
    out = shrunk_rest_lengths(rest_t, mid_x_t, 1.0, 0.1, 1.0, np.array([True, True, True, True, False]))
    np.testing.assert_allclose(out, [1.8, 1.8, 1.9, 2.0, 2.0])  # full behind, ramp, none ahead; substrate none


@pytest.fixture(scope="module")
def film():
    net = cubic_lattice_network(shape=(24, 24, 2), spacing=1.0)
    springs = net.springs.with_stiffness(Material(K=100.0, nu=0.25), "kL", net.volume)
    return net, springs


def test_a_bonded_film_takes_the_whole_shrinkage_as_in_plane_strain(film):
    """Far from its edges a film on a rigid substrate keeps its in-plane size: the in-plane springs'
    strain relative to their shrunk rest length is eps / (1 - eps) (the affine state is exact there;
    the edges' shear lag leaves 8 % of it relaxed 5.5 spacings in, 0.2 % at 11.5: measured)."""
    net, springs = film
    eps = 0.004
    strong = Strengths(np.full(len(springs), 1.0))
    run = ShrinkageRun(net.make_atoms(constrained=False), springs, strong, 0.0, eps, 1.0, 3, 0.5)
    result = run.run()
    assert result.status == "dried" and result.breaks == 0 and result.relaxations == 3
    x = run.atoms.positions
    a, b = springs.pairs_p2.T
    d = run.reference_n3[b] - run.reference_n3[a]
    top_x = (np.abs(d[:, 0]) > 0.99) & (np.abs(d[:, 1]) < 0.01) & (np.abs(d[:, 2]) < 0.01)
    mid = 0.5 * (run.reference_n3[a] + run.reference_n3[b])
    centre = top_x & np.all(np.abs(mid[:, :2] - 12.0) < 1.0, axis=1) & (mid[:, 2] > 0.9)
    L = np.linalg.norm(x[b] - x[a], axis=1)
    strain = L[centre] / (springs.rest_length_p[centre] * (1 - eps)) - 1.0
    np.testing.assert_allclose(strain, eps / (1 - eps), rtol=5e-3)
    assert np.all(result.tension > 0)  # the shrunk springs pull


def test_springs_break_at_their_threshold_and_not_below(film):
    net, springs = film
    eps = 0.004
    just_below = Strengths(np.full(len(springs), 1.01 * eps / (1 - eps)))
    quiet = ShrinkageRun(net.make_atoms(constrained=False), springs, just_below, 0.0, eps, 1.0, 2, 0.5).run()
    assert quiet.breaks == 0
    below = Strengths(np.full(len(springs), 0.9 * eps / (1 - eps)))
    run = ShrinkageRun(net.make_atoms(constrained=False), springs, below, 0.0, eps, 1.0, 2, 0.5, max_breaks=20)
    result = run.run()
    assert result.status == "budget" and result.breaks == 20
    ratios = [r["ratio"] for r in result.rows if r["kind"] == "break"]
    assert min(ratios) >= 1.0 and result.max_ratio == pytest.approx(max(ratios))
    assert all(r["control"] == result.front_x[r["avalanche"]] for r in result.rows)  # the front position


@pytest.mark.parametrize("kwargs, message", [
    (dict(strain=0.5), "the shrinkage must lie in"), (dict(strain=0.0), "the shrinkage must lie in"),
    (dict(front_width=0.0), "front_width=0.0 must be a positive length"), (dict(steps=0), "at least one position"),
    (dict(substrate=-1.0), "holds 0 of 1152"), (dict(substrate=100.0), "holds 1152 of 1152"),
    (dict(protocol="slow"), "protocol='slow'; choose one of weakest, all")])
def test_bad_settings_are_named(film, kwargs, message):
    net, springs = film
    settings = dict(strain=0.01, front_width=1.0, steps=3, substrate=0.5) | kwargs
    with pytest.raises(FractureError, match=message):
        ShrinkageRun(net.make_atoms(constrained=False), springs, Strengths(np.ones(len(springs))), 0.0, **settings)


def test_cracks_are_counted_where_they_cross_a_line():
    mid = np.array([[1.0, 0.1, 0], [1.1, 0.3, 0], [0.9, 2.0, 0], [1.0, 2.2, 0], [5.0, 1.0, 0]])
    np.testing.assert_allclose(crack_crossings(mid, 1.0, 0.2, 0.5), [0.2, 2.1])
    assert crack_crossings(mid, 3.0, 0.2, 0.5).size == 0


def test_planar_anisotropy_tells_lattice_lines_from_isotropic_ones():
    rng = np.random.default_rng(0)

    def lines(angles):
        pts = []
        for i, a in enumerate(angles):
            t = np.linspace(-2, 2, 21)
            c = 10.0 * np.array([i % 10, i // 10])
            pts.append(np.stack([c[0] + t * np.cos(a), c[1] + t * np.sin(a), 0 * t], axis=1))
        return np.concatenate(pts)

    turned = np.radians(22.5)
    along, error, n = planar_anisotropy(lines(turned + rng.integers(0, 4, 60) * np.pi / 4), 1.0, 22.5)
    assert along == pytest.approx(1.0) and n == 60 * 21
    iso, error, n = planar_anisotropy(lines(rng.uniform(0, np.pi, 60)), 1.0, 22.5)
    assert abs(iso) < 4 * error * np.sqrt(21)  # 21 points per line: the lines, not the points, are independent
