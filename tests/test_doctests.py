"""The examples in the docstrings of :mod:`visloc.core` and :mod:`visloc.estimate` run, as
written (``doctest``, with NORMALIZE_WHITESPACE and ELLIPSIS), and every public name of the
two packages (their ``__all__``) has a numpydoc ``Examples`` section with one."""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
import re

import pytest

import visloc.core
import visloc.estimate

PACKAGES = (visloc.core, visloc.estimate)
FLAGS = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS


def _modules() -> list[str]:
    names = []
    for package in PACKAGES:
        names.append(package.__name__)
        names += [m.name for m in pkgutil.walk_packages(package.__path__,
                                                        package.__name__ + ".")]
    return sorted(names)


def _examples(module) -> list[doctest.DocTest]:
    finder = doctest.DocTestFinder(exclude_empty=True)
    return [t for t in finder.find(module) if t.examples]


def run_examples(module) -> doctest.TestResults:
    """Run the docstring examples of ``module``; the failures are reported on stdout."""
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    for test in _examples(module):
        runner.run(test)
    return runner.summarize(verbose=False)


@pytest.mark.parametrize("name", _modules())
def test_docstring_examples_run(name, capsys):
    module = importlib.import_module(name)
    result = run_examples(module)
    assert result.failed == 0, capsys.readouterr().out


def _public(package):
    for name in package.__all__:
        obj = getattr(package, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            yield name, obj


@pytest.mark.parametrize("qualified", [f"{p.__name__}.{n}" for p in PACKAGES
                                       for n, _ in _public(p)])
def test_every_public_name_has_a_runnable_example(qualified):
    package, name = qualified.rsplit(".", 1)
    obj = getattr(importlib.import_module(package), name)
    doc = inspect.getdoc(obj) or ""
    assert "Examples\n--------" in doc, f"{qualified}: no numpydoc Examples section"
    assert ">>> " in doc.split("Examples\n--------", 1)[1], f"{qualified}: no example"


def test_a_wrong_example_fails(capsys):
    """The runner reports a wrong output (so a broken example fails the suite)."""
    import types

    module = types.ModuleType("visloc_doctest_probe")
    exec('def f():\n    """>>> 1 + 1\n    3\n    """\n', module.__dict__)
    module.f.__module__ = module.__name__
    assert run_examples(module) == (1, 1)
    assert re.search(r"Expected:\s+3\s+Got:\s+2\s", capsys.readouterr().out)
