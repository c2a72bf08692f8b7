"""The package version: the one source (pyproject.toml reads it, every module imports it from here)."""

__version__ = "0.2.0.dev0"
