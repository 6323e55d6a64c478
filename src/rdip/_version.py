"""The package version (one place; the package, its markers and its exports read it)."""

__version__ = "0.1.0"
