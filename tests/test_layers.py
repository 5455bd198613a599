"""The library's layers, read off the tree: a module imports only from its own layer or earlier ones,
and no module imports another in a cycle.

A module's layer is its folder under `floverse_lite/` (or, for the few modules at the top, its name).
"""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "floverse_lite"
LAYERS = [  # in import order
    {"errors", "fileio", "validate", "provenance"},
    {"geometry"},
    {"sim"},
    {"data"},
    {"models"},
    {"train"},
    {"evaluation"},
    {"plots", "result_plots", "samples", "notebook"},
    {"experiments"},
    {"cli", "bench", "__main__"},
]
LAYER_OF = {name: k for k, names in enumerate(LAYERS) for name in names}


def _module_name(path: Path) -> str:
    """Dotted name under floverse_lite: geometry/astar.py -> 'geometry.astar', cli/__init__.py -> 'cli'."""
    parts = list(path.relative_to(PKG).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PKG.rglob("*.py"))
            if p != PKG / "__init__.py" and "__pycache__" not in p.parts}


MODULES = _modules()


def _resolve(name: str, path: Path, node: ast.ImportFrom) -> list[str]:
    """Kit modules (dotted, under floverse_lite) that one `from ... import ...` names."""
    if node.level:
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        base = package[:len(package) - (node.level - 1)] if node.level > 1 else package
        target = base + (node.module.split(".") if node.module else [])
    elif node.module and node.module.split(".")[0] == "floverse_lite":
        target = node.module.split(".")[1:]
    else:
        return []
    dotted = ".".join(target)
    out = [dotted] if dotted else []
    for alias in node.names:  # `from . import collect` names a module
        sub = ".".join(target + [alias.name])
        if sub in MODULES:
            out.append(sub)
    return [m for m in out if m]


def _imports(name: str, path: Path) -> set[str]:
    """Kit modules (dotted) imported by a file, at the top or inside functions."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            out.update(_resolve(name, path, node))
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".", 1)[1] for a in node.names if a.name.startswith("floverse_lite."))
    return out


def _layer(dotted: str) -> int:
    return LAYER_OF[dotted.split(".")[0]]


def test_every_module_is_in_a_layer():
    missing = sorted({m.split(".")[0] for m in MODULES} - set(LAYER_OF))
    assert not missing, f"put these folders or modules in a layer in tests/test_layers.py: {missing}"


def test_layer_folders_are_packages():
    for names in LAYERS:
        for n in names:
            if (PKG / n).is_dir():
                assert (PKG / n / "__init__.py").is_file(), f"floverse_lite/{n}/ has no __init__.py"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_respect_layers(name):
    for dep in _imports(name, MODULES[name]):
        assert _layer(dep) <= _layer(name), f"{name} (layer {_layer(name)}) imports {dep} from layer {_layer(dep)}"


def test_no_import_cycles():
    graph = {n: {d for d in _imports(n, p) if d in MODULES and d != n} for n, p in MODULES.items()}
    state = {}

    def visit(n, stack):
        state[n] = "active"
        for d in sorted(graph[n]):
            assert state.get(d) != "active", f"import cycle: {' -> '.join(stack + [n, d])}"
            if d not in state:
                visit(d, stack + [n])
        state[n] = "done"

    for n in sorted(graph):
        if n not in state:
            visit(n, [])


def test_the_checker_sees_a_later_layer_import(tmp_path):
    """The rule can fail: a geometry module importing the simulator is caught."""
    bad = PKG / "geometry" / "astar.py"
    node = ast.parse("from ..sim.simulator import Simulator").body[0]
    deps = _resolve("geometry.astar", bad, node)
    assert deps == ["sim.simulator"] and _layer(deps[0]) > _layer("geometry.astar")


BLOCK_TORCH = """
import sys
class _NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ImportError("torch is blocked in this test")
sys.meta_path.insert(0, _NoTorch())
"""


@pytest.mark.parametrize("module, blocked", [("floverse_lite.evaluation.baselines", False),
                                             ("floverse_lite.models.policy", True)])
def test_classical_agents_import_without_torch(module, blocked):
    """The classical agents and their `Task` need numpy only; the check fails where torch is needed (the policy)."""
    import subprocess
    import sys

    code = BLOCK_TORCH + f"import {module}\nfrom floverse_lite.evaluation.agent import Task\nprint(Task.__module__)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=PKG.parent)
    if blocked:
        assert r.returncode != 0 and "torch is blocked" in r.stderr
    else:
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip() == "floverse_lite.sim.episode"
