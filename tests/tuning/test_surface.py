"""surface-tune: elastic-tune's bulk, a surface grading calibrated on a slab, cached per material."""
import numpy as np
import pytest

from ase_msm import Material, cubic_lattice_network, random_network
from ase_msm.tuning import kl_const
from ase_msm.tuning import surface as surface_module
from ase_msm.tuning.calibrate import elastic_tune
from ase_msm.tuning.registry import VARIANTS
from ase_msm.tuning.surface import graded, spring_deficit, surface_tune

SMALL = dict(side=4.0, slab=(9.0, 5.0, 2.5))  # a fast calibration: 4^3 cell, small slab


def test_deficit_is_zero_in_the_bulk_and_positive_at_the_faces():
    """On a cubic lattice (18 springs per inner node) w_p is exactly 0 for springs whose nodes are two
    or more layers deep and positive for springs in the outer layer; a periodic lattice has none."""
    lattice = cubic_lattice_network((8, 8, 8), spacing=1.0)
    w_p = spring_deficit(lattice.springs, 18.0)
    X = lattice.positions
    depth_n = np.min(np.minimum(X, lattice.box - X), axis=1)
    a, b = lattice.springs.pairs_p2.T
    deep = (depth_n[a] > 2.0) & (depth_n[b] > 2.0)
    outer = (depth_n[a] < 1.0) & (depth_n[b] < 1.0)
    assert np.all(w_p[deep] == 0.0) and np.all(w_p[outer] > 0.1)
    periodic = cubic_lattice_network((6, 6, 6), spacing=1.0, pbc=True)
    assert np.all(spring_deficit(periodic.springs, 18.0) == 0.0)


def test_graded_changes_only_the_surface_springs():
    lattice = cubic_lattice_network((6, 6, 6), spacing=1.0)
    w_p = spring_deficit(lattice.springs, 18.0)
    table = graded(lattice.springs, 1.5, 0.4, w_p)
    ratio = table.stiffness_p / lattice.springs.stiffness_p
    assert np.allclose(ratio[w_p == 0], 1.5, rtol=0, atol=1e-15) and np.all(ratio[w_p > 0] > 1.5)
    with pytest.raises(ValueError, match="negative"):
        graded(lattice.springs, 1.0, -1.0 / w_p.max() * 1.5, w_p)


@pytest.fixture(scope="module")
def tuned():
    """surface-tune at nu = -0.9 with the small calibration, on a small block of another seed."""
    surface_module.CACHE.clear()
    material = Material(K=100.0, nu=-0.9)
    body = random_network(box=(12.0, 4.0, 4.0), seed=2)
    start = kl_const(body, material)[0]
    table, report = surface_tune(body, start, material, cell_side=SMALL["side"], slab=SMALL["slab"])
    again = surface_tune(body, start, material, cell_side=SMALL["side"], slab=SMALL["slab"])
    return material, body, start, table, report, again


def test_calibration_converges_on_its_slab(tuned):
    material, body, start, table, report, again = tuned
    assert abs(report.slab_before - 1.0) > 0.005  # the slab missed the material before
    assert abs(report.slab_after - 1.0) < 2e-3 and len(report.history) <= 6  # the secant's tolerance
    assert report.history[0][0] == 0.0 and report.a != 0.0


def test_the_bulk_calibration_is_elastic_tunes(tuned):
    """D and the bulk k scale are those of elastic-tune on the same periodic cell; the springs away
    from the surface get exactly that scale, the graded ones more or less."""
    material, body, start, table, report, again = tuned
    cell = random_network(box=(SMALL["side"],) * 3, seed=0, pbc=True)
    _, bulk = elastic_tune(cell, kl_const(cell, material)[0], material)
    assert report.D == bulk.D and report.scale == bulk.scale
    ratio = table.stiffness_p / start.stiffness_p
    w_p = spring_deficit(start, float(cell.springs.degree_n.mean()))
    assert np.allclose(ratio[w_p == 0], bulk.scale, rtol=1e-14) and np.count_nonzero(w_p == 0) > 0
    assert np.allclose(ratio, bulk.scale * (1 + report.a * w_p), rtol=1e-14)
    assert report.graded == np.count_nonzero(w_p)


def test_a_second_body_reuses_the_calibration(tuned):
    material, body, start, table, report, again = tuned
    second_table, second = again
    assert second.cached and not report.cached and second.history == report.history
    assert second.seconds < 0.1 * report.seconds
    assert np.array_equal(second_table.stiffness_p, table.stiffness_p)


def test_contract_and_refusals():
    variant = VARIANTS["surface-tune"]
    assert variant.calibrates_D and not variant.periodic and variant.rule == "kL"
    cell = random_network(box=(4.0, 4.0, 4.0), seed=1, pbc=True)
    with pytest.raises(ValueError, match="free bodies"):
        surface_tune(cell, cell.springs, Material(K=1.0, nu=0.3))
