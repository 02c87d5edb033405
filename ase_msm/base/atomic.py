"""Writing output files atomically, never overwriting one unasked.

``write_atomically(path, write)`` hands ``write`` an open handle on a hidden temporary
``.<stem>.<random>.part<ext>`` beside the target; the target appears only when the writing
succeeded, and a failure or interrupt leaves neither it nor the temporary.
"""
import os
import tempfile
from collections.abc import Callable, Iterable
from typing import IO

from ase import Atoms

PathLike = str | os.PathLike


def check_fresh(path: PathLike, overwrite: bool = False) -> str:
    """Raise FileExistsError if ``path`` exists and ``overwrite`` is not set (check early,
    before expensive work); returns ``path`` as a string."""
    path = os.fspath(path)
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
    return path


def check_target(path: PathLike, overwrite: bool = False) -> str:
    """``check_fresh``, and ``path`` must name a file (not a folder) in an existing folder:
    IsADirectoryError / FileNotFoundError otherwise.  Returns ``path`` as a string."""
    path = check_fresh(path, overwrite)
    if os.path.isdir(path):
        raise IsADirectoryError(f"cannot write {path}: it is a folder; give a file name")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"cannot write {path}: folder {folder} does not exist")
    return path


def _temporary(path: str) -> tuple[int, str]:
    """A new hidden file beside ``path`` with the same extension: (descriptor, name)."""
    folder, base = os.path.split(os.path.abspath(path))
    stem, ext = os.path.splitext(base)
    return tempfile.mkstemp(dir=folder, prefix=f".{stem}.", suffix=f".part{ext}")


def write_atomically(path: PathLike, write: Callable[[IO], object], overwrite: bool = False,
                     binary: bool = False) -> str:
    """Call ``write(handle)`` on a temporary file next to ``path``, then move it into place.

    An existing ``path`` raises FileExistsError unless ``overwrite``; a failing ``write``
    leaves no file behind (neither ``path`` nor the temporary).  Returns ``path``.
    """
    path = check_target(path, overwrite)
    fd, tmp = _temporary(path)
    try:
        with os.fdopen(fd, "wb" if binary else "w") as handle:
            write(handle)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
        if overwrite:
            os.replace(tmp, path)
        else:
            os.link(tmp, path)  # fails if path appeared meanwhile: no silent overwrite
            os.unlink(tmp)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


FRAME_FORMATS = {".traj": ("traj", True), ".xyz": ("extxyz", False), ".extxyz": ("extxyz", False)}


def write_frames(path: PathLike, frames: Iterable[Atoms], format: str | None = None,
                 overwrite: bool = False) -> str:
    """Write a list of Atoms (e.g. ``springview.result_frame`` frames) with ase.io.write, atomically.

    ``format``: "traj" or "extxyz", default from the extension (.traj, .xyz, .extxyz).
    Per-atom arrays other than ASE's own survive only in extxyz.
    """
    from ase.io import write

    path = os.fspath(path)
    if format is None:
        ext = os.path.splitext(path)[1].lower()
        if ext not in FRAME_FORMATS:
            raise ValueError(f"{path}: choose one of {sorted(FRAME_FORMATS)} or pass format=")
        format, binary = FRAME_FORMATS[ext]
    elif format in ("traj", "extxyz"):
        binary = format == "traj"
    else:
        raise ValueError(f"format={format!r}; choose 'traj' or 'extxyz'")
    frames = list(frames)
    if not frames:
        raise ValueError("no frames to write")
    return write_atomically(path, lambda handle: write(handle, frames, format=format), overwrite, binary)


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask
