"""The package version, in the one place pyproject.toml and every module read it from."""
__version__ = "0.2.0"
