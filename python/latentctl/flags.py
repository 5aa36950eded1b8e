"""Command-line flags: argparse types that refuse bad values with a one-line usage error (exit code 2), and the
flags of a dataclass config, one per field, typed by its default and documented by its `#:` comment, so that a
new config field is a new flag with no CLI code (`add_config_flags`, `config_from_args`)."""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import os
import re
from pathlib import Path
from typing import Any, Sequence

import numpy as np


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (a bad value is a one-line usage error, exit code 2)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _writable(text: str, directory: bool) -> str:
    if not text.strip():  # an empty --out would write into the current directory
        raise argparse.ArgumentTypeError("expected a path, got an empty string")
    path = Path(text).absolute()
    if directory and path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"'{text}' exists and is not a directory")
    if not directory and path.is_dir():
        raise argparse.ArgumentTypeError(f"'{text}' is a directory, expected a file name")
    existing = path if path.exists() else next(p for p in path.parents if p.exists())
    if not existing.is_dir():
        raise argparse.ArgumentTypeError(f"'{text}' lies under '{existing}', which is not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"'{existing}' is not writable")
    return text


def output_dir(text: str) -> str:
    """argparse type: a directory to write into: not empty, not an existing file, not under a file, writable
    (a bad value is a one-line usage error, exit code 2, before any work)."""
    return _writable(text, directory=True)


def output_file(text: str) -> str:
    """argparse type: a file to write: not empty, not a directory, in a writable directory."""
    return _writable(text, directory=False)


def field_comments(config: type) -> dict[str, str]:
    """The `#:` comment of each field in the dataclass's source (continued on the following `#:` lines): the
    flags' help, kept beside the field it documents."""
    try:
        lines = inspect.getsource(config).splitlines()
    except (OSError, TypeError):
        return {}
    docs: dict[str, str] = {}
    name, column, before = None, -1, []  # `#:` lines aligned with a field's inline comment continue it;
    for line in lines:                    # others document the field that follows them
        field = re.match(r"\s+(\w+)\s*:[^=]*=.*?#:\s*(.*)$", line)
        alone = re.match(r"(\s+)#:\s*(.*)$", line)
        if field:
            name, column = field.group(1), line.index("#:")
            docs[name] = " ".join(before + [field.group(2)])
            before = []
        elif alone and len(alone.group(1)) == column and name:
            docs[name] += " " + alone.group(2)
        elif alone:
            before.append(alone.group(2))
        else:
            declared = re.match(r"\s+(\w+)\s*:", line)
            if declared and before:
                docs[declared.group(1)] = " ".join(before)
            name, column, before = None, -1, []
    return docs


def add_config_flags(parser: argparse.ArgumentParser | argparse._ArgumentGroup, config: type,
                     help: dict[str, str] | None = None, choices: dict[str, tuple[str, ...]] | None = None,
                     skip: Sequence[str] = (), types: dict[str, Any] | None = None) -> None:
    """One `--field-name` flag per scalar or tuple field of the dataclass `config`, typed by its default or, for a
    None default, by its annotation (bool fields get --x/--no-x, tuples comma-separated values), or by `types`
    (an argparse type per field); every
    flag defaults to None, so that only the flags given override the config's defaults (`config_from_args`).
    Fields without a plain default (or with a list or dict) are skipped."""
    help, choices, types = {**field_comments(config), **(help or {})}, choices or {}, types or {}
    for f in dataclasses.fields(config):
        if f.name in skip or f.default is dataclasses.MISSING or isinstance(f.default, (list, dict)):
            continue
        flag, default = "--" + f.name.replace("_", "-"), f.default
        # a None default means what the field's comment says (scaled to the robot, found by name, ...)
        text = help.get(f.name, f"see {config.__name__}.{f.name}") + ("" if default is None else f" (default {default})")
        annotated = str(f.type).split("|")[0].strip()
        if annotated.startswith("tuple["):  # comma-separated values
            element = {"tuple[str": str, "tuple[int": int}.get(annotated[:9], float)
            parser.add_argument(flag, dest=f.name, type=_comma_list(element), default=None, metavar="V,V,...",
                                help=text + f"; comma-separated (write {flag}=V,... when the first is negative)")
        elif isinstance(default, bool) or annotated == "bool":
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=None, help=text)
        else:
            kind = types.get(f.name) or (type(default) if default is not None else
                                         {"int": int, "str": str}.get(annotated, float))
            parser.add_argument(flag, dest=f.name, type=kind, default=None, choices=choices.get(f.name), help=text)


def add_cluster_flags(parser: argparse.ArgumentParser, tasks: str, scheduler: bool = True) -> None:
    """`--workers` (the same default everywhere: one per core) and `--scheduler`: where the `tasks` run
    (latentctl.cluster.map_tasks)."""
    from latentctl.cluster import DEFAULT_WORKERS

    parser.add_argument("--workers", type=positive_int, default=DEFAULT_WORKERS,
                        help=f"worker processes for the {tasks}: 1 runs them in this process, more on a local Dask "
                             f"cluster on 127.0.0.1 (default: one per core, here {DEFAULT_WORKERS})")
    if scheduler:
        parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                            help=f"run the {tasks} as tasks on this running Dask scheduler (docs/cluster.md)")


def _comma_list(element: type):
    """argparse type: 'a,b,c' -> a tuple of `element` (float or str)."""
    def parse(text: str) -> tuple:
        try:
            return tuple(element(v.strip()) for v in text.split(",") if v.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got '{text}'") from None
    return parse


def config_from_args(config: type, args: argparse.Namespace, defaults: dict[str, Any] | None = None) -> Any:
    """The dataclass `config` with the fields whose flags (`add_config_flags`) were given; `defaults`: values
    used for the fields whose flags were not given, instead of the dataclass's own."""
    fields = {f.name for f in dataclasses.fields(config)}
    given = {k: v for k, v in vars(args).items() if k in fields and v is not None}
    return config(**{**(defaults or {}), **given})


def span(text: str) -> tuple[float, float]:
    """'T0:T1' -> (T0, T1) seconds, T0 < T1 (argparse type: a clear error otherwise)."""
    try:
        t0, t1 = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected T0:T1 in seconds, got '{text}'") from None
    if not (np.isfinite([t0, t1]).all() and 0 <= t0 < t1):
        raise argparse.ArgumentTypeError(f"expected 0 <= T0 < T1, got '{text}'")
    return t0, t1
