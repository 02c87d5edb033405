"""Writing output files atomically, never overwriting one unasked."""
import os
import tempfile


def check_fresh(path, overwrite=False):
    """Raise FileExistsError if ``path`` exists and ``overwrite`` is not set (check early,
    before expensive work); returns ``path`` as a string."""
    path = os.fspath(path)
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
    return path


def write_atomically(path, write, overwrite=False, binary=False):
    """Call ``write(handle)`` on a temporary file next to ``path``, then move it into place.

    An existing ``path`` raises FileExistsError unless ``overwrite``; a failing ``write``
    leaves no file behind (neither ``path`` nor the temporary).  Returns ``path``.
    """
    path = check_fresh(path, overwrite)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"cannot write {path}: folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".", suffix=".part")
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


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask
