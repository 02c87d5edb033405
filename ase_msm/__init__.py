"""ase_msm: disordered mass-spring models of amorphous solids for ASE (Kot 2021)."""
from . import tuning
from .calculator import MSMCalculator, SpringCollapseError
from .hardy import HardyProbes, hardy_stresses, node_probes, von_mises
from .material import Material
from .network import Network, cubic_lattice_network, random_network
from .solve import ConvergenceError, MSMNewton, curvature_scale
from .springs import SpringTable

__all__ = ["ConvergenceError", "HardyProbes", "MSMCalculator", "MSMNewton", "Material", "Network",
           "SpringCollapseError", "SpringTable", "cubic_lattice_network", "curvature_scale", "hardy_stresses",
           "node_probes", "random_network", "tuning", "von_mises"]
