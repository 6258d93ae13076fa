"""Every error the package raises on purpose is a DualSlipError subclass from ``dualslip_ros/errors.py``.

Reads the source with :mod:`ast` (nothing is imported): a ``raise`` of a built-in exception class anywhere
in the package but errors.py is listed. Exceptions that are not errors (``KeyboardInterrupt``,
``SystemExit``: control flow) and re-raises (``raise``, ``raise exc``) are not. ``ParameterError`` is also
a ``ValueError``, so the callers that catch ``ValueError`` for bad arguments keep working.
"""

from __future__ import annotations

import ast
import builtins
from pathlib import Path

from dualslip_ros import errors

PACKAGE = Path(__file__).resolve().parents[1] / "dualslip_ros"
BUILTIN_ERRORS = {
    name for name, value in vars(builtins).items() if isinstance(value, type) and issubclass(value, Exception)
}


def builtin_raises(source: str, filename: str = "<source>") -> list[str]:
    """``line: name`` of every ``raise Name(...)`` / ``raise Name`` whose name is a built-in exception."""
    found = []
    for node in ast.walk(ast.parse(source, filename=filename)):
        if not isinstance(node, ast.Raise) or node.exc is None:
            continue
        target = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
        if isinstance(target, ast.Name) and target.id in BUILTIN_ERRORS:
            found.append(f"{node.lineno}: {target.id}")
    return found


def test_the_scanner_finds_builtin_raises_and_ignores_reraises() -> None:
    source = (
        "def f(x):\n"
        "    if x: raise ValueError('bad')\n"
        "    try:\n        pass\n    except OSError as exc:\n        raise exc\n"
        "    raise KeyError\n"
        "def g():\n    raise KeyboardInterrupt\n"
        "def h():\n    raise ParameterError('ours')\n"
    )
    assert sorted(builtin_raises(source)) == ["2: ValueError", "7: KeyError"]


def test_every_error_class_is_a_dualslip_error() -> None:
    classes = [v for v in vars(errors).values() if isinstance(v, type) and v.__module__ == errors.__name__]
    assert len(classes) >= 9 and all(issubclass(c, errors.DualSlipError) for c in classes), classes
    assert issubclass(errors.ParameterError, ValueError) and issubclass(errors.CdrError, ValueError)


def test_no_builtin_exception_is_raised_on_purpose() -> None:
    found = [
        f"{path.relative_to(PACKAGE)}:{hit}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if path.name != "errors.py" or path.parent != PACKAGE
        for hit in builtin_raises(path.read_text(), str(path))
    ]
    assert not found, "raise a DualSlipError subclass from dualslip_ros.errors instead:\n" + "\n".join(found)


def test_every_error_says_what_to_do_next() -> None:
    """Each class a user can meet has advice of its own: not its base class's."""
    classes = [v for v in vars(errors).values() if isinstance(v, type) and issubclass(v, Exception)]
    internal = {errors.BagRecordDamage}  # never reaches a user: the readers turn it into BagDamaged
    assert errors.DualSlipError.advice
    for cls in classes:
        if cls is errors.DualSlipError or cls in internal:
            continue
        assert "advice" in vars(cls) and cls.advice, f"{cls.__name__} has no advice of its own"
        assert all(cls.advice != base.advice for base in cls.__mro__[1:] if hasattr(base, "advice")), cls


def test_user_message_is_one_line_with_the_advice() -> None:
    line = errors.user_message("replay", errors.BagError("x.mcap:\nnot an MCAP file"))
    assert line == f"replay: x.mcap: not an MCAP file; {errors.BagError.advice}"
    assert errors.user_message("report", FileNotFoundError("no such file: a.npz")).endswith(errors.OS_ADVICE)
    assert errors.user_message("node", errors.ParameterError("bad"), "do this") == "node: bad; do this"
    assert errors.user_message("node", RuntimeError("odd")) == "node: odd"
