"""The uniaxial measurement: sliding x-holds leave the lateral faces free, E and nu read in the middle."""
import numpy as np
import pytest

from ase_msm import Material, random_network
from ase_msm.analysis.hardy import HardyProbes
from ase_msm.analysis.loads import uniaxial_atoms
from ase_msm.analysis.measures import displacement_gradient, lateral_poisson
from ase_msm.analysis.uniaxial import (bending_modulus, middle_response, sliding_atoms, sliding_constraints,
                                       window_study)
from ase_msm.static.newton import MSMNewton
from ase_msm.tuning import kl_const

BOX = (12.0, 4.0, 4.0)


@pytest.fixture(scope="module")
def bar():
    return random_network(box=BOX, seed=2)


def relaxed(bar, nu, borders):
    material = Material(K=100.0, nu=nu)
    atoms = uniaxial_atoms(bar, kl_const(bar, material)[0], material, -0.01, borders)
    MSMNewton(atoms, logfile=None).run(fmax=1e-8, steps=200)
    return atoms, material


def middle_stress(bar, atoms):
    """Mean Hardy stress (Voigt) over a 9 x 3 x 3 grid of probes in the bar's middle third, 1.5 Å
    or more inside the lateral faces (the mean over many probes: the disorder averages out)."""
    x, y, z = np.meshgrid(np.linspace(4.0, 8.0, 9), np.linspace(1.5, 2.5, 3), np.linspace(1.5, 2.5, 3), indexing="ij")
    probes = HardyProbes(np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1), bar.positions,
                         atoms.calc.springs.pairs_p2)
    return probes.stress(atoms).mean(axis=0)


def test_the_pin_holds_only_the_rigid_motions(bar):
    constraints, held = sliding_constraints(bar.positions, bar.box, bar.cutoff)
    slide, pin, spin = constraints
    removed = len(slide.index) * int(slide.mask.sum()) + 3 * len(pin.index) + len(spin.index) * int(spin.mask.sum())
    assert removed == int(held.sum()) + 3  # three coordinates beyond the x-holds: y, z translation, x rotation
    assert set(slide.index) | set(pin.index) | set(spin.index) == set(np.flatnonzero(held))
    assert bar.positions[pin.index[0], 0] < bar.cutoff and bar.positions[spin.index[0], 0] < bar.cutoff


@pytest.mark.parametrize("nu", [-0.9, 0.45])
def test_sliding_holds_give_uniaxial_stress_in_the_middle(bar, nu):
    """Lateral and shear Hardy stress in the middle third: below 4 % of the axial stress."""
    atoms, _ = relaxed(bar, nu, "sliding")
    s = middle_stress(bar, atoms)
    assert s[0] < 0 and np.max(np.abs(s[1:])) < 0.04 * abs(s[0])


def test_frozen_holds_miss_E_by_eq24_and_the_middle_does_not(bar):
    """nu = -0.9: frozen x-borders hold the lateral contraction, the middle strains more than imposed
    and Eq. 24 (imposed strain) misses the middle's E by more than 25 %; with sliding holds the strain
    is uniform and Eq. 24 agrees with the middle reading within 5 %."""
    from ase_msm.analysis.measures import plane_forces, young_modulus

    readings = {}
    for borders in ("frozen", "sliding"):
        atoms, material = relaxed(bar, -0.9, borders)
        eq24 = young_modulus(plane_forces(atoms), bar.box, -0.01, material.nu)
        readings[borders] = (eq24, middle_response(atoms, bar.positions, bar.box)["E"])
    (frozen24, frozen_mid), (sliding24, sliding_mid) = readings["frozen"], readings["sliding"]
    assert frozen24 < 0.75 * frozen_mid
    assert sliding24 == pytest.approx(sliding_mid, rel=0.05)


def test_middle_response_is_hooke_for_an_affine_field(bar):
    """An affine field with eps_xx = -0.01, eps_yy = eps_zz = 0.004: nu = 0.4 exactly, and E is the
    mid-plane stress over the window's strain (not the imposed one)."""
    material = Material(K=100.0, nu=0.25)
    atoms = sliding_atoms(bar, kl_const(bar, material)[0], 0.0, material.D)
    G = np.diag([-0.01, 0.004, 0.004])
    atoms.positions = bar.positions + (bar.positions - bar.box / 2) @ G.T
    r = middle_response(atoms, bar.positions, bar.box)
    assert r["nu"] == pytest.approx(0.4, rel=1e-10) and r["eps_xx"] == pytest.approx(-0.01, rel=1e-10)
    assert r["E"] == pytest.approx(r["stress"] / -0.01, rel=1e-12) and r["stress"] < 0
    assert displacement_gradient(bar.positions, atoms.positions, np.ones(len(bar), bool)) == pytest.approx(G)


def test_sliding_agrees_with_the_periodic_network_at_nu_quarter(bar):
    """Where the surface barely matters (nu = 0.25, D = 0): the bar's E and nu read in the middle
    agree with the periodic cell's relaxed tensor (kL const) within the seed spread (3 %, 0.01); the
    window's length barely matters (E within 3 % from a fifth to the middle half of this short bar)."""
    from ase_msm import MSMCalculator
    from ase_msm.analysis.elastic import elastic_tensor

    atoms, material = relaxed(bar, 0.25, "sliding")
    r = middle_response(atoms, bar.positions, bar.box)
    cell = random_network(box=(5.0, 5.0, 5.0), seed=2, pbc=True)
    probe = cell.make_atoms(constrained=False)
    probe.calc = MSMCalculator(kl_const(cell, material)[0], material=material)
    m = elastic_tensor(probe).moduli
    assert r["E"] == pytest.approx(m["E"], rel=0.03) and r["nu"] == pytest.approx(m["nu"], abs=0.01)
    study = window_study(atoms, bar.positions, bar.box, middles=(0.2, 1 / 3, 0.5))
    E = np.array([v[0] for v in study.values()])
    assert np.ptp(E) < 0.03 * E.mean()
    assert lateral_poisson(bar.positions, atoms.positions, bar.box)[0] == pytest.approx(r["nu"], rel=1e-12)


def test_bending_reads_the_imposed_curvature_and_refuses_none(bar):
    material = Material(K=100.0, nu=0.25)
    springs = kl_const(bar, material)[0]
    atoms = sliding_atoms(bar, springs, 0.0, material.D, bending=0.003)
    E, kappa, moment, nu_lateral = bending_modulus(atoms, bar.positions, bar.box, 4.0**4 / 12)
    assert kappa == pytest.approx(0.003, rel=1e-9) and moment < 0 < E  # the top fibres shortened
    assert nu_lateral == pytest.approx(0.0, abs=1e-9)  # no lateral displacement imposed
    flat = sliding_atoms(bar, springs, -0.01, material.D)
    with pytest.raises(ValueError, match="no curvature"):
        bending_modulus(flat, bar.positions, bar.box, 1.0)
    with pytest.raises(ValueError, match="finite"):
        sliding_atoms(bar, springs, np.nan, material.D)
    with pytest.raises(ValueError, match="middle"):
        middle_response(flat, bar.positions, bar.box, middle=0.0)
