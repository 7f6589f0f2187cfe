"""Starter scenario files for ``vsform new`` (package data: ``config/starter/starter.yaml`` and ``.toml``)."""

from __future__ import annotations

from importlib.resources import files


def starter_text(suffix: str) -> str:
    """The commented starter scenario, as text: ``suffix`` is ``".yaml"`` or ``".toml"``."""
    name = "starter.toml" if suffix.lower() == ".toml" else "starter.yaml"
    return files("vsform.config").joinpath("starter", name).read_text(encoding="utf-8")


STARTER_YAML = starter_text(".yaml")
"""The starter scenario in YAML (what ``vsform new FILE.yaml`` writes)."""
STARTER_TOML = starter_text(".toml")
"""The starter scenario in TOML (what ``vsform new FILE.toml`` writes)."""
