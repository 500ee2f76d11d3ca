"""The version of synth, written once (read by pyproject.toml and ``synth --version``)."""

__version__ = "0.1.0"
