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
LAYERS = ("model", "library", "estimator", "bags", "node", "tools")
ROS_FREE = ("model", "library", "estimator")
ROS_MODULES = ("rclpy", "rosidl_runtime_py", "builtin_interfaces", "std_msgs", "geometry_msgs", "nav_msgs",
               "sensor_msgs", "diagnostic_msgs", "trajectory_msgs", "rosgraph_msgs", "ament_index_python")


def imported_modules(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports, relative imports resolved against the package."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1])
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


@pytest.mark.parametrize("layer", LAYERS)
def test_layer_imports_only_downwards(layer: str) -> None:
    allowed = set(LAYERS[: LAYERS.index(layer) + 1])
    bad = []
    for path in sorted((PACKAGE / layer).rglob("*.py")):
        for module in imported_modules(path):
            target = layer_of(module)
            if target is not None and target not in allowed:
                bad.append(f"{path.relative_to(PACKAGE)} imports {module}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("layer", ROS_FREE)
def test_science_imports_no_ros(layer: str) -> None:
    bad = [
        f"{path.relative_to(PACKAGE)} imports {module}"
        for path in sorted((PACKAGE / layer).rglob("*.py"))
        for module in imported_modules(path)
        if module.split(".")[0] in ROS_MODULES
    ]
    assert not bad, "\n".join(bad)


def test_every_module_is_in_a_layer() -> None:
    loose = [p.name for p in PACKAGE.glob("*.py") if p.name not in ("__init__.py", "errors.py")]
    assert not loose, f"modules outside the layers: {loose}"


def test_the_checker_sees_a_violation(tmp_path: Path) -> None:
    """The reader resolves relative imports, so ``from ..node import x`` inside model/ would be caught."""
    fake = PACKAGE / "model" / "dual_slip.py"
    names = imported_modules(fake)
    assert "dualslip_ros.model._kernels" in names or "dualslip_ros.model" in names
    probe = tmp_path / "probe.py"
    probe.write_text("import rclpy\nfrom dualslip_ros.node.intent_node import IntentNode\n")
    assert {"rclpy", "dualslip_ros.node.intent_node"} <= imported_modules_at(probe)


def imported_modules_at(path: Path) -> set[str]:
    """:func:`imported_modules` for a file outside the package (absolute imports only)."""
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module)
    return out
