"""``python -m ase_msm ...``: the ``ase-msm`` command."""
import sys

from .cli import main

sys.exit(main())
