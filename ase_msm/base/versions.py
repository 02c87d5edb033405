"""The versions a result was made with: ase_msm's own and its numerical dependencies'."""
from importlib.metadata import PackageNotFoundError, version

PACKAGES = ("ase_msm", "ase", "numpy", "scipy", "numba", "matscipy")


def package_version(name: str = "ase_msm") -> str:
    """The installed version of ``name`` ("0+unknown" for a source tree never installed)."""
    try:
        return version(name)  # ase_msm's single source: pyproject.toml
    except PackageNotFoundError:
        return "0+unknown"


def versions() -> dict:
    """{package: version} of ``PACKAGES``, for a report or a database row."""
    return {name: package_version(name) for name in PACKAGES}
