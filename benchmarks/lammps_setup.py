"""A spring network in LAMMPS set up as a competent user would (the `lammps` wheel, benchmarks only).

Harmonic bonds (K = k/2, r0 = L0), ``fixed`` nodes held by ``fix setforce``, and the order
that makes LAMMPS's bond loop stream:

- the atoms are listed in LAMMPS's own sort-bin order (``atom_modify sort``, bins of
  ``binsize``): a probe instance holding the atoms alone sorts them once and reports its
  order, the data file lists them in it, so the sort at the start of each run changes
  nothing (a file in another order is re-sorted at the start and its bond list loses the
  order of its coefficients);
- bonds in atom order (the lower-numbered atom first, sorted by it), which with
  ``newton on`` is the order of LAMMPS's bond list;
- one bond type per spring, numbered in bond-list order, so ``k[type]`` and ``r0[type]``
  are read as streams;
- ``suffix="omp"``: ``-sf omp -pk omp <threads>`` (``bond_style harmonic/omp``), else plain
  ``harmonic``.

``LammpsBody.check_order()`` proves the first two after a run: the local atom order is
1..n and the bond types read atom by atom are 1..P.  Positions and forces go through
``scatter_positions`` / ``gather_positions`` / ``gather_forces`` in the network's node order.

The wheel links MPICH's libmpi.so.12, which lives in the venv's lib folder: it is loaded
first here, so no LD_LIBRARY_PATH is needed.  ``open_lammps`` raises ImportError or
OSError when LAMMPS cannot be loaded; callers skip their LAMMPS rows with a message.
"""
import ctypes
import os
import sys
import tempfile

import numpy as np

BOX_MARGIN = 1.0  # Å of empty box around the nodes
SKIN = 0.3  # neighbor skin (there is no pair style: bonds only)


def load_lammps():
    """The lammps class, after loading MPICH's libmpi.so.12 globally (ImportError/OSError if absent)."""
    libmpi = os.path.join(sys.prefix, "lib", "libmpi.so.12")
    if os.path.exists(libmpi):
        ctypes.CDLL(libmpi, mode=ctypes.RTLD_GLOBAL)
    from lammps import lammps

    return lammps


def _box_lines(x_n3):
    lo, hi = x_n3.min(axis=0) - BOX_MARGIN, x_n3.max(axis=0) + BOX_MARGIN
    return "".join(f"{lo[c]:.10f} {hi[c]:.10f} {axis}lo {axis}hi\n" for c, axis in enumerate("xyz"))


def _setup(binsize):
    return ["units metal", "atom_style bond", "boundary f f f", "newton on",
            f"atom_modify map array sort 1000 {binsize:.10g}"]


def _local_ids(lmp):
    n = lmp.extract_global("nlocal")
    return np.ctypeslib.as_array(lmp.extract_atom("id"), shape=(n,)).astype(np.int64).copy()


def sort_order(x_n3, binsize, lammps):
    """LAMMPS's sort-bin order of the nodes (node index per position in the sorted list)."""
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        with tempfile.TemporaryDirectory() as folder:
            path = os.path.join(folder, "atoms.data")
            with open(path, "w") as out:
                out.write(f"probe\n\n{len(x_n3)} atoms\n1 atom types\n\n{_box_lines(x_n3)}\nMasses\n\n1 1.0\n\n"
                          "Atoms # bond\n\n")
                np.savetxt(out, np.column_stack([np.arange(1, len(x_n3) + 1), np.ones(len(x_n3)), np.ones(len(x_n3)),
                                                 x_n3]), fmt="%d %d %d %.17g %.17g %.17g")
            for command in _setup(binsize) + [f"read_data {path}", f"neighbor {SKIN} bin", "run 0"]:
                lmp.command(command)
        return _local_ids(lmp) - 1
    finally:
        lmp.close()


class LammpsBody:
    """A LAMMPS instance holding the network; ``order_n[i]`` is the node that LAMMPS atom i + 1 is."""

    def __init__(self, lmp, order_n, n_bonds, suffix, threads):
        self.lmp, self.order_n, self.n_bonds, self.suffix, self.threads = lmp, order_n, n_bonds, suffix, threads
        self.rank_n = np.empty_like(order_n)
        self.rank_n[order_n] = np.arange(len(order_n))

    @property
    def style(self):
        return f"harmonic/{self.suffix} ({self.threads} thread{'s' * (self.threads > 1)})" if self.suffix \
            else "harmonic"

    def command(self, text):
        self.lmp.command(text)

    def check_order(self):
        """ValueError unless LAMMPS's local atom order is the file's and its bond types run 1..P atom by atom."""
        ids = _local_ids(self.lmp)
        if not np.array_equal(ids, np.arange(1, len(ids) + 1)):
            moved = np.flatnonzero(ids != np.arange(1, len(ids) + 1))
            raise ValueError(f"LAMMPS re-sorted the atoms: local atom {moved[0]} is id {ids[moved[0]]}")
        n = len(ids)
        num_bond = np.ctypeslib.as_array(self.lmp.extract_atom("num_bond"), shape=(n,))
        rows = self.lmp.extract_atom("bond_type")
        types = np.concatenate([np.ctypeslib.as_array(rows[i], shape=(num_bond[i],)) for i in range(n)
                                if num_bond[i]])
        if not np.array_equal(types, np.arange(1, self.n_bonds + 1)):
            bad = np.flatnonzero(types != np.arange(1, len(types) + 1))
            raise ValueError(f"bond types are not sequential in bond-list order (first at bond {bad[:1]})")

    def scatter_positions(self, x_n3):
        self.lmp.scatter_atoms("x", 1, 3, np.ctypeslib.as_ctypes(np.ascontiguousarray(x_n3[self.order_n]).ravel()))

    def _gather(self, name):
        by_id = np.ctypeslib.as_array(self.lmp.gather_atoms(name, 1, 3)).reshape(-1, 3)
        return by_id[self.rank_n].copy()

    def gather_positions(self):
        return self._gather("x")

    def gather_forces(self):
        return self._gather("f")

    def close(self):
        self.lmp.close()


def open_lammps(springs, x_n3, fixed, suffix="omp", threads=1, binsize=None):
    """A serial LAMMPS instance holding the network at positions ``x_n3`` (read_data done, run 0 not).

    ``binsize``: LAMMPS's sort bins (default: the largest rest length, about the cutoff: the fastest of 0.15 (LAMMPS's default here, half the skin), 0.44, 0.885, 2 Å at 431k springs)."""
    lammps = load_lammps()
    binsize = float(binsize or springs.rest_length_p.max())
    order_n = sort_order(x_n3, binsize, lammps)
    rank_n = np.empty_like(order_n)
    rank_n[order_n] = np.arange(len(order_n))
    pairs_p2 = np.sort(rank_n[springs.pairs_p2], axis=1)  # file atom indices, lower first
    bond_p = np.lexsort((pairs_p2[:, 1], pairs_p2[:, 0]))  # bond-list order
    cmdargs = ["-log", "none", "-screen", "none", "-nocite"]
    if suffix:
        cmdargs += ["-sf", suffix, "-pk", suffix, str(threads)]
    lmp = lammps(cmdargs=cmdargs)
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "body.data")
        P, n = len(springs), len(x_n3)
        with open(path, "w") as out:
            out.write(f"ase_msm network\n\n{n} atoms\n{P} bonds\n2 atom types\n{P} bond types\n\n{_box_lines(x_n3)}")
            out.write("\nMasses\n\n1 1.0\n2 1.0\n\nBond Coeffs\n\n")
            np.savetxt(out, np.column_stack([np.arange(1, P + 1), 0.5 * springs.stiffness_p[bond_p],
                                             springs.rest_length_p[bond_p]]), fmt="%d %.17g %.17g")
            out.write("\nAtoms # bond\n\n")
            np.savetxt(out, np.column_stack([np.arange(1, n + 1), np.ones(n), 1 + fixed[order_n], x_n3[order_n]]),
                       fmt="%d %d %d %.17g %.17g %.17g")
            out.write("\nBonds\n\n")
            ids = np.arange(1, P + 1)
            np.savetxt(out, np.column_stack([ids, ids, pairs_p2[bond_p] + 1]), fmt="%d")
        for command in _setup(binsize) + ["bond_style harmonic", f"read_data {path}", "group frozen type 2",
                                          "fix hold frozen setforce 0.0 0.0 0.0", f"neighbor {SKIN} bin"]:
            lmp.command(command)
    return LammpsBody(lmp, order_n, P, suffix, threads)
