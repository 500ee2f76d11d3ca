"""Every public function and class documents each of its parameters, and every function that
returns something documents its Returns (the python-control habit, parsed with numpydoc)."""

from __future__ import annotations

import enum
import importlib
import inspect
import pkgutil
import warnings

import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc

import synth

SKIP_MODULES = ("synth.cli.__main__",)


def _modules():
    for info in pkgutil.walk_packages(synth.__path__, "synth."):
        if info.name not in SKIP_MODULES:
            yield info.name


def _public_callables(module):
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name, None)
        if inspect.isfunction(obj) and obj.__module__ == module.__name__:
            yield name, obj
        elif inspect.isclass(obj) and obj.__module__ == module.__name__:
            if issubclass(obj, BaseException | enum.Enum):
                continue
            yield name, obj
            for meth_name, meth in vars(obj).items():
                if meth_name.startswith("_"):
                    continue
                if inspect.isfunction(meth):
                    yield f"{name}.{meth_name}", meth
                elif isinstance(meth, staticmethod | classmethod):
                    yield f"{name}.{meth_name}", meth.__func__


def _params(obj) -> list[str]:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    return [p.name for p in sig.parameters.values()
            if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def _documented(doc) -> list[str]:
    names = []
    for p in doc["Parameters"]:
        names += [n.strip().lstrip("*") for n in p.name.split(",")]
    return names


def _returns_something(func) -> bool:
    ann = inspect.signature(func).return_annotation
    return ann not in (inspect.Signature.empty, None, "None")


@pytest.mark.parametrize("module_name", sorted(_modules()))
def test_parameters_and_returns_are_documented(module_name):
    module = importlib.import_module(module_name)
    missing = []
    for name, obj in _public_callables(module):
        params = _params(obj)
        if not inspect.getdoc(obj):
            missing.append(f"{name}: no docstring")
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpydoc warns on unknown sections
            doc = ClassDoc(obj) if inspect.isclass(obj) else FunctionDoc(obj)
        documented = _documented(doc)
        missing += [f"{name}({p})" for p in params if p not in documented]
        if inspect.isfunction(obj) and _returns_something(obj) and not (
                doc["Returns"] or doc["Yields"]):
            missing.append(f"{name}: no Returns section")
    assert not missing, f"undocumented in {module_name}: {missing}"
