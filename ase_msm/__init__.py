"""ase_msm: disordered mass-spring models of amorphous solids for ASE (Kot 2021)."""
from .calculator import MSMCalculator, SpringCollapseError
from .material import Material
from .network import Network, cubic_lattice_network, random_network
from .springs import SpringTable

__all__ = ["Material", "MSMCalculator", "Network", "SpringCollapseError", "SpringTable",
           "cubic_lattice_network", "random_network"]
