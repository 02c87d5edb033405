"""Run-time guard rails: one warning per kind when an unsuitable ASE driver runs an MSMCalculator."""
import warnings

import numpy as np
import pytest
from ase.filters import FrechetCellFilter
from ase.md.verlet import VelocityVerlet
from ase.optimize import BFGS, FIRE, LBFGS, BFGSLineSearch

from ase_msm import Material, MSMCalculator
from ase_msm.base.checks import plain
from ase_msm.kernel import drivers
from ase_msm.kernel.calculator import SpringCollapseError
from ase_msm.model.network import cubic_lattice_network
from ase_msm.static.newton import MSMNewton


@pytest.fixture(autouse=True)
def fresh_warnings(monkeypatch):
    monkeypatch.setattr(drivers, "WARNED", set())


def strained(shape=(4, 4, 4), nu=0.3):
    net = cubic_lattice_network(shape)
    mat = Material(K=100.0, nu=nu)
    atoms = net.atoms
    atoms.calc = MSMCalculator(net.with_stiffness(mat), material=mat)
    atoms.set_cell(atoms.cell * 1.01, scale_atoms=True)
    atoms.positions[len(atoms) // 2] += 0.01  # off equilibrium: every driver calls the calculator
    return atoms


def messages(run):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run()
    return [str(w.message) for w in caught if issubclass(w.category, drivers.MSMWarning)]


def test_md_at_nonzero_D_warns_once_naming_the_alternatives():
    atoms = strained()
    found = messages(lambda: [VelocityVerlet(atoms, timestep=0.05).run(3) for _ in range(2)])
    assert len(found) == 1 and "VelocityVerlet" in found[0] and "MSMNewton" in found[0] and "FIRE" in found[0]
    assert "np.float64" not in found[0]


def test_md_at_zero_D_and_fire_lbfgs_are_silent():
    atoms = strained(nu=0.25)
    assert messages(lambda: VelocityVerlet(atoms, timestep=0.05).run(3)) == []
    atoms = strained()
    assert messages(lambda: (FIRE(atoms, logfile=None).run(fmax=1e-3, steps=5),
                             LBFGS(atoms, logfile=None).run(fmax=1e-3, steps=5))) == []


def test_line_search_at_nonzero_D_warns():
    atoms = strained()
    found = messages(lambda: BFGSLineSearch(atoms, logfile=None).run(fmax=1e-3, steps=2))
    assert len(found) == 1 and "line-searches" in found[0] and "LBFGS" in found[0]


def test_bfgs_warns_only_beyond_the_node_limit():
    small = strained((4, 4, 4), nu=0.25)
    assert messages(lambda: BFGS(small, logfile=None).run(fmax=1e-3, steps=1)) == []
    big = strained((7, 7, 7), nu=0.25)
    assert len(big) > drivers.BFGS_MAX_NODES
    found = messages(lambda: BFGS(big, logfile=None).run(fmax=1e-3, steps=1))
    assert len(found) == 1 and f"{len(big)} nodes" in found[0] and "MSMNewton" in found[0]


def test_msmnewton_refuses_a_filter_and_names_what_relaxes_the_cell():
    atoms = strained()
    with pytest.raises(TypeError, match="takes the Atoms.*FrechetCellFilter.*FIRE"):
        MSMNewton(FrechetCellFilter(atoms))


def test_collapse_message_reads_as_lengths():
    atoms = strained()
    a, b = atoms.calc.springs.pairs_p2[0]
    atoms.positions[b] = atoms.positions[a]
    with pytest.raises(SpringCollapseError) as error:
        atoms.get_forces()
    text = str(error.value)
    assert "length 0 Å against a rest length of" in text and "0, 0 of" not in text


def test_messages_print_plain_numbers():
    assert plain(np.float64(1000.0)) == "1000.0" and plain(np.arange(2)) == "[0, 1]"
    with pytest.raises(ValueError) as error:
        cubic_lattice_network((2, 2, 2), spacing=np.float64(-1.0))
    assert "np.float64" not in str(error.value) and "-1.0" in str(error.value)
