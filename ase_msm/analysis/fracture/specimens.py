"""Test pieces: a chain, a fibre bundle between rigid plates, a bar with an (inclined) edge notch.

Each returns (atoms at rest, springs, Loading): the load always pulls along ``direction``.
"""
import numpy as np
from ase import Atoms
from ase.constraints import FixedLine

from ...model.springs import SpringTable
from .loading import Loading


def chain(n_springs, spacing=1.0, stiffness=1.0, control="displacement"):
    """Springs in series along x, node 0 held, the last node pulled; the others move along x only."""
    x_n3 = np.zeros((n_springs + 1, 3))
    x_n3[:, 0] = spacing * np.arange(n_springs + 1)
    pairs = np.stack([np.arange(n_springs), np.arange(1, n_springs + 1)], axis=1)
    springs = SpringTable(pairs, stiffness, np.full(n_springs, float(spacing)))
    base, grip = np.zeros(n_springs + 1, bool), np.zeros(n_springs + 1, bool)
    base[0], grip[-1] = True, True
    inner = np.arange(1, n_springs)
    loading = Loading(base, grip, (1.0, 0.0, 0.0), control,
                      constraints=[FixedLine(inner, (1.0, 0.0, 0.0))] if inner.size else [])
    return Atoms(f"X{n_springs + 1}", positions=x_n3), springs, loading


def fibre_bundle(n_fibres, length=1.0, stiffness=1.0, control="force"):
    """``n_fibres`` parallel springs along z between a held base plate and a rigid grip plate
    (every node held: equal load sharing)."""
    side = int(np.ceil(np.sqrt(n_fibres)))
    i = np.arange(n_fibres)
    xy = 2.0 * length * np.stack([i % side, i // side], axis=1).astype(float)
    x_n3 = np.zeros((2 * n_fibres, 3))
    x_n3[:n_fibres, :2] = x_n3[n_fibres:, :2] = xy
    x_n3[n_fibres:, 2] = length
    springs = SpringTable(np.stack([i, i + n_fibres], axis=1), stiffness, np.full(n_fibres, float(length)))
    base = np.arange(2 * n_fibres) < n_fibres
    return Atoms(f"X{2 * n_fibres}", positions=x_n3), springs, Loading(base, ~base, (0.0, 0.0, 1.0), control)


def notch_cut(positions_n3, pairs_p2, start_2, depth, angle_deg, reach):
    """Springs whose x-y projection crosses the notch segment from ``start_2`` (x, y) of length
    ``depth`` at ``angle_deg`` from the y axis toward +x (through every z; extended ``reach``
    behind the start so that the face's springs are cut too)."""
    t = np.array([np.sin(np.radians(angle_deg)), np.cos(np.radians(angle_deg))])
    p0 = np.asarray(start_2, float) - reach * t
    p1 = np.asarray(start_2, float) + depth * t
    a_p2, b_p2 = positions_n3[pairs_p2[:, 0], :2], positions_n3[pairs_p2[:, 1], :2]

    def side(o, q, r_p2):
        return (q[0] - o[0]) * (r_p2[:, 1] - o[1]) - (q[1] - o[1]) * (r_p2[:, 0] - o[0])

    def side_of(o_p2, q_p2, r):
        return (q_p2[:, 0] - o_p2[:, 0]) * (r[1] - o_p2[:, 1]) - (q_p2[:, 1] - o_p2[:, 1]) * (r[0] - o_p2[:, 0])

    return ((side(p0, p1, a_p2) * side(p0, p1, b_p2) < 0)
            & (side_of(a_p2, b_p2, p0) * side_of(a_p2, b_p2, p1) < 0))


def notched_bar(network, springs, depth, angle_deg=0.0, control="displacement"):
    """An edge-notched bar: ``network``'s box pulled along x (the nodes within a cutoff of x = 0
    held, those of x = L pulled), a notch from the face y = 0 at x = L / 2 (``notch_cut``).
    Returns (atoms, the table without the notch's springs, Loading)."""
    box, x_n3 = np.asarray(network.box, float), network.positions
    cut_p = notch_cut(x_n3, springs.pairs_p2, (0.5 * box[0], 0.0), depth, angle_deg, network.cutoff)
    keep = ~cut_p
    table = SpringTable(springs.pairs_p2[keep], springs.stiffness_p[keep], springs.rest_length_p[keep],
                        n_nodes=springs.n_nodes)
    base, grip = x_n3[:, 0] < network.cutoff, x_n3[:, 0] > box[0] - network.cutoff
    atoms = network.make_atoms(constrained=False)
    return atoms, table, Loading(base, grip, (1.0, 0.0, 0.0), control)


def rail_lattice(network, springs):
    """``network`` (a cubic lattice) pulled along x with every node on a line along x
    (FixedLine): a homogeneous stretch is then the exact equilibrium at any strain, so the
    axial springs all carry the strain u / (grip span).  Returns (atoms, springs, Loading)."""
    x_n3, box = network.positions, np.asarray(network.box, float)
    base, grip = x_n3[:, 0] < network.cutoff, x_n3[:, 0] > box[0] - network.cutoff
    inner = np.flatnonzero(~(base | grip))
    return (network.make_atoms(constrained=False), springs,
            Loading(base, grip, (1.0, 0.0, 0.0), "displacement", constraints=[FixedLine(inner, (1.0, 0.0, 0.0))]))
