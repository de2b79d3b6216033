"""Hyper-parameters: one dataclass an agent, its named presets, and the checks they share.

Each agent file declares ``Config`` (a `HyperParameters` dataclass whose
defaults are real values), ``PRESETS`` (name -> Config) and ``DEFAULT_PRESET``.
`resolve` builds an agent's config from a preset and overrides:

- an override the agent has no field for is refused, naming its flag;
- an override that the preset's other values make meaningless (`unused`) is
  refused, naming the flag and why (e.g. ``--update-every`` with Monte-Carlo
  returns, which need the whole episode);
- every value is checked against its field's type, choices and bounds, then the
  config's own `check` refuses incoherent combinations.

`used` gives only the values the agent reads: that is what config.json holds.
"""

import dataclasses
import math


def hp(default, help: str, *, choices=None, bounds: str = "positive"):
    """A hyper-parameter field. bounds: "positive", "non-negative", "unit" ([0, 1]) or "any"."""
    return dataclasses.field(default=default, metadata={"help": help, "choices": choices, "bounds": bounds})


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def parse_bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"expected true or false, got {text!r}")


@dataclasses.dataclass
class HyperParameters:
    def unused(self) -> dict:
        """{field: why it is not read} under this config's other values."""
        return {}

    def check(self):
        """Incoherent combinations: raise ValueError naming the flag."""

    def used(self) -> dict:
        unused = self.unused()
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in unused}


def convert(field: dataclasses.Field, value):
    """`value` (a CLI string or a JSON value) as the field's type; ValueError naming the flag otherwise."""
    kind = field.type
    try:
        if kind is bool:
            if isinstance(value, str):
                return parse_bool(value)
            if not isinstance(value, bool):
                raise ValueError
            return value
        if kind is int:
            if isinstance(value, str):
                return int(value)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError
            return value
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float, str)):
                raise ValueError
            return float(value)
        return str(value)
    except ValueError:
        kinds = {bool: "true or false", int: "an integer", float: "a number"}
        raise ValueError(f"{flag(field.name)} takes {kinds.get(kind, 'a string')}, got {value!r}") from None


def _check_field(field: dataclasses.Field, value):
    choices, bounds = field.metadata["choices"], field.metadata["bounds"]
    if choices is not None:
        if value not in choices:
            raise ValueError(f"{flag(field.name)} must be one of {', '.join(choices)}, got {value!r}")
        return
    if field.type not in (int, float):
        return
    if not math.isfinite(value):
        raise ValueError(f"{flag(field.name)} must be a finite number, got {value!r}")
    if bounds == "positive" and value <= 0:
        raise ValueError(f"{flag(field.name)} must be positive, got {value!r}")
    if bounds == "non-negative" and value < 0:
        raise ValueError(f"{flag(field.name)} must be ≥ 0, got {value!r}")
    if bounds == "unit" and not 0 <= value <= 1:
        raise ValueError(f"{flag(field.name)} must be in [0, 1], got {value!r}")


def resolve(agent_class, preset: str, overrides: dict):
    """The agent's Config: its preset's values with `overrides` applied and checked."""
    name = agent_class.name
    if preset not in agent_class.PRESETS:
        raise ValueError(f"unknown preset {preset!r} for agent {name!r}; valid presets: "
                         f"{', '.join(agent_class.PRESETS)}")
    fields = {f.name: f for f in dataclasses.fields(agent_class.Config)}
    values = {}
    for key, value in overrides.items():
        if key not in fields:
            raise ValueError(f"{name} does not use {flag(key)} (its flags: "
                             f"{', '.join(flag(f) for f in fields)})")
        values[key] = convert(fields[key], value)
    config = dataclasses.replace(agent_class.PRESETS[preset], **values)
    for field in fields.values():
        _check_field(field, getattr(config, field.name))
    unused = config.unused()
    for key in overrides:
        if key in unused:
            raise ValueError(f"{name}:{preset} does not use {flag(key)} {unused[key]}")
    config.check()
    return config


def field_help(agent_class, field: dataclasses.Field) -> str:
    """A flag's help: what it is, then each preset's value."""
    values = ", ".join(f"{preset} {getattr(config, field.name)}" for preset, config in agent_class.PRESETS.items()
                       if field.name not in config.unused())
    return f"{field.metadata['help']} ({values or 'unused by every preset'})"
