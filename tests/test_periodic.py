"""Periodic networks: RSA and the pair search in a periodic box, periodic networks with an MSMCalculator."""
import numpy as np
import pytest

from ase_msm.pairs import periodic_pairs_within
from ase_msm.rsa import GROWTH, random_points

BOX = np.array([2.6, 2.1, 1.9])  # small, not a cube


def _min_image(d_n3, box):
    return d_n3 - box * np.rint(d_n3 / box)


def _far_enough(points, x, min_dist, box, pbc):
    if not points:
        return True
    d = np.asarray(points) - x
    d = _min_image(d, box) if pbc else d
    return bool(np.all(np.einsum("ij,ij->i", d, d) >= min_dist**2))


def _reference_rejection_rule(box, min_dist, seed, max_rejections, pbc):
    """The paper's rule by brute force on numpy's legacy stream (numba's generator is the same MT19937)."""
    rng, points, rejected = np.random.RandomState(seed), [], 0
    while rejected < max_rejections:
        x = rng.random_sample(3) * box
        if _far_enough(points, x, min_dist, box, pbc):
            points.append(x)
            rejected = 0
        else:
            rejected += 1
    return np.array(points)


def _reference_swept(box, min_dist, seed, attempts, pbc):
    """The RSA-time rule by brute force: the same sweeps over the same cell grid, same stream."""
    rng, points = np.random.RandomState(seed), []
    cell = min_dist / np.sqrt(3.0)
    shape = np.maximum(np.ceil(box / cell).astype(int), 1)
    cell_3 = box / shape if pbc else np.full(3, cell)
    sphere = np.pi / 6 * min_dist**3
    rate, t = 1.0, 0.0
    while t < attempts:
        dt = min((GROWTH * len(points) + 64.0) / rate * sphere / np.prod(box), attempts - t)
        t += dt
        before, tried = len(points), 0
        for i in range(shape[0]):
            for j in range(shape[1]):
                for _ in range(rng.poisson(dt / sphere * cell_3[0] * cell_3[1] * box[2])):
                    x = np.array([(i + rng.random_sample()) * cell_3[0], (j + rng.random_sample()) * cell_3[1],
                                  rng.random_sample() * box[2]])
                    if np.any(x >= box):
                        continue
                    tried += 1
                    if _far_enough(points, x, min_dist, box, pbc):
                        points.append(x)
        rate = max(len(points) - before, 0.5) / max(tried, 1)
    return np.array(points)


def _rows(x_n3):
    return x_n3[np.lexsort(x_n3.T[::-1])]


@pytest.mark.parametrize("pbc", [False, True])
def test_rsa_rules_equal_brute_force(pbc):
    """Both stopping rules, free and periodic, give exactly the points of a brute-force RSA on the
    same random stream: the periodic option leaves the free path's candidates and decisions as they were."""
    x = random_points(BOX, 0.46, seed=5, max_rejections=200, pbc=pbc)
    assert np.array_equal(x, _reference_rejection_rule(BOX, 0.46, 5, 200, pbc))
    swept = random_points(BOX, 0.46, seed=5, attempts=30.0, pbc=pbc)
    assert np.array_equal(_rows(swept), _rows(_reference_swept(BOX, 0.46, 5, 30.0, pbc)))
    assert len(x) > 40 and len(swept) > 40


@pytest.mark.parametrize("rule", [{}, {"attempts": 40.0}])
def test_periodic_rsa_contract(rule):
    x = random_points(BOX, 0.46, seed=2, pbc=True, **rule)
    assert np.all((x >= 0) & (x < BOX))
    d = _min_image(x[:, None] - x[None], BOX)
    r = np.linalg.norm(d, axis=-1) + np.eye(len(x))
    assert r.min() >= 0.46
    assert np.array_equal(x, random_points(BOX, 0.46, seed=2, pbc=True, **rule))
    free = random_points(BOX, 0.46, seed=2, **rule)
    straight = np.linalg.norm(free[:, None] - free[None], axis=-1)
    assert (_min_image(free[:, None] - free[None], BOX) ** 2).sum(-1)[straight > 0.46].min() < 0.46**2  # free ignores images
    with pytest.raises(ValueError, match=r"periodic box \(2.6, 2.1, 0.9\) must exceed 2 \* min_dist = 0.92"):
        random_points((2.6, 2.1, 0.9), 0.46, pbc=True, **rule)


def test_periodic_pairs_equal_brute_force_minimum_image():
    x = random_points(BOX * 1.5, 0.46, seed=4, pbc=True)
    box = BOX * 1.5
    pairs, d, shift = periodic_pairs_within(x, 0.885, box)
    r = np.linalg.norm(_min_image(x[None] - x[:, None], box), axis=-1)
    i, j = np.nonzero(np.triu(r < 0.885, 1))
    assert np.array_equal(pairs, np.c_[i, j])  # every pair once, a < b, sorted by (a, b)
    assert shift.dtype == np.int8 and set(np.unique(shift)) == {-1, 0, 1}
    assert np.allclose(np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]] + shift * box, axis=1), d, rtol=0, atol=1e-14)
    assert np.allclose(d, r[i, j], rtol=0, atol=1e-14)
    # a box of 2 cells per axis (each neighbour cell once) and of many
    for scale in (1.0, 3.0):
        y = random_points(BOX * scale, 0.46, seed=1, pbc=True)
        r = np.linalg.norm(_min_image(y[None] - y[:, None], BOX * scale), axis=-1)
        assert len(periodic_pairs_within(y, 0.885, BOX * scale)[0]) == np.triu(r < 0.885, 1).sum()


def test_periodic_pairs_refuse_bad_input():
    x = random_points(BOX, 0.46, seed=1, pbc=True)
    with pytest.raises(ValueError, match=r"cutoff=0.95 must be below half the periodic box \(2.6, 2.1, 1.9\)"):
        periodic_pairs_within(x, 0.95, BOX)
    with pytest.raises(ValueError, match=r"node 3 at .* lies outside the periodic box"):
        periodic_pairs_within(np.where(np.arange(len(x))[:, None] == 3, x + BOX, x), 0.885, BOX)
    with pytest.raises(ValueError, match=r"box=\(2.6, -1.0, 1.9\) must be three finite positive lengths"):
        periodic_pairs_within(x, 0.885, (2.6, -1.0, 1.9))
