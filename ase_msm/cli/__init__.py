"""The command-line layer: every argparse parser and every printed table, nothing else.

``ase-msm`` is ``main``; ``args`` validates values at parse time; ``scenes`` (run, pareto)
and ``paper`` (demo, cube, variants, young) are the commands; ``tables`` and ``plots`` what
they print and draw.
"""
from .main import build_parser, main

__all__ = ["build_parser", "main"]
