"""Each command's run options as typer flags, made from :class:`~vidforecast.run.options.RunOptions`'
declarations, so a flag is declared once and ``run``, ``stream`` and ``batch`` take it alike."""

from __future__ import annotations

import functools
import inspect
import typing
from collections.abc import Callable
from dataclasses import Field, fields
from enum import Enum
from typing import Any

import typer

from vidforecast.cli.common import fail
from vidforecast.run.options import RunOptions

_CHOICE_TYPES: dict[tuple[str, tuple[str, ...]], type[Enum]] = {}


def choice_type(name: str, choices: tuple[str, ...]) -> type[Enum]:
    """A str Enum of ``choices`` (typer lists an Enum's values in --help and refuses others)."""
    key = (name, choices)
    if key not in _CHOICE_TYPES:
        # Enum's functional API on names known at run time only: mypy takes only literal ones
        made: type[Enum] = Enum(name, {c.upper().replace("-", "_"): c for c in choices}, type=str)  # type: ignore[misc]
        _CHOICE_TYPES[key] = made
    return _CHOICE_TYPES[key]


def parse_up(text: str | None) -> tuple[float, float, float] | None:
    """``--up X,Y,Z`` -> three floats (range checks are the options'); one sentence if not three numbers."""
    if text is None:
        return None
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        fail(f"--up '{text}' is not three numbers X,Y,Z (e.g. 0,-0.8,-0.6 for a camera looking down)")
    return x, y, z


def _cli_fields(command: str) -> list[Field]:
    return [f for f in fields(RunOptions) if command in f.metadata.get("cli", {}).get("commands", ())]


def _flag(f: Field, hint: object) -> tuple[inspect.Parameter, Callable[[Any], object]]:
    """The typer parameter of one field, and what turns the flag's value (as typer parses it) into the field's."""
    cli = f.metadata["cli"]
    convert: Callable[[Any], object] = lambda v: v  # noqa: E731
    default = f.default
    if cli["choices"]:
        hint = choice_type(f.name.title().replace("_", ""), cli["choices"])
        default = hint(f.default)
        convert = lambda v: getattr(v, "value", v)  # noqa: E731
    elif f.name == "up":
        hint = str | None
        convert = parse_up
    elif any(typing.get_origin(t) is tuple for t in typing.get_args(hint)):
        hint = list[int] | None  # a repeatable flag
        convert = lambda v: tuple(v) if v else None  # noqa: E731
    option = typer.Option(default, *cli["flags"].split(" "), help=cli["help"], **cli["checks"])
    return inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=option, annotation=hint), convert


def with_run_options(command: str, **fixed: Any) -> Callable[[Callable], Callable]:
    """Decorate a typer command whose last parameter is ``opts: RunOptions``: it gets a flag for every
    option that applies to ``command`` and is called with the options they give (``fixed``: set,
    not offered)."""

    def decorate(fn: Callable) -> Callable:
        hints = typing.get_type_hints(RunOptions)
        own_hints = {k: v for k, v in typing.get_type_hints(fn).items() if k not in ("opts", "return")}
        own = [p.replace(annotation=own_hints.get(p.name, p.annotation)) for p in _own_params(fn)]
        made = {f.name: _flag(f, hints[f.name]) for f in _cli_fields(command) if f.name not in fixed}

        @functools.wraps(fn)
        def command_fn(**kwargs: Any) -> object:
            values: dict[str, Any] = {name: convert(kwargs.pop(name)) for name, (_, convert) in made.items()}
            return fn(**kwargs, opts=RunOptions(**values, **fixed))

        params = own + [p for p, _ in made.values()]
        command_fn.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
        command_fn.__annotations__ = {p.name: p.annotation for p in params}
        del command_fn.__wrapped__  # typer reads the signature above, not the function's own
        return command_fn

    return decorate


def _own_params(fn: Callable) -> list[inspect.Parameter]:
    return [p for p in inspect.signature(fn).parameters.values() if p.name != "opts"]
