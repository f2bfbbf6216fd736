"""The one parse step of the draccus command lines: a config, or a one-line error naming the flag.

draccus reports a malformed value as a traceback ending in a `DecodingError` ("eval.attempts:
Couldn't parse 'abc' into an int"), and an unknown flag with the whole usage text. `parse_flags`
turns each into `FlagError` with one line that names the flag the user typed (or the config
file and its field) and the expected value:

    --eval.attempts: expected an integer, got 'abc'
    --eval.attemps: not a flag of this command (did you mean --eval.attempts?)
    recorders/x.yaml: eval.attempts: expected an integer, got 'abc'

The commands print it after their name and exit with status 2, as argparse does.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import difflib
import enum
import re
import sys
import types
import typing
from pathlib import Path
from typing import Any, Sequence, TypeVar

import draccus
import yaml
from draccus.argparsing import ArgumentParser
from draccus.help_formatter import SimpleHelpFormatter
from draccus.utils import DecodingError, DraccusException

T = TypeVar("T")
CONFIG_FLAG = "--config_path"
_MISSING = object()  # a field the user gave no value for (a default, or inside a mapping)


class FlagError(ValueError):
    """A command-line flag or config-file field with a value the command cannot use."""


class HelpFormatter(SimpleHelpFormatter):
    """draccus's help layout for help texts taken from our field comments as written: argparse
    reads a help text as a %-format ("93.8 % of them" failed `--help` with a traceback), so a
    literal % is escaped before argparse adds its "(default: ...)"."""

    def add_argument(self, action: argparse.Action) -> None:
        if action.help and "%" in action.help:
            action = copy.copy(action)
            action.help = action.help.replace("%", "%%")
        super().add_argument(action)


def parse_flags(config_class: type[T], argv: Sequence[str] | None = None) -> T:
    """`draccus.parse(config_class, args=argv)`, raising `FlagError` for any bad flag or value.

    `argv` defaults to the command line. `--help` still prints the help and exits, as draccus
    does.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = ArgumentParser(config_class=config_class, formatter_class=HelpFormatter, exit_on_error=False)
        return parser.parse_args(argv)
    except DecodingError as exc:
        raise FlagError(_decoding_message(config_class, argv, exc)) from None
    except argparse.ArgumentError as exc:
        flag = exc.argument_name or "a flag"
        detail = (f"expected a value ({flag}=VALUE)" if exc.message == "expected one argument"
                  else exc.message)
        raise FlagError(f"{flag}: {detail}") from None
    except FileNotFoundError as exc:
        raise FlagError(f"{CONFIG_FLAG}: no such config file: {exc.filename}") from None
    except yaml.YAMLError as exc:
        raise FlagError(_yaml_value_message(config_class, argv, exc)) from None
    except DraccusException as exc:
        raise FlagError(_draccus_message(config_class, argv, exc)) from None


# --- what a type expects, in words -------------------------------------------------------------

_EXAMPLES = {int: ("1", "2"), float: ("0.0", "0.1"), str: ("a", "b"), bool: ("true", "false")}


def expected(tp: Any) -> str:
    """The value a field of type `tp` accepts, in words ("an integer", "a list of numbers ...")."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        arms = [expected(a) for a in args if a is not type(None)]
        return " or ".join(arms)  # None is the default of leaving the flag out
    if origin is typing.Literal:
        return f"one of {list(args)}"
    if origin in (list, tuple, set, Sequence) or tp in (list, tuple):
        item = args[0] if args else Any
        if origin is tuple and args and args[-1] is not Ellipsis:
            return f"a list of {len(args)} {_plural(item)}, e.g. {_example(args)}"
        return f"a list of {_plural(item)}, e.g. {_example((item, item))}"
    if origin is dict or tp is dict:
        return "a mapping"
    if isinstance(tp, type):
        if issubclass(tp, bool):
            return "true or false"
        if issubclass(tp, int):
            return "an integer"
        if issubclass(tp, float):
            return "a number"
        if issubclass(tp, str):
            return "a string"
        if issubclass(tp, Path):
            return "a path"
        if issubclass(tp, enum.Enum):
            return f"one of {[m.name for m in tp]}"
        if hasattr(tp, "get_known_choices"):
            return f"one of {sorted(tp.get_known_choices())}"
        if dataclasses.is_dataclass(tp):
            return f"a mapping of {tp.__name__} fields"
    return getattr(tp, "__name__", str(tp))


def _plural(tp: Any) -> str:
    words = {int: "integers", float: "numbers", str: "strings", bool: "booleans"}
    return words.get(tp, "values")


def _example(item_types: Sequence[Any]) -> str:
    """A list literal with one example value per item, e.g. [0.0, 0.1]."""
    return "[" + ", ".join(_EXAMPLES.get(t, ("...",) * 2)[i % 2] for i, t in enumerate(item_types)) + "]"


# --- finding the field, the flag and the value ---------------------------------------------------

def _flag_values(argv: list[str]) -> dict[str, str]:
    """`--a.b=v` and `--a.b v` of the command line, by dotted field name (the last one wins)."""
    values: dict[str, str] = {}
    for i, arg in enumerate(argv):
        if not arg.startswith("--"):
            continue
        name, eq, value = arg[2:].partition("=")
        if not eq:
            if i + 1 >= len(argv) or argv[i + 1].startswith("--"):
                continue
            value = argv[i + 1]
        values[name] = value
    return values


def _config_file(argv: list[str]) -> str | None:
    return _flag_values(argv).get(CONFIG_FLAG[2:])


def _file_value(path: str | None, key_path: Sequence[str]):
    """The raw value at `key_path` in the config file, or `_MISSING`."""
    if not path:
        return _MISSING
    try:
        node = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError):
        return _MISSING
    for key in key_path:
        if not isinstance(node, dict) or key not in node:
            return _MISSING
        node = node[key]
    return node


def _field_type(config_class: type, key_path: Sequence[str], argv: list[str]):
    """The annotated type of the field at `key_path` (None when it cannot be told)."""
    tp: Any = config_class
    for depth, key in enumerate(key_path):
        if key == "type" and hasattr(_optional_arm(tp), "get_known_choices"):
            return _optional_arm(tp)  # the choice's name itself: one of the registered ones
        tp = _concrete(tp, key_path[:depth], argv)
        if not (isinstance(tp, type) and dataclasses.is_dataclass(tp)):
            return None
        try:
            hints = typing.get_type_hints(tp)
        except Exception:  # an annotation that does not resolve: say less, not crash
            return None
        if key not in hints:
            return None
        tp = hints[key]
    return tp


def _concrete(tp: Any, prefix: Sequence[str], argv: list[str]):
    """Optional[X] -> X; a draccus choice type -> the class its `type` field names."""
    tp = _optional_arm(tp)
    if isinstance(tp, type) and hasattr(tp, "get_choice_class"):
        dotted = ".".join([*prefix, "type"])
        name = _flag_values(argv).get(dotted, _file_value(_config_file(argv), [*prefix, "type"]))
        try:
            return tp.get_choice_class(name)
        except Exception:  # no such choice: the field cannot be told
            return None
    return tp


def _optional_arm(tp: Any):
    """X of Optional[X]; any other type as it is."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        arms = [a for a in typing.get_args(tp) if a is not type(None)]
        return arms[0] if len(arms) == 1 else tp
    return tp


def _where(argv: list[str], key_path: Sequence[str]) -> tuple[str, Any]:
    """How the user wrote the field (`--a.b`, or `FILE: a.b`) and the value they gave."""
    dotted = ".".join(key_path)
    flags = _flag_values(argv)
    if dotted in flags:
        return f"--{dotted}", flags[dotted]
    for depth in range(len(key_path) - 1, 0, -1):  # given as part of a mapping: --eval='{...}'
        parent = ".".join(key_path[:depth])
        if parent in flags:
            return f"--{parent}: {'.'.join(key_path[depth:])}", _MISSING
    path = _config_file(argv)
    if path:
        return f"{path}: {dotted}", _file_value(path, key_path)
    return f"--{dotted}", _MISSING


def _config_check(exc: BaseException) -> ValueError | None:
    """The ValueError a config's own check (`__post_init__`) raised under a decoding error."""
    cause = exc.__cause__ or exc.__context__
    while cause is not None:
        if isinstance(cause, ValueError) and not isinstance(cause, (DecodingError, DraccusException)):
            return cause
        cause = cause.__cause__ or cause.__context__
    return None


def _decoding_message(config_class: type, argv: list[str], exc: DecodingError) -> str:
    key_path = list(exc.key_path)
    where, value = _where(argv, key_path)
    check = _config_check(exc)
    if check is not None:  # e.g. "precision: expected one of [...]" from CGTLConfig, at --policy
        text = str(check).splitlines()[0]
        field, sep, rest = text.partition(": ")
        if sep and re.fullmatch(r"[A-Za-z_][\w.]*", field):  # (not a value's own conversion error)
            return f"{_where(argv, [*key_path, *field.split('.')])[0]}: {rest}"
    unknown = re.match(r"The fields? (.+?) (?:are|is) not valid for (\w+)", exc.message)
    if unknown:
        names = unknown.group(1).replace("`", "")
        return f"{where}: unknown field(s) {names} (the fields of {unknown.group(2)}: see --help)"
    tp = _field_type(config_class, key_path, argv)
    want = expected(tp) if tp is not None else None
    if want is None:
        return f"{where}: {exc.message.splitlines()[0]}"
    return f"{where}: expected {want}" + ("" if value is _MISSING else f", got {value!r}")


def _yaml_value_message(config_class: type, argv: list[str], exc: yaml.YAMLError) -> str:
    """A flag value draccus could not read as YAML (an unclosed bracket, a stray colon)."""
    for name, value in _flag_values(argv).items():
        try:
            yaml.safe_load(value)
        except yaml.YAMLError:
            tp = _field_type(config_class, name.split("."), argv)
            want = expected(tp) if tp is not None else "a YAML value"
            return f"--{name}: expected {want}, got {value!r}"
    return f"a flag value is not valid YAML: {str(exc).splitlines()[0]}"


def _draccus_message(config_class: type, argv: list[str], exc: DraccusException) -> str:
    text = str(exc)
    if text.startswith("unrecognized arguments:"):
        flag = text.split(":", 1)[1].split()[0].split("=")[0]
        close = difflib.get_close_matches(flag, _known_flags(config_class), n=1, cutoff=0.8)
        hint = f"did you mean {close[0]}?" if close else "--help lists the flags"
        return f"{flag}: not a flag of this command ({hint})"
    cause = exc.__cause__ or exc.__context__
    path = _config_file(argv)
    if path and isinstance(cause, yaml.YAMLError):
        mark = getattr(cause, "problem_mark", None)
        line = f"line {mark.line + 1}: " if mark is not None else ""
        return f"{path}: not valid YAML ({line}{getattr(cause, 'problem', None) or cause})"
    return text.splitlines()[0] if text else type(exc).__name__


def _known_flags(config_class: type, prefix: str = "--") -> list[str]:
    """Every `--a.b` flag of a dataclass config, nested ones included."""
    flags = [CONFIG_FLAG]
    try:
        hints = typing.get_type_hints(config_class)
    except Exception:  # unresolvable annotations: no suggestions
        return flags
    for f in dataclasses.fields(config_class):
        name = f"{prefix}{f.name}"
        flags.append(name)
        tp = _concrete(hints.get(f.name), [], [])
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            flags += _known_flags(tp, name + ".")[1:]
    return flags
