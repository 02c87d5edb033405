"""Command-line argument types and output-file handling for ``ase-msm``.

Each validator is an argparse ``type=``: it returns the parsed value or raises
``argparse.ArgumentTypeError`` naming the value and the allowed range, so a bad physical
value is an argparse error (usage line, exit code 2, no traceback) at parse time:

    parser.add_argument("--nu", type=poisson_ratio, default=0.25, help="Poisson ratio")

``database`` checks a ``--db`` name (a .db or .json file that, if it exists, opens as an
ase.db; or a server URL).  ``add_common_options(parser, outputs=True)`` adds ``--quiet`` (and ``--overwrite``);
``check_outputs(parser, args, *names)`` refuses, at parse time, an output that is a folder,
whose folder is missing, whose extension ase_msm does not write for that option
(``--output``: .traj; ``--plot``: what matplotlib saves) or that exists (without
``--overwrite``); the scenes then write every file atomically (``ase_msm.base.atomic``), so a
failed or interrupted run leaves no partial file.  ``quiet(args)`` is a
context manager that silences standard output with ``--quiet``.
"""
import argparse
import contextlib
import io
import math
import os

from ..base.checks import FMAX_FLOOR
from ..model.material import D_RANGE, NU_RANGE


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def finite_float(text: str) -> float:
    """Any finite number (an angle, an offset)."""
    return _number(text)


def positive_float(text: str) -> float:
    """A finite number > 0 (moduli, force tolerances, lengths)."""
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return value


def force_tolerance(text: str) -> float:
    """An fmax in eV/Å, no smaller than ``checks.FMAX_FLOOR`` (round-off: never reached)."""
    value = positive_float(text)
    if value < FMAX_FLOOR:
        raise argparse.ArgumentTypeError(f"{text} is below {FMAX_FLOOR:g} eV/Å: round-off keeps the forces above it")
    return value


def poisson_ratio(text: str) -> float:
    """nu in the open interval (-1, 0.5): the limits are unstable (Section 2)."""
    value = _number(text)
    if not (NU_RANGE[0] < value < NU_RANGE[1]):
        raise argparse.ArgumentTypeError(f"nu={text} is outside the open interval {NU_RANGE}")
    return value


def dispersion(text: str) -> float:
    """D in the open interval (-0.5, 1) (Eq. 11: the limits are unstable)."""
    value = _number(text)
    if not (D_RANGE[0] < value < D_RANGE[1]):
        raise argparse.ArgumentTypeError(f"D={text} is outside the open interval {D_RANGE}")
    return value


def network_file(text: str) -> str:
    """An existing network file (``Network.save``'s .npz); its contents are read by the command."""
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f"{text} is not a file" if os.path.exists(text) else f"{text} does not exist")
    return text


def _integer(text: str, name: str = "") -> int:
    """``text`` as an int; an argparse error naming it (and ``name``) otherwise."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name}{' ' if name else ''}{text!r} is not an integer") from None


def positive_int(text: str) -> int:
    """An integer >= 1 (counts: lattice nodes, rejections)."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} must be >= 1")
    return value


def network_output(text: str) -> str:
    """A network file to write: a name ending in .npz (``Network.save``'s format)."""
    if not text.lower().endswith(".npz"):
        raise argparse.ArgumentTypeError(f"{text}: a network file is written as .npz; use a name ending in .npz")
    return text


def strain(text: str) -> float:
    """A non-zero engineering strain in (-1, 1) (relative length change)."""
    value = _number(text)
    if value == 0 or not (-1.0 < value < 1.0):
        raise argparse.ArgumentTypeError(f"strain={text} must be non-zero and inside (-1, 1)")
    return value


def seed(text: str) -> int:
    """A random seed: an integer in [0, 2^32)."""
    value = _integer(text, "seed")
    if not (0 <= value < 2**32):
        raise argparse.ArgumentTypeError(f"seed {text} must lie in [0, 2^32)")
    return value


def database(text: str) -> str:
    """An ase.db name: a .db (SQLite) or .json file, or a postgresql:// / mysql:// URL; an
    existing file must open as a database (rows are appended to it)."""
    if text.startswith(("postgresql://", "mysql://", "mariadb://")):
        return text
    if os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text} is a folder; give a file name")
    if os.path.splitext(text)[1] not in (".db", ".json"):
        raise argparse.ArgumentTypeError(f"{text}: use a .db (SQLite) or .json file, or a postgresql:// URL")
    if os.path.exists(text):
        from ase.db import connect

        try:
            len(connect(text))
        except Exception as error:  # sqlite3.DatabaseError, JSONDecodeError, ...
            raise argparse.ArgumentTypeError(f"{text} exists and is not an ase.db database ({error})") from None
    return text


def add_common_options(parser: argparse.ArgumentParser, outputs: bool = True) -> None:
    """``--quiet`` and, for commands that write files, ``--overwrite``."""
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    if outputs:
        parser.add_argument("--overwrite", action="store_true", help="replace existing output files")


TRAJECTORY_EXTENSIONS = (".traj",)  # the scenes write ASE's Trajectory (ulm) format only


def plot_extensions() -> tuple[str, ...]:
    """The file extensions matplotlib's savefig writes (empty when matplotlib is missing)."""
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError:
        return ()
    return tuple(sorted("." + ext for ext in FigureCanvasBase.get_supported_filetypes()))


def output_extensions(name: str) -> tuple[str, ...]:
    """The extensions ase_msm can write for the output option ``name`` (empty: not checked)."""
    if name == "output":
        return TRAJECTORY_EXTENSIONS
    if name == "plot":
        return plot_extensions()
    return ()


def check_outputs(parser: argparse.ArgumentParser, args: argparse.Namespace, *names: str) -> None:
    """argparse errors for the output options ``names`` (values '' or None: no file).

    Refused: a folder (``--output .``), a missing folder, an extension that ase_msm does
    not write for that option (``output_extensions``; the message lists the allowed ones),
    and an existing file without ``--overwrite``.  ``--db`` may name an existing file (a
    database collects rows) or a server URL (not a file: not checked here)."""
    for name in names:
        path = getattr(args, name)
        if not path or "://" in path:
            continue
        folder = os.path.dirname(os.path.abspath(path))
        option = "the file" if name == "path" else "--" + name.replace("_", "-")  # path: a positional
        if os.path.isdir(path):
            parser.error(f"{option} {path} is a folder; give a file name")
        if not os.path.isdir(folder):
            parser.error(f"{option} {path}: the folder {folder} does not exist")
        allowed = output_extensions(name)
        if allowed and os.path.splitext(path)[1].lower() not in allowed:
            parser.error(f"{option} {path}: ase_msm cannot write that format here; "
                         f"use a name ending in {', '.join(allowed)}")
        if os.path.exists(path) and name != "db" and not getattr(args, "overwrite", False):
            parser.error(f"{option} {path} exists; pass --overwrite or choose another name")


@contextlib.contextmanager
def quiet(args: argparse.Namespace):
    """Swallow standard output when ``args.quiet`` is set."""
    if getattr(args, "quiet", False):
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    else:
        yield
