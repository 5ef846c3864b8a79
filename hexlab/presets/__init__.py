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


def describe(name: str) -> str:
    """The first sentence of preset ``name``'s description (what ``hexlab presets`` prints)."""
    text = load(name).description.strip()
    first = text.split(". ", 1)[0].rstrip(".")
    return first + "." if first else ""


def load(name: str) -> Scenario:
    """The scenario of preset ``name``; ``KeyError`` lists the known names."""
    if name not in names():
        raise KeyError(f"no preset {name!r}; known presets: {', '.join(names())}")
    return Scenario.model_validate_json(resources.files(__package__).joinpath(f"{name}.json").read_text())
