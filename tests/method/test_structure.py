"""The tracker stays readable: `LiftTracker.step` reads as its phases (at most 40 lines) and no function of
lift_nb/method is over 60 lines (docstring included)."""

import ast
from pathlib import Path

METHOD = Path(__file__).resolve().parents[2] / "lift_nb" / "method"


def _functions():
    for f in sorted(METHOD.glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield f.name, node.name, node.end_lineno - node.lineno + 1


def test_step_is_short_and_no_function_is_long():
    sizes = list(_functions())
    step = [n for f, name, n in sizes if f == "tracker.py" and name == "step"]
    assert step and step[0] <= 40, step
    long = [(f, name, n) for f, name, n in sizes if n > 60]
    assert not long, long
