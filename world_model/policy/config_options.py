"""The registered models' config fields as `world-model policy train` options (train_cli.py): each
field made with `base.Flag` (or `Sized(..., flag=True)`) is an option, named from its field (a bool
defaulting to True is `--no-NAME`, one defaulting to False `--NAME`, anything else `--NAME VALUE`),
and every other field is `--set NAME=VALUE` (a JSON value, else the text as a string). An option
given with a `--model` whose config has no such field is an InputError; the values are checked by
the config.
"""

from __future__ import annotations

import argparse
import json
import types
from dataclasses import dataclass
from typing import Any, Literal, Union, get_args, get_origin

from dataengine.api import InputError

from .protocol import REGISTRY

OWN_OPTIONS = {"model": "--model", "preset": "--preset", "camera": "--cameras", "noise": "--noise"}


@dataclass(frozen=True)
class Option:
    flag: str               # --points, --no-change, ...
    field: str              # the config field it sets
    models: tuple[str, ...]  # the registered models whose configs have it
    arguments: dict         # argparse's add_argument keywords


def model_options() -> dict[str, Option]:
    """flag -> Option over every registered model's config, in registry order."""
    options: dict[str, Option] = {}
    for name, config in REGISTRY.items():
        for field, info in config.model_fields.items():
            if not (info.json_schema_extra or {}).get("flag"):
                continue
            flag, arguments = _flag_of(field, info)
            known = options.get(flag)
            models = (known.models if known else ()) + (name,)
            options[flag] = Option(flag, field, models, known.arguments if known else arguments)
    return options


def _flag_of(field: str, info) -> tuple[str, dict]:
    name, value_type = field.replace("_", "-"), _value_type(info.annotation)
    if value_type is bool:
        stored = not info.default
        return (f"--{name}" if stored else f"--no-{name}"), {"action": "store_const", "const": stored}
    arguments: dict[str, Any] = {"type": value_type, "metavar": field.upper()}
    if get_origin(info.annotation) is Literal:
        arguments.update(choices=list(get_args(info.annotation)), metavar=None)
    return f"--{name}", arguments


def _value_type(annotation) -> Any:
    """int, float, str or bool for a field's annotation (None left out of unions); else JSON."""
    if get_origin(annotation) in (Union, types.UnionType):
        annotation = next(a for a in get_args(annotation) if a is not type(None))
    if get_origin(annotation) is Literal:
        return type(get_args(annotation)[0])
    return annotation if annotation in (bool, int, float, str) else json.loads


def add_model_options(p: argparse.ArgumentParser) -> None:
    for option in model_options().values():
        only = "" if set(option.models) == set(REGISTRY) else f" ({', '.join(option.models)})"
        info = REGISTRY[option.models[0]].model_fields[option.field]
        p.add_argument(option.flag, dest=f"policy_{option.field}", default=None,
                       help=f"{info.description or option.field}{only}", **option.arguments)
    p.add_argument("--set", dest="policy_set", action="append", default=[], metavar="FIELD=VALUE",
                   help="any other field of the model's config (docs/policy.md, 'Adding a policy model'), "
                        "e.g. --set widths=[32,64,128]; the value is JSON, else a string; may be repeated")


def model_overrides(args: argparse.Namespace, model: str) -> dict[str, Any]:
    """The config fields that args' model options and `--set`s give `model`; InputError for an
    option of another model or a `--set` of a field that has an option of its own."""
    values, own = {}, dict(OWN_OPTIONS)
    for option in model_options().values():
        value = getattr(args, f"policy_{option.field}", None)
        own.setdefault(option.field, option.flag)
        if value is None:
            continue
        if option.field not in REGISTRY[model].model_fields:    # a field kept unread (image models' points) passes
            raise InputError(f"{option.flag} applies to --model {' or '.join(option.models)} only")
        values[option.field] = value
    for item in args.policy_set:
        field, sep, text = item.partition("=")
        if not sep or not field:
            raise InputError(f"--set {item!r}: expected FIELD=VALUE")
        if field in own:
            raise InputError(f"--set {field}: give it as {own[field]}")
        values[field] = _parse_value(text)
    return values


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        return text
