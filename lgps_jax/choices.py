"""A config field typed ``Literal[...]`` holds one of the values it lists, checked when the config is made."""

from __future__ import annotations

import dataclasses
import functools
import typing


@functools.cache
def _literal_fields(cls) -> tuple[tuple[str, tuple], ...]:
    hints = typing.get_type_hints(cls)  # resolves the string annotations of `from __future__ import annotations`
    return tuple((f.name, typing.get_args(hints[f.name])) for f in dataclasses.fields(cls)
                 if typing.get_origin(hints[f.name]) is typing.Literal)


def field_choices(cls, name: str) -> tuple:
    """The values the ``Literal`` field ``name`` of the dataclass ``cls`` lists, e.g. for argparse's
    ``choices``, so that a command line offers exactly what the config accepts."""
    fields = dict(_literal_fields(cls))
    if name not in fields:
        raise ValueError(f"{cls.__name__}.{name}: not a Literal field; expected one of {tuple(fields)}")
    return fields[name]


def check_choices(config) -> None:
    """Raises ``ValueError`` naming the field, the value and the choices where a ``Literal`` field of the
    dataclass instance ``config`` holds a value its type does not list."""
    for name, allowed in _literal_fields(type(config)):
        value = getattr(config, name)
        if value not in allowed:
            raise ValueError(f"{type(config).__name__}.{name}: got {value!r}; expected one of {allowed}")
