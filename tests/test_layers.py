"""The package's layers: every module imports only from its own layer or the ones below, no
import cycle anywhere, no private name across layers, no two modules with one name.

Read from the source (ast), imports inside functions included."""
import ast
import importlib
import pathlib
import sys
from collections import defaultdict

import pytest

from ase_msm._moved import MOVED

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "ase_msm"
LAYERS = ("base", "model", "kernel", "static", "analysis", "tuning", "io", "scenes", "cli")
TOP = ("__init__", "__main__", "_moved")  # the public face and `python -m ase_msm`: may import from every layer


def _modules():
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(name, path, modules):
    """[(imported module, [names])] of ase_msm modules that ``name`` imports."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(a.name, []) for a in node.names if a.name.startswith("ase_msm")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("ase_msm"):
                continue
            names = [a.name for a in node.names]
            submodules = [f"{target}.{n}" for n in names if f"{target}.{n}" in modules]
            found += [(m, []) for m in submodules]
            rest = [n for n in names if f"{target}.{n}" not in modules]
            if rest or not submodules:  # ``from . import run`` imports the module run, not its package's names
                found.append((target, rest))
    return found


def _layer(module):
    parts = module.split(".")
    return "top" if len(parts) == 1 or parts[1] in TOP else parts[1]


def _graph():
    modules = _modules()
    return modules, {name: _imports(name, path, modules) for name, path in modules.items()}


def test_every_module_sits_in_a_layer():
    modules, _ = _graph()
    stray = [m for m in modules if _layer(m) not in LAYERS + ("top",)]
    assert not stray, f"modules outside the layers {LAYERS}: {stray}"


def test_imports_go_down_only():
    _, graph = _graph()
    upward = []
    for name, imports in graph.items():
        mine = _layer(name)
        if mine == "top":
            continue
        for target, _ in imports:
            theirs = _layer(target)
            if theirs == "top" or LAYERS.index(theirs) > LAYERS.index(mine):
                upward.append(f"{name} -> {target}")
    assert not upward, "imports that go up a layer (or to the package's top): " + ", ".join(upward)


def test_no_import_cycle():
    _, graph = _graph()
    edges = defaultdict(set)
    for name, imports in graph.items():
        for target, _ in imports:
            parent = target
            # an import of a.b.c runs a/__init__ and a/b/__init__ too: only the module named counts here
            if parent != name:
                edges[name].add(parent)
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_no_private_name_across_layers():
    _, graph = _graph()
    private = [f"{name} imports {target}.{n}" for name, imports in graph.items() for target, names in imports
               for n in names if n.startswith("_") and _layer(target) != _layer(name) and _layer(name) != "top"]
    assert not private, ", ".join(private)


def test_no_two_modules_share_a_name():
    modules, _ = _graph()
    leaves = defaultdict(list)
    for name, path in modules.items():
        if path.name != "__init__.py":
            leaves[name.rpartition(".")[2]].append(name)
    assert not {k: v for k, v in leaves.items() if len(v) > 1}


@pytest.mark.parametrize("old, new", sorted(MOVED.items()))
def test_the_old_module_paths_still_work_with_a_warning_naming_the_new_place(old, new):
    """One release of grace: ``import ase_msm.solve`` gives ase_msm.static.newton, and says so."""
    sys.modules.pop(f"ase_msm.{old}", None)
    with pytest.warns(DeprecationWarning, match=f"ase_msm.{old} moved to ase_msm.{new}"):
        module = importlib.import_module(f"ase_msm.{old}")
    assert module is importlib.import_module(f"ase_msm.{new}")
    assert module.__spec__.name == f"ase_msm.{new}"  # the real module's spec is kept (pickling, reload)


def test_old_names_of_the_compiled_kernel_and_the_bare_attribute_warn():
    import ase_msm
    from ase_msm.kernel import compiled

    with pytest.warns(DeprecationWarning, match="ase_msm.kernel.two_pass moved to ase_msm.kernel.compiled"):
        assert ase_msm.kernel.two_pass is compiled.two_pass
    vars(ase_msm).pop("hardy", None)  # an earlier ``import ase_msm.hardy`` bound it
    with pytest.warns(DeprecationWarning, match="ase_msm.hardy moved to ase_msm.analysis.hardy"):
        assert ase_msm.hardy is importlib.import_module("ase_msm.analysis.hardy")
    with pytest.raises(AttributeError):
        ase_msm.kernel.no_such_name
