"""The ``msm-network`` io format for ASE: network files (``Network.save``'s .npz) as Atoms.

``read_msm_network(path)`` gives the nodes as ``Network.make_atoms()`` does (cell = box,
pbc as the network, a free network's non-inner nodes under FixAtoms, per-node array ``inner``), ``atoms.info["msm_cutoff"]``,
and an MSMCalculator carrying the file's spring table, with the dispersion ``D`` stored in
the file (``Network.save(..., D=...)``, or written by ``write_msm_network``), else the D a
tuned table records (``SpringTable.tuned_D``), else D = 0 (plain springs);
``atoms.info["msm_D"]`` says which.  A file whose D differs from its table's ``tuned_D``
raises the calculator's ValueError naming both.
``write_msm_network(path, atoms)`` writes Atoms that carry an MSMCalculator back as a
network file (reference positions = the atoms' positions; the calculator's spring table,
stiffness included, a periodic one with the shifts of those positions; ``info["msm_cutoff"]``, which ``Network.atoms`` / ``make_atoms`` set).  ASE finds both through the
plugin in ``ase_msm.io.plugin``.
"""
import numpy as np
from ase import Atoms

from ..kernel.calculator import MSMCalculator
from ..model.geometry import nearest_shifts
from ..model.network import Network
from ..model.springs import SpringTable

SHEAR_TOLERANCE = 1e-6  # off-diagonal cell entries up to this fraction of the box are round-off


def read_msm_network(filename: str, index=None) -> Atoms:
    """The network file ``filename`` as Atoms with an MSMCalculator (one image: ``index`` is ignored)."""
    network = Network.load(filename)
    with np.load(filename, allow_pickle=False) as data:
        tuned_D = network.springs.tuned_D
        D = float(data["D"]) if "D" in data.files else (0.0 if tuned_D is None else tuned_D)
    atoms = network.make_atoms()
    atoms.info["msm_D"] = D  # make_atoms sets msm_cutoff
    atoms.calc = MSMCalculator(network.springs, D=D)
    return atoms


def write_msm_network(filename: str, atoms: Atoms) -> None:
    """Write ``atoms`` (with an MSMCalculator and ``info["msm_cutoff"]``) as a network file."""
    if isinstance(atoms, (list, tuple)):
        if len(atoms) != 1:
            raise ValueError(f"a network file holds one image, got {len(atoms)}")
        atoms = atoms[0]
    if not isinstance(atoms.calc, MSMCalculator):
        raise ValueError("writing a network file needs atoms whose calc is an MSMCalculator (the springs)")
    if "msm_cutoff" not in atoms.info:
        raise ValueError("writing a network file needs atoms.info['msm_cutoff'] (the spring cutoff; "
                         "Network.atoms and Network.make_atoms set it)")
    springs = atoms.calc.springs
    if springs.periodic:
        cell = atoms.cell.array
        shear = float(np.abs(cell - np.diag(np.diag(cell))).max())
        if shear > SHEAR_TOLERANCE * float(np.abs(np.diag(cell)).max()):  # FrechetCellFilter leaves ~1e-8
            raise ValueError(f"a periodic network file holds an orthorhombic box; the cell has off-diagonal entries "
                             f"up to {shear:.3g} Å (cell {cell.round(6).tolist()})")
        # the shifts of the atoms' positions (after atoms.wrap(), say), as the calculator uses them
        springs = SpringTable(springs.pairs_p2, springs.stiffness_p, springs.rest_length_p, springs.n_nodes,
                              nearest_shifts(atoms.positions, springs.pairs_p2, atoms.cell.array), periodic=True,
                              tuned_D=springs.tuned_D)
    inner = atoms.get_array("inner").astype(bool) if "inner" in atoms.arrays else None
    network = Network(atoms.positions, springs, np.diag(atoms.cell.array), atoms.info["msm_cutoff"], inner)
    network.save(filename, overwrite=True, D=atoms.calc.D)
