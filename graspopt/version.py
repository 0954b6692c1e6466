"""The version of graspopt, written in this one place (read by pyproject.toml, the CLI and result files)."""

__version__ = "0.1.0"
