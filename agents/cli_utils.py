"""Command-line helpers shared by ``train.py`` and ``agents.evaluate``: ``KEY=VALUE`` parsing with
nested keys, deep merging, JSON-safe copies of configuration dicts, an argument parser whose errors are
one line (exit status 2, no usage dump, no traceback), integer options with a range, and an up-front
check that an output folder can be written.

``KEY=VALUE`` pairs (``--env-kwargs``, ``--hyperparams``) follow one rule:

* ``KEY`` is a dotted path of identifiers; ``config.n_chordwise=4`` sets ``{"config": {"n_chordwise": 4}}``.
* ``VALUE`` is a Python literal read with :func:`ast.literal_eval` (``0.5``, ``(2.0, 12.0)``, ``[64, 64]``,
  ``None``, ``True``, ``'text'``). A bare word such as ``fast`` is taken as the string ``"fast"``; anything
  else that is not a literal (``0.5.3``, ``(1,``) is an error naming the pair.
"""

from __future__ import annotations

import argparse
import ast
import copy
import math
import os
import re
import tempfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, NoReturn

__all__ = [
    "OneLineArgumentParser",
    "check_output_dir",
    "deep_merge",
    "int_in_range",
    "jsonable",
    "one_line",
    "parse_kv_pairs",
    "parse_value",
]


class OneLineArgumentParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose errors are one line on stderr (``prog: error: ...``)
    and exit status 2, without the usage text (``--help`` shows it)."""

    def error(self, message: str) -> NoReturn:
        """Print ``prog: error: message`` on one line and exit with status 2."""
        self.fail(message)

    def fail(self, message: object) -> NoReturn:
        """Same as :meth:`error`, for any message or exception (its text joined to one line)."""
        text = one_line(message)
        self.exit(2, f"{self.prog}: error: {text}\n")


def one_line(message: object) -> str:
    """The text of ``message`` (an exception or a string) on one line."""
    return " ".join(str(message).split())


def int_in_range(low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse ``type`` for an integer in ``[low, high]`` (``high`` None: no upper bound).

    Accepts ``1000``, ``1e3`` and ``2.5e4`` (integral values only); rejects fractions, ``inf`` and
    overflow with a message giving the range.

    :param low: smallest value.
    :param high: largest value, or None.
    :return: the converter.
    """
    span = f"[{low}, {high}]" if high is not None else f">= {low}"

    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            try:
                f = float(text)
                value = int(f) if math.isfinite(f) and f == int(f) else None
            except (ValueError, OverflowError):
                value = None
        if value is None or value < low or (high is not None and value > high):
            where = f"in {span}" if high is not None else span
            raise argparse.ArgumentTypeError(f"expected an integer {where}, got {text!r}")
        return value

    convert.__name__ = "integer"
    return convert


def check_output_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """Create the output folder ``path`` (and its parents) and check that files can be written in it.

    :param path: the folder.
    :param option: the command-line option it came from (for the message).
    :return: the folder.
    :raises ValueError: when it is a file, cannot be created, or is not writable (naming ``option``).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{option}: {p} exists and is not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{option}: cannot create the folder {p}: {exc.strerror or exc}") from None
    try:
        with tempfile.NamedTemporaryFile(dir=p, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise ValueError(f"{option}: cannot write in {p}: {exc.strerror or exc}") from None
    return p


_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_BARE_WORD = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")


def parse_value(text: str, *, key: str = "?", option: str = "--env-kwargs") -> Any:
    """The Python value of ``text`` (a literal, or a bare word taken as a string).

    :param text: the text after ``=``.
    :param key: the key it belongs to (for the error message).
    :param option: the command-line option it came from (for the error message).
    :return: the parsed value.
    :raises ValueError: when ``text`` is neither a Python literal nor a bare word.
    """
    stripped = text.strip()
    try:
        return ast.literal_eval(stripped)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError) as exc:
        if _BARE_WORD.match(stripped):
            return stripped
        raise ValueError(
            f"{option}: cannot parse the value {text!r} of {key!r}: {type(exc).__name__}. Use a Python "
            "literal (0.5, 1e4, (2.0, 12.0), [64, 64], None, True, 'text') or a bare word (fast)"
        ) from None


def parse_kv_pairs(items: Iterable[str] | None, *, option: str = "--env-kwargs") -> dict[str, Any]:
    """A nested dict from ``KEY=VALUE`` strings (see the module docstring).

    :param items: the strings, e.g. ``["harvest_weight=0.5", "config.n_chordwise=4"]``; None gives ``{}``.
    :param option: the command-line option they came from (for error messages).
    :return: the nested dict; later pairs override earlier ones, dotted keys merge into dicts.
    :raises ValueError: on a missing ``=``, a malformed key, an unparsable value, or a key that is set both
        as a value and as a dict of sub-keys.
    """
    out: dict[str, Any] = {}
    for item in items or ():
        if not isinstance(item, str) or "=" not in item:
            raise ValueError(f"{option}: expected KEY=VALUE, got {item!r}")
        key, text = item.split("=", 1)
        key = key.strip()
        parts = key.split(".")
        if not all(_IDENT.match(p) for p in parts):
            raise ValueError(f"{option}: bad key {key!r} in {item!r}: use identifiers joined by dots "
                             "(config.n_chordwise)")  # fmt: skip
        value = parse_value(text, key=key, option=option)
        node = out
        for depth, part in enumerate(parts[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ValueError(f"{option}: {'.'.join(parts[: depth + 1])!r} is set to a value and also "
                                 f"used as a dict by {item!r}")  # fmt: skip
            node = child
        if isinstance(node.get(parts[-1]), dict) and isinstance(value, dict):
            node[parts[-1]] = deep_merge(node[parts[-1]], value)
        elif isinstance(node.get(parts[-1]), dict):
            raise ValueError(f"{option}: {key!r} has sub-keys set earlier and cannot also be set to "
                             f"{value!r}")  # fmt: skip
        else:
            node[parts[-1]] = value
    return out


def deep_merge(base: Mapping[str, Any] | None, overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """A deep copy of ``base`` with ``overrides`` merged in (dicts merge recursively, other values replace).

    :param base: the defaults (not modified).
    :param overrides: the values that win (not modified).
    :return: a new dict.
    """
    out = copy.deepcopy(dict(base or {}))
    for k, v in (overrides or {}).items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def jsonable(obj: Any) -> Any:
    """A copy of ``obj`` that :func:`json.dump` accepts (tuples become lists, numpy scalars floats,
    non-finite floats strings, other objects their ``repr``).

    :param obj: a nested structure of dicts, sequences and scalars.
    :return: the JSON-safe copy.
    """
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, int):
        return int(obj)
    if hasattr(obj, "tolist"):  # numpy arrays and scalars
        value = obj.tolist()
        if not hasattr(value, "tolist"):
            return jsonable(value)
    try:
        f = float(obj)
    except (TypeError, ValueError):
        return repr(obj)
    return f if math.isfinite(f) else str(f)
