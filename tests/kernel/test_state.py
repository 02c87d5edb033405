"""ase_msm.kernel.state gives ASE's change detection (compare_atoms), and snapshots correctly."""
import numpy as np
import pytest
from ase import Atoms
from ase.calculators.calculator import compare_atoms

from ase_msm.kernel.state import snapshot, system_changes


def base():
    rng = np.random.default_rng(0)
    return Atoms("X20", positions=rng.uniform(0, 3, (20, 3)), cell=[3, 3, 3], pbc=False)


CHANGES = {
    "nothing": lambda a: None,
    "position by 1e-16 (within ASE's tol)": lambda a: a.positions.__setitem__((3, 1), a.positions[3, 1] + 1e-16),
    "position by 1e-12": lambda a: a.positions.__setitem__((3, 1), a.positions[3, 1] + 1e-12),
    "last position": lambda a: a.positions.__setitem__((19, 2), 7.0),
    "NaN position": lambda a: a.positions.__setitem__((0, 0), np.nan),
    "number": lambda a: a.numbers.__setitem__(4, 6),
    "cell": lambda a: a.set_cell([3, 3, 3.5]),
    "pbc": lambda a: a.set_pbc([True, False, False]),
    "charges added": lambda a: a.set_initial_charges(np.ones(20)),
    "charges changed": lambda a: a.set_initial_charges(np.ones(20)),
    "magmoms (n, 3) added": lambda a: a.set_initial_magnetic_moments(np.ones((20, 3))),
    "unrelated array": lambda a: a.set_array("inner", np.ones(20, np.int8)),
}


@pytest.mark.parametrize("name", CHANGES)
def test_system_changes_match_ase(name):
    old, new = base(), base()
    if name == "charges changed":
        old.set_initial_charges(np.zeros(20))
    CHANGES[name](new)
    assert sorted(system_changes(old, new)) == sorted(compare_atoms(old, new))
    assert system_changes(None, new) == compare_atoms(None, new)
    assert sorted(system_changes(old, new, excluded=["positions"])) == sorted(
        compare_atoms(old, new, excluded_properties={"positions"}))


def test_snapshot_reuses_the_copy_only_for_moved_positions():
    atoms, copy = base(), base()
    atoms.positions[2] += 0.5
    same = snapshot(copy, atoms, ["positions"])
    assert same is copy and np.array_equal(copy.positions, atoms.positions)
    assert copy.positions is not atoms.positions
    atoms.set_cell([4, 4, 4])
    fresh = snapshot(copy, atoms, ["cell"])
    assert fresh is not copy and np.array_equal(fresh.cell.array, atoms.cell.array)
    assert snapshot(None, atoms, ["positions"]) is not atoms
