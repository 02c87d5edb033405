"""The loads of the paper's scenes: a uniform expansion and a uniaxial strain along x."""
from ase.constraints import FixAtoms, FixCartesian

from ..kernel.calculator import MSMCalculator
from .uniaxial import sliding_constraints

BORDERS = ("frozen", "fixed_x", "sliding")


def expand(atoms, strain):
    """Scale positions and cell uniformly about the origin by 1 + strain."""
    atoms.set_cell(atoms.cell * (1.0 + strain), scale_atoms=True)


def uniaxial_atoms(network, springs, material, strain, borders="frozen"):
    """Figure 3's set-up: the body scaled along x by 1 + strain, its x-borders held.

    The nodes within ``network.cutoff`` of either x face hold the imposed strain:
    ``borders='frozen'`` fixes them (FixAtoms), ``'fixed_x'`` only their x coordinate
    (FixCartesian), ``'sliding'`` only their x coordinate plus the minimal pin against
    rigid motion (``uniaxial.sliding_constraints``: every face free to contract).  All
    others, the y and z faces included, are free.
    """
    if borders not in BORDERS:
        raise ValueError(f"borders={borders!r}; choose one of {BORDERS}")
    atoms = network.atoms
    x = atoms.positions[:, 0]
    held = (x < network.cutoff) | (x > network.box[0] - network.cutoff)
    if borders == "sliding":
        atoms.set_constraint(sliding_constraints(atoms.positions, network.box, network.cutoff)[0])
    else:
        atoms.set_constraint(FixAtoms(mask=held) if borders == "frozen" else FixCartesian(held, (True, False, False)))
    atoms.calc = MSMCalculator(springs, material=material)
    atoms.positions[:, 0] *= 1.0 + strain
    return atoms
