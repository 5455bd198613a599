"""The library's layers: a module imports only from its own layer or earlier ones, and never in a cycle."""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "floverse_lite"
LAYERS = {
    0: {"errors", "fileio", "grid", "sceneio", "catalogue", "scenes", "floorplan", "navmap", "objectgoals",
        "astar", "plots", "samples", "notebook", "frames"},
    1: {"sim", "episode", "env"},
    2: {"episodes", "collect", "dataset"},
    3: {"models"}, 4: {"train"}, 5: {"evaluate"},
    6: {"cli", "__main__", "bench"},
}
LAYER_OF = {m: k for k, ms in LAYERS.items() for m in ms}


def _imports(path: Path) -> set[str]:
    """Kit modules imported by a file (relative or absolute imports), first component only."""
    tree = ast.parse(path.read_text())
    out = set()
    in_bench = path.parent.name == "bench"
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level and not in_bench and node.module:
                out.add(node.module.split(".")[0])
            elif node.level and not in_bench:
                out.update(a.name for a in node.names)
            elif node.module and node.module.startswith("floverse_lite."):
                out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[1] for a in node.names if a.name.startswith("floverse_lite."))
    return out


def _modules():
    for p in sorted(PKG.glob("*.py")):
        if p.stem != "__init__":
            yield p.stem, p
    for p in sorted((PKG / "bench").glob("*.py")):
        yield "bench", p


def test_every_module_has_a_layer():
    missing = sorted({name for name, _ in _modules()} - set(LAYER_OF))
    assert not missing, f"put these modules in a layer in tests/test_layers.py: {missing}"


@pytest.mark.parametrize("name,path", list(_modules()), ids=lambda v: str(v) if isinstance(v, str) else v.name)
def test_imports_respect_layers(name, path):
    for dep in _imports(path):
        if dep in LAYER_OF:
            assert LAYER_OF[dep] <= LAYER_OF[name], f"{path.name} ({name}) imports {dep} from a later layer"


def test_no_import_cycles():
    graph = {name: _imports(path) & set(LAYER_OF) - {name} for name, path in _modules() if name != "bench"}
    state = {}

    def visit(n, stack):
        state[n] = "active"
        for d in graph.get(n, ()):
            assert state.get(d) != "active", f"import cycle: {' -> '.join(stack + [n, d])}"
            if d not in state:
                visit(d, stack + [n])
        state[n] = "done"

    for n in graph:
        if n not in state:
            visit(n, [])
