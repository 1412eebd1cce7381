"""Every public object has a docstring, and numpydoc parameter lists match the signatures."""

import importlib
import inspect
import pkgutil
import re

import pytest

import wingwatch


def _public_objects():
    for info in pkgutil.walk_packages(wingwatch.__path__, "wingwatch."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        names = getattr(module, "__all__", None)
        if names is None:
            names = [n for n, obj in vars(module).items() if not n.startswith("_")
                     and (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == module.__name__]
        for name in names:
            obj = getattr(module, name)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == module.__name__:
                yield f"{module.__name__}.{name}", obj


OBJECTS = sorted(dict(_public_objects()).items())


def _documented_parameters(doc: str) -> list[str]:
    match = re.search(r"Parameters\n\s*-{3,}\n(.*?)(?:\n\s*\n\s*[A-Z][a-z]+\n\s*-{3,}|\Z)", doc, re.S)
    if not match:
        return []
    names = []
    for line in match.group(1).splitlines():
        head = re.match(r"^([A-Za-z_*][\w, *]*?)\s*(?::|$)", line)  # names start at column 0
        if head:
            names += [n.strip().lstrip("*") for n in head.group(1).split(",")]
    return names


@pytest.mark.parametrize("name, obj", OBJECTS, ids=[name for name, _ in OBJECTS])
def test_public_object_is_documented(name, obj):
    doc = inspect.getdoc(obj)
    assert doc and doc.strip(), f"{name} has no docstring"
    assert len(doc.splitlines()[0]) <= 120, f"{name}: summary line too long"


@pytest.mark.parametrize("name, obj", OBJECTS, ids=[name for name, _ in OBJECTS])
def test_documented_parameters_exist(name, obj):
    doc = inspect.getdoc(obj) or ""
    documented = _documented_parameters(doc)
    if not documented:
        return
    try:
        signature = inspect.signature(obj if not inspect.isclass(obj) else obj)
    except (TypeError, ValueError):
        return
    accepted = set(signature.parameters)
    if inspect.isclass(obj):
        accepted |= {f.name for f in getattr(obj, "__dataclass_fields__", {}).values()}
        accepted |= set(getattr(obj, "model_fields", {}))
    stale = [p for p in documented if p not in accepted]
    assert not stale, f"{name} documents parameters {stale} that its signature lacks ({sorted(accepted)})"


def test_parameter_parser_reads_numpydoc_sections():
    from wingwatch.systems import hinf_norm

    assert _documented_parameters(inspect.getdoc(hinf_norm)) == ["A", "B", "C", "D", "rel_tol"]
    assert sum(bool(_documented_parameters(inspect.getdoc(obj) or "")) for _, obj in OBJECTS) > 30


def test_the_supervision_examples_pass_under_python_m_doctest():
    """``python -m doctest`` imports the file as a module of its own beside wingwatch.supervision, whose Supervisor
    is the class a Simulation accepts: the example must subclass that one."""
    import os
    import subprocess
    import sys

    import wingwatch.supervision

    done = subprocess.run([sys.executable, "-m", "doctest", wingwatch.supervision.__file__], capture_output=True,
                          text=True, timeout=600, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert done.returncode == 0, done.stdout[-2000:]
