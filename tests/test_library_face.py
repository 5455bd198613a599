"""The library's face: `import floverse_lite` and each layer's `__init__.py` docstring name every module
that is there, so that the listing a reader starts from cannot drift from the tree."""
import ast
import re
from pathlib import Path

import pytest

import floverse_lite

PKG = Path(floverse_lite.__file__).resolve().parent
PACKAGES = sorted(p.parent for p in PKG.rglob("__init__.py") if "__pycache__" not in p.parts)


def _members(package: Path) -> list[str]:
    """The modules (file stems) and sub-packages directly in `package`, but its `__init__` and `__main__`."""
    files = [p.stem for p in package.glob("*.py") if p.stem not in ("__init__", "__main__")]
    subs = [p.parent.name for p in package.glob("*/__init__.py")]
    return sorted(files + subs)


def _named(doc: str, name: str) -> bool:
    """`name` in backticks, or a list item "- name ..." (the command list of `cli`)."""
    return f"`{name}`" in doc or re.search(rf"^- {re.escape(name)}\b", doc, re.M) is not None


@pytest.mark.parametrize("package", PACKAGES, ids=lambda p: str(p.relative_to(PKG.parent)))
def test_each_init_docstring_names_every_module_of_its_layer(package):
    doc = ast.get_docstring(ast.parse((package / "__init__.py").read_text())) or ""
    missing = [m for m in _members(package) if not _named(doc, m)]
    assert not missing, f"{package.relative_to(PKG.parent)}/__init__.py's docstring does not name {missing}: " \
                        "add one line for each"


def test_the_checker_sees_a_missing_module():
    assert _named("- `grid`: frames", "grid") and _named("- demo   the main job", "demo")
    assert not _named("the grid of pixels; `gridframe`", "grid")


def test_every_export_is_named_in_the_package_docstring():
    missing = [name for name in floverse_lite.__all__ if f"`{name}`" not in floverse_lite.__doc__
               and f"`{name}(" not in floverse_lite.__doc__]
    assert not missing, f"floverse_lite/__init__.py exports {missing} without naming them in its docstring"


def test_grid_frame_extent_is_a_property_in_world_metres():
    from floverse_lite.geometry.grid import GridFrame

    frame = GridFrame(0.5, (1.0, 4.0), (6, 4))            # 6 rows x 4 cols of 0.5 m, corner at (1, 4)
    assert frame.extent == (1.0, 3.0, 1.0, 4.0)
