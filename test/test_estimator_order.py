"""The estimator's parts import one another only downwards: the shared modules, then segmentation, matching,
actuation, fusion, and the facade's modules last (the order the estimator package's docstring states).

Reads every module's imports with :mod:`ast`, as test_layers.py does for the package's layers.
"""

from __future__ import annotations

import ast
from pathlib import Path

ESTIMATOR = Path(__file__).resolve().parents[1] / "dualslip_ros" / "estimator"
# Each level may import the levels before it and itself. A top-level module or subpackage of the estimator
# that is in no level fails the test: a new one must say where it belongs.
LEVELS: tuple[tuple[str, ...], ...] = (
    (
        "config",
        "com_sources",
        "stiffness_check",
        "results",
        "part_settings",
        "step_fit",
    ),
    ("segmentation",),
    ("matching",),
    ("actuation",),
    ("fusion",),
    ("intent_estimator", "async_mode", "step_worker", "step_process", "feed"),
)


def _level(part: str) -> int | None:
    return next((n for n, names in enumerate(LEVELS) if part in names), None)


def _part(path: Path) -> str:
    rel = path.relative_to(ESTIMATOR)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _imported_parts(path: Path) -> set[str]:
    """The estimator's parts ``path`` imports (absolute imports; the estimator uses no relative ones)."""
    parts: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        for name in names:
            bits = name.split(".")
            if bits[:2] == ["dualslip_ros", "estimator"] and len(bits) > 2:
                parts.add(bits[2])
    return parts


def test_every_estimator_module_is_in_a_level() -> None:
    loose = sorted(
        {_part(p) for p in ESTIMATOR.rglob("*.py") if p.name != "__init__.py" or p.parent != ESTIMATOR}
        - {name for names in LEVELS for name in names}
    )
    assert not loose, f"estimator modules in no level of LEVELS: {loose}"


def test_the_estimators_parts_import_only_downwards() -> None:
    upward = []
    for path in sorted(ESTIMATOR.rglob("*.py")):
        if path.name == "__init__.py" and path.parent == ESTIMATOR:
            continue
        here = _level(_part(path))
        for part in sorted(_imported_parts(path)):
            there = _level(part)
            if here is not None and there is not None and there > here:
                upward.append(f"{path.relative_to(ESTIMATOR)} imports {part}")
    assert not upward, "\n".join(upward)
