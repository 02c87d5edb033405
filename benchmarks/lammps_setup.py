"""A spring network in LAMMPS (the `lammps` wheel, benchmarks only): harmonic bonds, one bond
type per spring (K = k/2, r0 = L0), the atoms in the network's order, ``fixed`` nodes held.

The wheel links MPICH's libmpi.so.12, which lives in the venv's lib folder: it is loaded
first here, so no LD_LIBRARY_PATH is needed.  ``open_lammps`` raises ImportError or
OSError when LAMMPS cannot be loaded; callers skip their LAMMPS rows with a message.
"""
import ctypes
import os
import sys
import tempfile

import numpy as np


def load_lammps():
    """The lammps class, after loading MPICH's libmpi.so.12 globally (ImportError/OSError if absent)."""
    libmpi = os.path.join(sys.prefix, "lib", "libmpi.so.12")
    if os.path.exists(libmpi):
        ctypes.CDLL(libmpi, mode=ctypes.RTLD_GLOBAL)
    from lammps import lammps

    return lammps


def open_lammps(springs, x_n3, fixed):
    """A serial LAMMPS instance holding the network at positions ``x_n3`` (read_data done)."""
    lmp = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "body.data")
        P, n = len(springs), len(x_n3)
        lo, hi = x_n3.min(axis=0) - 1.0, x_n3.max(axis=0) + 1.0
        with open(path, "w") as out:
            out.write(f"ase_msm network\n\n{n} atoms\n{P} bonds\n2 atom types\n{P} bond types\n\n")
            for c, axis in enumerate("xyz"):
                out.write(f"{lo[c]:.10f} {hi[c]:.10f} {axis}lo {axis}hi\n")
            out.write("\nMasses\n\n1 1.0\n2 1.0\n\nBond Coeffs\n\n")
            np.savetxt(out, np.column_stack([np.arange(1, P + 1), 0.5 * springs.stiffness_p,
                                             springs.rest_length_p]), fmt="%d %.17g %.17g")
            out.write("\nAtoms # bond\n\n")
            np.savetxt(out, np.column_stack([np.arange(1, n + 1), np.ones(n), 1 + fixed, x_n3]),
                       fmt="%d %d %d %.17g %.17g %.17g")
            out.write("\nBonds\n\n")
            ids = np.arange(1, P + 1)
            np.savetxt(out, np.column_stack([ids, ids, springs.pairs_p2 + 1]), fmt="%d")
        for command in ["units metal", "atom_style bond", "boundary f f f", "atom_modify map array sort 0 0",
                        "bond_style harmonic", f"read_data {path}", "group frozen type 2",
                        "fix hold frozen setforce 0.0 0.0 0.0", "neighbor 0.3 bin"]:
            lmp.command(command)
    return lmp
