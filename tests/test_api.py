"""The package's explicit, lazy re-exports."""

from __future__ import annotations

import subprocess
import sys

import pytest

import synth


@pytest.mark.parametrize("name", synth.__all__)
def test_every_export_resolves(name):
    assert getattr(synth, name) is not None


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        synth.nope  # noqa: B018


def test_import_is_light():
    code = "import sys, synth; print(','.join(m for m in ('numpy', 'casadi') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == ""


def test_version_is_in_one_place():
    """pyproject.toml reads the version from synth/version.py; synth.__version__ and the CLI
    print the same."""
    import tomllib
    from importlib.metadata import version
    from pathlib import Path

    meta = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert "version" not in meta["project"] and "version" in meta["project"]["dynamic"]
    assert meta["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "synth.version.__version__"}
    assert version("synth") == synth.__version__
    out = subprocess.run([sys.executable, "-m", "synth.cli", "--version"], capture_output=True,
                         text=True)
    assert out.stdout.strip() == f"synth {synth.__version__}"
