"""The public API is documented: numpydoc sections on every function and class ``ase_msm`` exports.

Each one's docstring has a Parameters section (Attributes for a dataclass) that names every
argument of its signature (the constructor's for a class), so a new argument without its
line in the docstring fails here.
"""
import dataclasses
import inspect
import re

import pytest

import ase_msm
from ase_msm import tuning

TUNING = ("kl_const", "kl_tune", "ikl_tune", "elastic_tune", "variants", "probe_nodes")
PUBLIC = [(name, getattr(ase_msm, name)) for name in ase_msm.__all__] + \
         [(f"tuning.{name}", getattr(tuning, name)) for name in TUNING]
DOCUMENTED = [(name, obj) for name, obj in PUBLIC if inspect.isclass(obj) or inspect.isfunction(obj)]


def section(doc, title):
    """The names listed in the numpydoc section ``title`` of ``doc`` (None if there is none)."""
    lines = doc.splitlines()
    for i, line in enumerate(lines[:-1]):
        if line.strip() == title and re.fullmatch(r"-{3,}", lines[i + 1].strip()):
            names = []
            for entry in lines[i + 2:]:
                if re.fullmatch(r"-{3,}", entry.strip()):  # the next section's underline
                    names = names[:-1]
                    break
                if entry and not entry[0].isspace():
                    names += [n.strip() for n in entry.split(" : ")[0].split(",")]
            return names
    return None


def arguments(obj):
    try:
        signature = inspect.signature(obj)
    except ValueError:  # an exception class: BaseException's (*args)
        return ["message"]
    names = []
    for p in signature.parameters.values():
        names.append({p.VAR_KEYWORD: "**", p.VAR_POSITIONAL: "*"}.get(p.kind, "") + p.name)
    return names


def test_the_exports_include_the_users_names():
    names = {name for name, _ in DOCUMENTED}
    assert {"MSMCalculator", "Material", "SpringTable", "Network", "random_network", "MSMNewton", "elastic_tensor",
            "HardyProbes", "load_scene", "run_scene", "Scene", "tuning.kl_tune"} <= names


@pytest.mark.parametrize("name, obj", DOCUMENTED, ids=[name for name, _ in DOCUMENTED])
def test_numpydoc_sections_name_every_argument(name, obj):
    doc = inspect.getdoc(obj) or ""
    assert doc.strip(), f"{name} has no docstring"
    listed = section(doc, "Parameters")
    if dataclasses.is_dataclass(obj) and listed is None:
        listed = section(doc, "Attributes")
        expected = [f.name for f in dataclasses.fields(obj)]
    else:
        expected = arguments(obj)
    assert listed is not None, f"{name}: no numpydoc Parameters section"
    missing = [arg for arg in expected if arg not in listed]
    assert not missing, f"{name}: the docstring's section does not name {missing}"
    unknown = [entry for entry in listed if entry not in expected]
    assert not unknown, f"{name}: the docstring names {unknown}, which the signature does not have"


def test_the_section_reader_sees_missing_and_extra_names():
    def f(a, b=1, **kwargs):
        """One line.

        Parameters
        ----------
        a : int
            The first.
        c, d
            Not arguments.

        Returns
        -------
        int
        """
    assert section(inspect.getdoc(f), "Parameters") == ["a", "c", "d"]
    assert arguments(f) == ["a", "b", "**kwargs"]
    assert section(inspect.getdoc(f), "Raises") is None
