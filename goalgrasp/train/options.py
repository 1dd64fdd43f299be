"""Command-line options made from config dataclasses.

A :class:`ConfigOption` names a field of a (nested) config dataclass by its dotted path
(``"train.epochs"``, ``"model.width"``, ``"device"``); :func:`add_config_options` gives it an
argparse option whose flag, type, default and help come from the dataclass:

* flag: ``--`` and the field's name with dashes (``batch_size`` -> ``--batch-size``); a bool
  field is a switch that flips its default (``--no-goal-body`` for a field defaulting to True,
  ``--name`` for one defaulting to False); an option may keep an older flag instead;
* type: the field's annotation (``int``, ``float``, ``str``, ``Path``, ``Literal[...]``
  choices; ``X | None`` takes ``none`` for None);
* default: the field's value in the default-constructed config;
* help: the field's attribute docstring (the string literal after it, or a ``#:`` comment).

:func:`config_from_args` builds the config back from the parsed arguments; fields without an
option keep their defaults.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import textwrap
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["ConfigOption", "add_config_options", "config_from_args", "field_docs",
           "section_options"]


@dataclass(frozen=True)
class ConfigOption:
    """One command-line option setting one field (or several) of a config dataclass.

    Attributes:
        path: the field, dotted through nested dataclass fields (``"model.width"``).
        flag: the option string; default ``--`` + the field's name with dashes (a bool field:
            ``--no-NAME`` when it defaults to True, ``--NAME`` otherwise). argparse's ``dest``
            follows from it (``--max-steps`` -> ``args.max_steps``).
        also: further fields set to the same value (``--blocks``: both block counts).
        help: help text; default the field's docstring.
        choices: allowed values; default a ``Literal`` annotation's, else any.
    """

    path: str
    flag: str | None = None
    also: tuple[str, ...] = ()
    help: str | None = None
    choices: tuple[Any, ...] | None = None


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """Field name -> its attribute docstring (or ``#:`` comment), for a dataclass and its
    bases; whitespace folded, empty where a field has none."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        lines = source.splitlines()
        body = ast.parse(source).body[0].body
        for k, node in enumerate(body):
            if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
                continue
            text = ""
            after = body[k + 1] if k + 1 < len(body) else None
            if (isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                    and isinstance(after.value.value, str)):
                text = after.value.value
            else:
                line = lines[node.lineno - 1]
                above = lines[node.lineno - 2].strip() if node.lineno > 1 else ""
                if "#:" in line:
                    text = line.split("#:", 1)[1]
                elif above.startswith("#:"):
                    text = above[2:]
            docs[node.target.id] = " ".join(text.split())
    return docs


def section_options(config_type: type, section: str,
                    overrides: Mapping[str, Mapping[str, Any]] | None = None,
                    skip: Sequence[str] = ()) -> tuple[ConfigOption, ...]:
    """An option for every field of the dataclass at ``section`` (a field of ``config_type``)
    but ``skip``, in field order; ``overrides`` maps a field's name to :class:`ConfigOption`
    arguments (``{"flag": "--patience"}``: an older flag kept)."""
    owner = _resolve(config_type, section)[1]
    if not dataclasses.is_dataclass(owner):
        raise ValueError(f"{config_type.__name__}.{section} is not a dataclass section.")
    overrides = overrides or {}
    unknown = sorted(set(overrides) - {f.name for f in dataclasses.fields(owner)})
    if unknown:
        raise ValueError(f"overrides name fields {unknown} that {owner.__name__} lacks.")
    return tuple(ConfigOption(f"{section}.{f.name}", **overrides.get(f.name, {}))
                 for f in dataclasses.fields(owner) if f.name not in skip)


def _resolve(config_type: type, path: str) -> tuple[Any, Any]:
    """(default value, annotation) of the field at ``path`` of ``config_type``."""
    value: Any = config_type()
    hint: Any = config_type
    for part in path.split("."):
        if not dataclasses.is_dataclass(hint):
            raise ValueError(f"{path!r}: {part!r} is inside a field that is not a dataclass.")
        hints = typing.get_type_hints(hint)
        if part not in hints or part not in {f.name for f in dataclasses.fields(hint)}:
            raise ValueError(f"{config_type.__name__} has no field {path!r} ({hint.__name__} "
                             f"fields: {[f.name for f in dataclasses.fields(hint)]}).")
        value, hint = getattr(value, part), hints[part]
    return value, hint


def _base_type(hint: Any) -> tuple[Any, bool]:
    """(the type without None, whether None is allowed)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) != 1:
            raise ValueError(f"cannot make an option of the union {hint}.")
        return args[0], True
    return hint, False


def _converter(base: Any, optional: bool):
    literal = typing.get_origin(base) is typing.Literal
    kind = type(typing.get_args(base)[0]) if literal else base
    if kind not in (int, float, str, Path):
        raise ValueError(f"cannot make an option of a field of type {base}.")

    def convert(text: str):
        if optional and text.lower() == "none":
            return None
        return kind(text)

    convert.__name__ = kind.__name__  # argparse names the type in its error messages
    return convert


def _flag(option: ConfigOption, default: Any, is_bool: bool) -> str:
    if option.flag:
        return option.flag
    name = option.path.rsplit(".", 1)[-1].replace("_", "-")
    return f"--no-{name}" if is_bool and default else f"--{name}"


def add_config_options(parser: argparse.ArgumentParser | argparse._ArgumentGroup,
                       config_type: type, options: Sequence[ConfigOption]) -> None:
    """Add ``options`` (fields of ``config_type``) to ``parser`` (module docstring)."""
    for option in options:
        default, hint = _resolve(config_type, option.path)
        for other in option.also:
            if _resolve(config_type, other) != (default, hint):
                raise ValueError(f"{option.path!r} and {other!r} differ in type or default; "
                                 "one option cannot set both.")
        base, optional = _base_type(hint)
        doc = option.help or field_docs(_owner(config_type, option.path)).get(
            option.path.rsplit(".", 1)[-1], "")
        doc = doc.replace("``", "").replace("%", "%%")  # argparse formats help with %
        if base is bool:
            if not option.help:
                doc = f"turn {'off' if default else 'on'}" + (
                    f": {doc[:1].lower()}{doc[1:]}" if doc else "")
            parser.add_argument(_flag(option, default, True), action="store_true", help=doc)
            continue
        choices = option.choices
        if choices is None and typing.get_origin(base) is typing.Literal:
            choices = typing.get_args(base)
        parser.add_argument(_flag(option, default, False), type=_converter(base, optional),
                            default=default, choices=choices,
                            help=f"{doc} (default: %(default)s)" if doc else "default: "
                            "%(default)s")


def _owner(config_type: type, path: str) -> type:
    """The dataclass type holding the field at ``path``."""
    if "." not in path:
        return config_type
    return _resolve(config_type, path.rsplit(".", 1)[0])[1]


def _dest(option: ConfigOption, default: Any, is_bool: bool) -> str:
    return _flag(option, default, is_bool).lstrip("-").replace("-", "_")


def _replace(config: Any, path: list[str], value: Any) -> Any:
    if len(path) == 1:
        return dataclasses.replace(config, **{path[0]: value})
    inner = _replace(getattr(config, path[0]), path[1:], value)
    return dataclasses.replace(config, **{path[0]: inner})


def config_from_args(config_type: type, options: Sequence[ConfigOption],
                     args: argparse.Namespace) -> Any:
    """A ``config_type`` with the values of ``options`` from ``args`` (parsed from a parser
    that :func:`add_config_options` set up); other fields keep their defaults."""
    config = config_type()
    for option in options:
        default, hint = _resolve(config_type, option.path)
        is_bool = _base_type(hint)[0] is bool
        value = getattr(args, _dest(option, default, is_bool))
        if is_bool:
            value = (not default) if value else default
        for path in (option.path, *option.also):
            config = _replace(config, path.split("."), value)
    return config
