import numpy as np
import pytest

from ase_msm import Material, MSMCalculator, Network, SpringTable, cubic_lattice_network, random_network
from ase_msm.cli import main
from ase_msm.scenes import expand


@pytest.fixture(scope="session")
def small_random():
    """A 3^3 random network (~190 nodes): small enough for finite differences."""
    return random_network(box=(3.0, 3.0, 3.0), min_dist=0.46, cutoff=0.885, seed=7)


@pytest.fixture(scope="session")
def paper_cube():
    return random_network(seed=1)


@pytest.fixture(scope="session")
def lattice():
    return cubic_lattice_network((6, 6, 6), spacing=0.5)


def jiggle(positions, scale, seed=0):
    return positions + np.random.default_rng(seed).normal(scale=scale, size=positions.shape)


MATERIALS = [Material(K=100.0, nu=nu) for nu in (0.25, 0.0, 0.4, -0.5, 0.49)]


def strained(network, springs, material, strain):
    """The network's atoms (non-inner nodes fixed) with an MSMCalculator, scaled by 1 + strain."""
    atoms = network.atoms
    atoms.calc = MSMCalculator(springs, material=material)
    expand(atoms, strain)
    return atoms


def scaled(network, s):
    """The same network with every length multiplied by s."""
    springs = network.springs.replace(rest_length=network.springs.rest_length_p * s)
    return Network(network.positions * s, springs, network.box * s, network.cutoff * s)


def periodic_table(x_n3, box, cutoff, k=1.0):
    """All minimum-image pairs closer than ``cutoff`` by brute force (cutoff < box / 2)."""
    i, j = np.triu_indices(len(x_n3), 1)
    d = x_n3[j] - x_n3[i]
    shift = -np.round(d / box).astype(np.int64)
    d = d + shift * box
    length = np.linalg.norm(d, axis=1)
    near = length < cutoff
    return SpringTable(np.stack([i[near], j[near]], 1), k, length[near], n_nodes=len(x_n3),
                       shifts=shift[near], periodic=True)


def exits_with_usage_error(capsys, argv, message):
    """``ase-msm argv`` is an argparse error (exit 2, usage line, ``message``, no traceback)."""
    with pytest.raises(SystemExit) as stop:
        main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2, err
    assert "usage: ase-msm" in err and message in err and "Traceback" not in err
    return err
