"""Registers MSMCalculator with ASE's plugin system (entry-point group ``ase.plugins``)."""
from ase._4.plugins.plugin import CalculatorPlugin

__ase_plugins__ = {
    CalculatorPlugin(
        "msm",
        implementation="ase_msm.calculator.MSMCalculator",
        citation="M. Kot, Mass Spring Models of Amorphous Solids, ChemEngineering 5, 3 (2021)",
    )
}
