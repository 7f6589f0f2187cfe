"""The version of vsform, in one place (the package, the CLI and resolved scenario files print it)."""

__version__ = "0.1.0"
