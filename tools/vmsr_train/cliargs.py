"""argparse from a stage's argument dataclass, so each stage declares its settings once."""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing


def parse(cls, argv: list[str] | None = None, description: str | None = None):
    """Flags `--field-name` for every dataclass field, typed and defaulted from the dataclass."""
    p = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        typ = hints[f.name]
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        default = None if required else (f.default if f.default is not dataclasses.MISSING else f.default_factory())
        if typ is bool:
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=default)
        elif typing.get_origin(typ) is typing.Literal:
            p.add_argument(flag, choices=typing.get_args(typ), default=default, required=required)
        else:
            origin = typing.get_origin(typ)
            if origin in (typing.Union, types.UnionType):
                base = next(t for t in typing.get_args(typ) if t is not type(None))
            else:
                base = str if origin is not None else typ
            p.add_argument(flag, type=base, default=default, required=required)
    ns = p.parse_args(argv)
    return cls(**vars(ns))


def check_choices(obj) -> None:
    """Refuse a `Literal[...]` field outside its choices: argparse checks the command line, this
    checks callers from Python (call it from the dataclass's __post_init__)."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value, typ = getattr(obj, f.name), hints[f.name]
        if typing.get_origin(typ) is typing.Literal and value not in typing.get_args(typ):
            raise ValueError(f"{f.name} {value!r}: expected one of {', '.join(typing.get_args(typ))}")
