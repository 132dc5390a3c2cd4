"""The `>>>` examples in the docstrings of the pure-maths modules run as tests (part of `make test`).

Each module is listed explicitly with the least number of examples it must hold, so a module whose
docstrings lost their examples (or a finder that collects nothing) fails instead of passing silently.
"""

from __future__ import annotations

import doctest
import importlib
import types

import pytest

# module → minimum number of examples (doctest "attempted" count) it must run
MODULES = {
    "lift_nb.refine.se3": 15,        # hat, so3_exp, se3_exp, se3_log (exp/log round trip, a known rotation)
    "lift_nb.gaussians.sh": 12,      # number of bases, DC ↔ RGB, the basis
    "lift_nb.gaussians.quaternion": 10,  # quaternion ↔ matrix of a known rotation, Hamilton product
    "lift_nb.geometry": 5,           # invert_rigid, rotation_angle_deg
    "lift_nb.metrics": 20,           # ADD of identical poses is 0, AUC of zero errors is 1
    "lift_nb.refine.pose": 3,        # the Adam step bound and the early-stop bound of the refinement
}


def run_doctests(module: types.ModuleType) -> tuple[doctest.TestResults, str]:
    """Run every docstring example of `module` (no optionflags); returns the results and the report."""
    report: list[str] = []
    runner = doctest.DocTestRunner(verbose=False)
    for test in doctest.DocTestFinder().find(module, module.__name__):
        runner.run(test, out=report.append)
    return runner.summarize(verbose=False), "".join(report)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_docstring_examples_pass(name):
    results, report = run_doctests(importlib.import_module(name))
    assert results.failed == 0, f"{results.failed} doctest(s) failed in {name}:\n{report}"
    assert results.attempted >= MODULES[name], (
        f"{name} ran only {results.attempted} docstring examples, expected at least {MODULES[name]}")


def test_a_wrong_expected_output_fails():
    """The runner above does report a mismatch (guards against a check that cannot fail)."""
    module = types.ModuleType("fake_maths")
    exec('def two():\n    """\n    >>> two()\n    3\n    """\n    return 2\n', module.__dict__)
    results, report = run_doctests(module)
    assert results == (1, 1) and "Expected:\n    3\nGot:\n    2" in report
