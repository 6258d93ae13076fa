"""The package's layers import only downwards, and the science never imports ROS.

Reads every module's imports with :mod:`ast` (nothing is imported), so a lazy import inside a function
counts as much as one at the top. The order is the one the package docstring states.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "dualslip_ros"
# Each layer may import the layers listed before it (and itself); errors is open to all.
LAYERS = ("model", "library", "estimator", "bags", "lab", "node", "tools")
ROS_FREE = ("model", "library", "estimator", "lab")
ROS_MODULES = (
    "rclpy",
    "rosidl_runtime_py",
    "builtin_interfaces",
    "std_msgs",
    "geometry_msgs",
    "nav_msgs",
    "sensor_msgs",
    "diagnostic_msgs",
    "trajectory_msgs",
    "rosgraph_msgs",
    "ament_index_python",
)


def imported_modules(path: Path, root: Path = PACKAGE) -> set[str]:
    """Absolute names of every module ``path`` imports, relative imports resolved against package ``root``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(root.parent).with_suffix("").parts[:-1])
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                names.add(f"{base}.{node.module}" if node.module else base)
            elif node.module:
                names.add(node.module)
    return names


def layer_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "dualslip_ros" and parts[1] in LAYERS else None


def upward_imports(layer: str, root: Path = PACKAGE) -> list[str]:
    """``file imports module`` for every import of ``layer``'s modules from a layer above it."""
    allowed = set(LAYERS[: LAYERS.index(layer) + 1])
    return [
        f"{path.relative_to(root)} imports {module}"
        for path in sorted((root / layer).rglob("*.py"))
        for module in sorted(imported_modules(path, root))
        if (target := layer_of(module)) is not None and target not in allowed
    ]


def ros_imports(layer: str, root: Path = PACKAGE) -> list[str]:
    """``file imports module`` for every ROS module that ``layer``'s modules import."""
    return [
        f"{path.relative_to(root)} imports {module}"
        for path in sorted((root / layer).rglob("*.py"))
        for module in sorted(imported_modules(path, root))
        if module.split(".")[0] in ROS_MODULES
    ]


@pytest.mark.parametrize("layer", LAYERS)
def test_layer_imports_only_downwards(layer: str) -> None:
    bad = upward_imports(layer)
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("layer", ROS_FREE)
def test_science_imports_no_ros(layer: str) -> None:
    bad = ros_imports(layer)
    assert not bad, "\n".join(bad)


def test_every_module_is_in_a_layer() -> None:
    loose = [p.name for p in PACKAGE.glob("*.py") if p.name not in ("__init__.py", "errors.py")]
    assert not loose, f"modules outside the layers: {loose}"


def test_the_checks_catch_violations(tmp_path: Path) -> None:
    """The same checks on a fake package whose model imports upwards (relative, lazy) and imports rclpy."""
    root = tmp_path / "dualslip_ros"
    for layer in LAYERS:
        (root / layer).mkdir(parents=True)
        (root / layer / "__init__.py").write_text("")
    (root / "model" / "probe.py").write_text(
        "from . import sibling\n"
        "def lazy():\n"
        "    import rclpy\n"
        "    from ..node.intent_node import IntentNode\n"
        "    from ..errors import ParameterError\n"
    )
    (root / "tools" / "top.py").write_text("from ..model import probe\nfrom dualslip_ros.node import x\n")
    assert upward_imports("model", root) == ["model/probe.py imports dualslip_ros.node.intent_node"]
    assert ros_imports("model", root) == ["model/probe.py imports rclpy"]
    assert upward_imports("tools", root) == []  # the top layer may import every layer, and errors


MAX_MODULE_LINES = 450  # the layout's limit: a module longer than this holds more than one idea


def test_every_module_is_at_most_450_lines() -> None:
    long = {
        str(path.relative_to(PACKAGE)): n
        for path in sorted(PACKAGE.rglob("*.py"))
        if (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"
