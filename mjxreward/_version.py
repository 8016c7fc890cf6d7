"""The package's version, in a module of its own so that any layer can read it without
importing the package (pyproject.toml holds the same string; tests/test_layout.py checks)."""

__version__ = "0.3.0"
