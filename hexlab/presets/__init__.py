"""Named scenarios shipped with hexlab (``hexlab presets``): the book's case studies and lab demos."""

from __future__ import annotations

from importlib import resources

from hexlab.scenario import Scenario

DEFAULT = "tripod-flat"
"""The preset the live lab opens with."""


def names() -> list[str]:
    """Preset names, sorted."""
    return sorted(p.name.removesuffix(".json") for p in resources.files(__package__).iterdir()
                  if p.name.endswith(".json"))


def load(name: str) -> Scenario:
    """The scenario of preset ``name``; ``KeyError`` lists the known names."""
    if name not in names():
        raise KeyError(f"no preset {name!r}; known presets: {', '.join(names())}")
    return Scenario.model_validate_json(resources.files(__package__).joinpath(f"{name}.json").read_text())
