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
