"""Colour atoms by a per-atom array with ase gui's own code, without a display.

ase 3.30: ``ColorWindow.toggle`` takes the min and max of ``View.get_color_scalars``,
``ColorWindow.update_colormap`` builds the colour scale and ``View.get_colors`` maps the
scalars to colours.  The first needs Tk widgets, so its two lines are repeated here;
the other two are ase's functions, called on a stand-in for the GUI object.
"""
import types

import numpy as np
from ase.gui.colors import ColorWindow
from ase.gui.view import View


class HeadlessGUI:
    get_colors = View.get_colors
    get_color_scalars = View.get_color_scalars

    def __init__(self, atoms):
        self.atoms = atoms

    def draw(self):
        pass


def gui_colours(atoms, key):
    """The colour ase gui gives each atom when colouring by the array ``key`` (hex strings)."""
    gui = HeadlessGUI(atoms)
    gui.colormode = key
    scalars = np.ma.array([gui.get_color_scalars(0)])  # as ColorWindow.toggle, one frame
    gui.colormode_data = None, np.min(scalars), np.max(scalars)
    ColorWindow.update_colormap(types.SimpleNamespace(gui=gui), "default")
    return gui.get_colors()
