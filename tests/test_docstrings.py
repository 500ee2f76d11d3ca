"""Every public function and class documents each of its parameters (the python-control habit)."""

from __future__ import annotations

import enum
import importlib
import inspect
import pkgutil
import re

import pytest

import synth

SKIP_MODULES = ("synth.cli.__main__",)


def _modules():
    for info in pkgutil.walk_packages(synth.__path__, "synth."):
        if info.name not in SKIP_MODULES:
            yield info.name


def _documented(obj) -> list[str]:
    doc = inspect.getdoc(obj) or ""
    match = re.search(r"Parameters\n-{3,}\n(.*?)(\n\n[A-Z][a-z]+\n-{3,}|\Z)", doc, re.S)
    if not match:
        return []
    names = []
    for line in match.group(1).splitlines():
        if line and not line.startswith(" "):
            names += [n.strip().lstrip("*") for n in line.split(":")[0].split(",")]
    return names


def _public_callables(module):
    names = getattr(module, "__all__", None)
    if names is None:
        return
    for name in names:
        obj = getattr(module, name, None)
        if inspect.isfunction(obj) and obj.__module__ == module.__name__:
            yield name, obj, obj
        elif inspect.isclass(obj) and obj.__module__ == module.__name__:
            yield name, obj, obj
            for meth_name, meth in vars(obj).items():
                if inspect.isfunction(meth) and not meth_name.startswith("_"):
                    yield f"{name}.{meth_name}", meth, meth
                elif isinstance(meth, staticmethod | classmethod):
                    yield f"{name}.{meth_name}", meth.__func__, meth.__func__


@pytest.mark.parametrize("module_name", sorted(_modules()))
def test_parameters_are_documented(module_name):
    module = importlib.import_module(module_name)
    missing = []
    for name, obj, target in _public_callables(module):
        if inspect.isclass(obj):
            if issubclass(obj, BaseException | enum.Enum):
                continue
            try:
                sig = inspect.signature(obj)
            except (TypeError, ValueError):
                continue
        else:
            sig = inspect.signature(target)
        params = [
            p for p in sig.parameters.values()
            if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]
        if not params:
            continue
        if not inspect.getdoc(obj):
            missing.append(f"{name}: no docstring")
            continue
        documented = _documented(obj)
        for p in params:
            if p.name not in documented:
                missing.append(f"{name}({p.name})")
    assert not missing, f"undocumented parameters in {module_name}: {missing}"
