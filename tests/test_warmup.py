"""Kernels compiled when first used: lazy imports, kernel groups, progress lines, the cache."""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import visloc

SRC = Path(visloc.__file__).resolve().parent.parent

HEAVY = ("numpy", "numba", "llvmlite")


def _python(code: str, env: dict | None = None, cwd=None) -> subprocess.CompletedProcess:
    environ = dict(os.environ, PYTHONPATH=str(SRC), **(env or {}))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=environ, cwd=cwd, timeout=900)


# ----------------------------------------------------------------------------- lazy imports

@pytest.mark.parametrize("args", [["--version"], ["--help"], ["run", "--help"]])
def test_version_and_help_import_no_numerical_library(args):
    """``visloc --version`` / ``--help`` (and a command's ``--help``) load neither NumPy nor
    Numba nor any kernel module: they answer at once, even before the first compilation."""
    r = _python("import sys\n"
                "from visloc.cli.main import main\n"
                "try:\n"
                f"    main({args!r})\n"
                "except SystemExit:\n"
                "    pass\n"
                "mods = sorted(m for m in sys.modules if m.split('.')[0] in "
                f"{HEAVY!r} or m.startswith('visloc.core') or m.startswith('visloc.sim'))\n"
                "print('MODULES', mods, file=sys.stderr)")
    assert r.returncode == 0, r.stderr
    assert "MODULES []" in r.stderr, r.stderr
    if args == ["--version"]:
        assert r.stdout == f"visloc {visloc.__version__}\n"
    else:
        assert r.stdout.startswith("usage: visloc")


def test_python_m_visloc_version_imports_no_numerical_library():
    """The same through ``python -m visloc`` (the console script's entry point), read from
    ``-X importtime``: no module of NumPy or Numba is imported."""
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "visloc", "--version"],
                       capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(SRC)),
                       timeout=120)
    assert r.returncode == 0 and r.stdout == f"visloc {visloc.__version__}\n"
    imported = [line.rsplit("|", 1)[-1].strip() for line in r.stderr.splitlines()
                if line.startswith("import time:")]
    assert "visloc.cli.main" in imported
    assert not [m for m in imported if m.split(".")[0] in HEAVY], imported


def test_package_names_load_on_first_use():
    """Every public name of every package still resolves (``visloc.Team``,
    ``from visloc.core import Occlusion``), submodules still import by ``from``, and an
    unknown name is an AttributeError."""
    import importlib

    for package in ("visloc", "visloc.core", "visloc.estimate", "visloc.sim", "visloc.maps",
                    "visloc.logs", "visloc.plot"):
        mod = importlib.import_module(package)
        for name in mod.__all__:
            assert getattr(mod, name) is not None, (package, name)
        assert set(mod.__all__) <= set(dir(mod))
        with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
            mod.no_such_name  # noqa: B018
    from visloc.core import Occlusion, compiled
    from visloc.core.compiled import kernels
    from visloc.core.separators import Occlusion as defined

    assert Occlusion is defined and compiled.__name__ == "visloc.core.compiled"
    assert kernels.__name__ == "visloc.core.compiled.kernels"
    assert visloc.Team is importlib.import_module("visloc.estimate.team").Team


# ----------------------------------------------------------------------------- kernel groups

def test_groups_for_each_estimator(monkeypatch):
    import visloc.core.compiled.threads as threads
    from visloc.cli.checks import kernel_groups
    from visloc.core.warmup import GROUPS, groups_for
    from visloc.estimate.config import Estimator

    assert groups_for() == ["model", "sweeps", "priors"]
    assert groups_for("paper", priors=False) == ["model", "paper"]
    assert groups_for("fixpoint", 1, False) == ["model", "sweeps", "relaxed"]
    assert kernel_groups(Estimator(), 8) == ["model", "sweeps", "priors"]
    assert kernel_groups(Estimator.paper(), 8) == ["model", "paper"]
    assert kernel_groups(Estimator(outliers=2), 8) == ["model", "sweeps", "priors",
                                                       "relaxed"]
    # the threaded loop only for batches threads would run (1000 robots: 499,500 pairs)
    monkeypatch.setattr(threads, "use_threads", lambda work, minimum: work >= minimum)
    assert "threads" not in kernel_groups(Estimator(), 8)
    assert kernel_groups(Estimator(), 1000)[-1] == "threads"
    monkeypatch.setattr(threads, "use_threads", lambda work, minimum: False)
    assert "threads" not in kernel_groups(Estimator(), 1000)
    assert set(GROUPS) == {"model", "sweeps", "priors", "paper", "relaxed", "threads"}


_SIGNATURES = """
import json, sys
import numpy as np
from visloc.core.warmup import GROUPS
from visloc.estimate.config import Estimator
from visloc.maps import builtin_environment
import importlib

env = builtin_environment("E1")
boxes = np.array([[[1.0, 1.5], [1.0, 1.5]], [[3.0, 3.5], [1.0, 1.5]], [[1.0, 1.5], [3.0, 3.5]]])
Estimator(**json.loads(sys.argv[1])).team(env, boxes)
used = {name: any(getattr(importlib.import_module(m), k).signatures for m, k in g.kernels)
        for name, g in GROUPS.items()}
print(json.dumps(used))
"""


@pytest.mark.parametrize("settings, groups", [
    ({}, {"model", "sweeps", "priors"}),
    ({"mode": "paper", "priors": "none"}, {"model", "paper"}),
    ({"outliers": 1, "priors": "none"}, {"model", "sweeps", "relaxed"}),
])
def test_a_team_compiles_only_the_groups_it_uses(settings, groups):
    """In a fresh process, building a team compiles (or loads) exactly its estimator's
    kernel groups: the default estimator never the paper's pass, the relaxed sweeps or the
    threaded loop (read from the dispatchers' signatures)."""
    r = subprocess.run([sys.executable, "-c", _SIGNATURES, json.dumps(settings)],
                       capture_output=True, text=True, timeout=900,
                       env=dict(os.environ, PYTHONPATH=str(SRC)))
    assert r.returncode == 0, r.stderr
    used = json.loads(r.stdout)
    assert {g for g, u in used.items() if u} == groups, used


def test_warm_up_compiles_a_group_once_and_rejects_unknown_names():
    from visloc.core import warmup

    warmup.warm_up(["model"])
    assert warmup.group_cached("model") is True
    calls = []
    assert warmup.warm_up(["model"], lambda *a: calls.append(a)) < 0.5 and calls == []
    with pytest.raises(ValueError, match="kernel group: expected one of .*'nope'"):
        warmup.warm_up(["nope"])


def test_the_kernels_checked_for_a_cache_are_compiled_ones():
    """Every kernel of every group is a Numba dispatcher (a Python wrapper has no cache
    to look up, and would make the check always pass), compiled by its group."""
    import importlib

    from visloc.core.warmup import GROUPS, kernels_cached, warm_up

    for name, group in GROUPS.items():
        if name == "threads":
            continue  # (compiling the threaded loop costs a minute; checked by its type)
        warm_up([name])
        for module, attr in group.kernels:
            disp = getattr(importlib.import_module(module), attr)
            assert hasattr(disp, "py_func") and disp.signatures, (module, attr)
    disp = importlib.import_module("visloc.core.compiled.kernels")._pairs_parallel
    assert hasattr(disp, "py_func")
    assert kernels_cached([g for g in GROUPS if g != "threads"]) is True


# ----------------------------------------------------------------------------- progress

class _Tty(io.StringIO):
    def isatty(self):
        return True


@pytest.fixture
def fake_groups(monkeypatch):
    """Two kernel groups that compile nothing, and a cache state to choose."""
    from visloc.core import warmup

    compiled = []
    groups = {name: warmup.KernelGroup(name, f"group {name}", (),
                                       lambda name=name: compiled.append(name))
              for name in ("a", "b")}
    monkeypatch.setattr(warmup, "GROUPS", groups)
    monkeypatch.setattr(warmup, "_warm", set())
    state = {"cached": False}
    monkeypatch.setattr(warmup, "group_cached", lambda name: state["cached"])
    return compiled, state, monkeypatch


def test_a_progress_line_per_group_on_a_terminal(fake_groups):
    from visloc.cli.checks import COMPILE_NOTICE, REHEARSAL, warm_up_kernels

    compiled, _, _ = fake_groups
    tty = _Tty()
    warm_up_kernels("visloc run", groups=["a", "b"], rehearse=lambda: None, stream=tty)
    assert compiled == ["a", "b"]
    assert tty.getvalue() == (f"visloc run: {COMPILE_NOTICE}\n"
                              "visloc run: compiling 1/3 group a ... 0 s\n"
                              "visloc run: compiling 2/3 group b ... 0 s\n"
                              f"visloc run: compiling 3/3 {REHEARSAL} ... 0 s\n")


def test_one_line_without_a_terminal(fake_groups):
    from visloc.cli.checks import COMPILE_NOTICE, warm_up_kernels

    compiled, _, _ = fake_groups
    pipe = io.StringIO()
    warm_up_kernels("visloc run", groups=["a", "b"], rehearse=lambda: None, stream=pipe)
    assert compiled == ["a", "b"]
    assert pipe.getvalue() == f"visloc run: {COMPILE_NOTICE} ... done in 0 s\n"


def test_quiet_when_the_kernels_load_from_the_cache(fake_groups):
    from visloc.cli.checks import warm_up_kernels

    compiled, state, _ = fake_groups
    state["cached"] = True
    for stream in (_Tty(), io.StringIO()):
        compiled.clear()
        from visloc.core import warmup

        warmup._warm.clear()
        warm_up_kernels("visloc run", groups=["a", "b"], rehearse=lambda: None, stream=stream)
        assert compiled == ["a", "b"] and stream.getvalue() == ""


def test_a_slow_group_of_unknown_cache_state_is_reported_after_it(fake_groups):
    import visloc.cli.checks as checks

    compiled, state, monkeypatch = fake_groups
    state["cached"] = None  # (Numba's cache index unreadable)
    monkeypatch.setattr(checks, "NOTICE_AFTER", 0.0)
    pipe, tty = io.StringIO(), _Tty()
    checks.warm_up_kernels("visloc run", groups=["a"], stream=pipe)
    assert pipe.getvalue() == f"visloc run: {checks.COMPILE_NOTICE} ... done in 0 s\n"
    from visloc.core import warmup

    warmup._warm.clear()
    checks.warm_up_kernels("visloc run", groups=["a"], stream=tty)
    assert tty.getvalue() == (f"visloc run: {checks.COMPILE_NOTICE}\n"
                              "visloc run: compiling 1/1 group a ... 0 s\n")


def test_an_interrupted_compilation_ends_its_line(fake_groups):
    from visloc.cli.checks import COMPILE_NOTICE, warm_up_kernels

    _, _, _ = fake_groups

    def interrupted():
        raise KeyboardInterrupt

    for stream, last in ((_Tty(), "compiling 3/3 "), (io.StringIO(), COMPILE_NOTICE)):
        from visloc.core import warmup

        warmup._warm.clear()
        with pytest.raises(KeyboardInterrupt):
            warm_up_kernels("visloc run", groups=["a", "b"], rehearse=interrupted,
                            stream=stream)
        text = stream.getvalue()
        assert text.endswith(" ...\n") and last in text.splitlines()[-1], text


# ----------------------------------------------------------------------------- the disk cache

def test_no_writable_cache_directory_compiles_without_the_cache(tmp_path):
    """A read-only install without a writable home (no ``__pycache__`` can be made beside the
    sources, nor a user cache, and no ``NUMBA_CACHE_DIR``): Numba refuses cached functions
    (``RuntimeError: cannot cache function``, issue 26); visloc warns once and compiles
    without the disk cache."""
    from visloc.core.compiled.rounding import KERNEL_FOLDERS

    copy = tmp_path / "site" / "visloc"
    shutil.copytree(SRC / "visloc", copy, ignore=shutil.ignore_patterns("__pycache__"))
    for folder in KERNEL_FOLDERS:
        (copy / folder / "__pycache__").write_text("")  # a file: no cache folder possible
    home = tmp_path / "home"
    home.write_text("")  # a file: no ~/.cache either
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(copy.parent), HOME=str(home), XDG_CACHE_HOME=str(home / "c"))
    r = subprocess.run([sys.executable, "-c",
                        "from visloc.core.compiled import rounding\n"
                        "print(rounding.JIT['cache'], rounding.next_up(1.0) > 1.0)"],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "False True\n"
    warnings = [line for line in r.stderr.splitlines() if "CacheWarning" in line]
    assert len(warnings) == 1 and "set NUMBA_CACHE_DIR to a writable directory" in warnings[0]


# ----------------------------------------------------------------------------- literal flags

def _literal(node) -> bool:
    """A Python literal Numba would type as its own type (``True``, ``-1``, ``(-1, -1)``)."""
    import ast

    if isinstance(node, ast.UnaryOp) and isinstance(node.operand, ast.Constant):
        node = node.operand
    if isinstance(node, ast.Constant):
        return isinstance(node.value, (bool, int))
    if isinstance(node, ast.Tuple):
        return any(_literal(e) for e in node.elts)
    return False


def _literal_calls(module, source: str | None = None) -> list[str]:
    """Calls from a compiled function of ``module`` to another compiled function with a
    literal bool or int argument (each distinct literal makes Numba compile the callee, and
    its callees, once more)."""
    import ast
    import inspect

    from numba.core.registry import CPUDispatcher

    tree = ast.parse(inspect.getsource(module) if source is None else source)
    found = []
    for fn in tree.body:
        if not (isinstance(fn, ast.FunctionDef)
                and isinstance(getattr(module, fn.name, None), CPUDispatcher)):
            continue
        for node in ast.walk(fn):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and isinstance(getattr(module, node.func.id, None), CPUDispatcher)
                    and any(_literal(a) for a in node.args)):
                found.append(f"{module.__name__}:{node.lineno} {fn.name} calls "
                             f"{node.func.id} with {ast.unparse(node)}")
    return found


def test_compiled_functions_pass_no_literal_flags():
    """A compiled function passes flags and small ints to another one as typed values
    (``visloc.core.compiled.rounding.TRUE``), not literals: ``f(x, True)`` and
    ``f(x, False)`` are two compilations of ``f`` and of everything ``f`` passes the flag
    on to (a fresh install's first run compiled the visibility model's kernels up to five
    times each)."""
    import importlib
    import pkgutil

    from visloc.core.compiled.rounding import KERNEL_FOLDERS

    found = []
    for folder in KERNEL_FOLDERS:
        package = importlib.import_module("visloc." + folder.replace("/", "."))
        for info in pkgutil.iter_modules(package.__path__):
            found += _literal_calls(importlib.import_module(f"{package.__name__}.{info.name}"))
    assert found == []


def test_the_literal_check_sees_a_literal_flag():
    """The check above finds a literal flag where there is one, and only there."""
    import types

    from numba import njit

    source = ("def f(x, flag):\n    return x + 1 if flag else x\n\n"
              "def g(x):\n    return f(x, True) + f(x, (-1, 2)[0] > 0)\n")
    module = types.ModuleType("visloc_probe")
    exec(compile(source, "<probe>", "exec"), module.__dict__)
    module.f, module.g = njit(module.f), njit(module.g)
    assert _literal_calls(module, source) == ["visloc_probe:5 g calls f with f(x, True)"]
