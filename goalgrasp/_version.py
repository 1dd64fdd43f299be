"""The package version, in one place: ``pyproject.toml`` reads it (``[tool.setuptools.dynamic]``),
``goalgrasp.__version__`` re-exports it and the exporters write it into their files."""

__all__ = ["__version__"]

__version__ = "0.1.0"
