"""YAML configuration files → validated Python values, with one error type (the ground floor
of ``vfi_jax.config``; the robot, planner and scenario loaders are its sibling modules).

A schema is a tree of small validator objects; ``validate(data, schema)`` walks the data
and the schema together and returns plain Python values (floats, ``numpy`` float64
arrays, tuples, dicts in file order). The first problem found raises ``ConfigError``,
whose message names the file, the key path and what was expected::

    configs/robots/bad.yaml: legs.L1.dh.a: expected 3 finite numbers, got 2

Schema types
------------
- ``Float(min=…, max=…, positive=…)``: a finite real number (ints accepted, bools not).
- ``Int(min=…)``, ``Bool()``, ``Str(choices=…)``.
- ``Array(shape)``: nested lists of finite numbers → ``np.ndarray`` (float64) of that
  shape; ``None`` in ``shape`` matches any length. ``Vector(n)`` is ``Array((n,))``.
- ``List(item, min_len=…)``: a list → tuple of validated items.
- ``Record({key: schema or Field(schema, default=…)})``: a mapping with exactly these
  keys (unknown keys are errors); a ``Field`` with a default is optional.
- ``Table(value, min_len=…)``: a mapping of user-chosen names to values of one schema,
  kept in file order (e.g. the legs of a robot).
- ``Nullable(schema)``: ``null`` or a value of ``schema``.

YAML details: the loader is PyYAML's safe loader with two fixes: numbers such as
``1e-5`` are floats (YAML 1.1 would read them as strings), and duplicate keys are errors
(YAML would silently keep the last one). Anchors, aliases and ``<<`` merges work.
"""

from __future__ import annotations

import importlib.resources
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml


class ConfigError(ValueError):
    """A configuration file is unreadable or does not match its schema.

    ``source`` is the file (or ``"<string>"``), ``path`` the dotted key path
    (``legs.L1.dh.a``, ``torso.collision.points[2].radius``; empty for the whole
    document) and ``message`` what was expected.
    """

    def __init__(self, source: str, path: str, message: str):
        self.source = str(source)
        self.path = path
        self.message = message
        where = f"{self.source}: {path}" if path else self.source
        super().__init__(f"{where}: {message}")


class _Invalid(Exception):
    """Raised inside the validators; turned into ConfigError with the source attached."""

    def __init__(self, path: str, message: str):
        super().__init__(path, message)
        self.path = path
        self.message = message


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"boolean {value}"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, str):
        return f"string {value!r}"
    return f"{type(value).__name__} {value!r}"


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# ----------------------------------------------------------------------------------
# Scalar validators
# ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Float:
    """A finite real number, optionally bounded (``min``/``max`` inclusive, ``positive``
    strict); ``infinite``: +∞ (YAML ``.inf``) is allowed too, meaning "no limit"."""

    min: float | None = None
    max: float | None = None
    positive: bool = False
    infinite: bool = False

    def __call__(self, value, path):
        what = "a finite number or .inf" if self.infinite else "a finite number"
        if not _is_number(value):
            raise _Invalid(path, f"expected {what}, got {_describe(value)}")
        value = float(value)
        if not (math.isfinite(value) or (self.infinite and value == math.inf)):
            raise _Invalid(path, f"expected {what}, got {value}")
        if self.positive and not value > 0:
            raise _Invalid(path, f"expected a positive number, got {value}")
        if self.min is not None and value < self.min:
            raise _Invalid(path, f"expected a number ≥ {self.min}, got {value}")
        if self.max is not None and value > self.max:
            raise _Invalid(path, f"expected a number ≤ {self.max}, got {value}")
        return value


@dataclass(frozen=True)
class Int:
    """An integer, optionally ≥ ``min``."""

    min: int | None = None

    def __call__(self, value, path):
        if not isinstance(value, int) or isinstance(value, bool):
            raise _Invalid(path, f"expected an integer, got {_describe(value)}")
        if self.min is not None and value < self.min:
            raise _Invalid(path, f"expected an integer ≥ {self.min}, got {value}")
        return value


@dataclass(frozen=True)
class Bool:
    """``true`` or ``false``."""

    def __call__(self, value, path):
        if not isinstance(value, bool):
            raise _Invalid(path, f"expected true or false, got {_describe(value)}")
        return value


@dataclass(frozen=True)
class Str:
    """A string, optionally one of ``choices``."""

    choices: tuple[str, ...] | None = None

    def __call__(self, value, path):
        if not isinstance(value, str):
            raise _Invalid(path, f"expected a string, got {_describe(value)}")
        if self.choices is not None and value not in self.choices:
            raise _Invalid(path, f"expected one of {', '.join(self.choices)}, got {value!r}")
        return value


# ----------------------------------------------------------------------------------
# Arrays
# ----------------------------------------------------------------------------------


def _count(n: int | None) -> str:
    return "any number of" if n is None else str(n)


@dataclass(frozen=True)
class Array:
    """Nested lists of finite numbers → float64 array of ``shape`` (``None`` = any)."""

    shape: tuple[int | None, ...]
    positive: bool = False

    def _expected(self, depth: int) -> str:
        dims = self.shape[depth:]
        if len(dims) == 1:
            kind = "positive finite numbers" if self.positive else "finite numbers"
            return f"{_count(dims[0])} {kind}"
        return f"{_count(dims[0])} lists of {self._expected(depth + 1)}"

    def _walk(self, value, path, depth):
        n = self.shape[depth]
        if not isinstance(value, list):
            raise _Invalid(path, f"expected {self._expected(depth)}, got {_describe(value)}")
        if n is not None and len(value) != n:
            raise _Invalid(path, f"expected {self._expected(depth)}, got {len(value)}")
        if depth + 1 < len(self.shape):
            return [self._walk(v, f"{path}[{i}]", depth + 1) for i, v in enumerate(value)]
        for i, v in enumerate(value):
            if not _is_number(v) or not math.isfinite(v) or (self.positive and not v > 0):
                raise _Invalid(
                    path, f"expected {self._expected(depth)}, got {_describe(v)} at index {i}"
                )
        return [float(v) for v in value]

    def __call__(self, value, path):
        nested = self._walk(value, path, 0)
        try:
            arr = np.asarray(nested, dtype=np.float64)
        except ValueError:
            raise _Invalid(path, f"expected {self._expected(0)}, got ragged lists") from None
        if arr.size == 0:  # np.asarray drops the trailing dimensions of empty lists
            arr = arr.reshape(tuple(0 if n is None else n for n in self.shape))
        return arr


def Vector(n: int, positive: bool = False) -> Array:  # noqa: N802 (schema constructor)
    """``n`` finite numbers → float64 array ``(n,)``."""
    return Array((n,), positive=positive)


# ----------------------------------------------------------------------------------
# Containers
# ----------------------------------------------------------------------------------

_REQUIRED = object()


@dataclass(frozen=True)
class Field:
    """A key of a ``Record``: its schema, and a default that makes it optional."""

    schema: Any
    default: Any = _REQUIRED


@dataclass(frozen=True)
class Record:
    """A mapping with a fixed set of keys → dict (file order of the schema)."""

    fields: dict

    def __call__(self, value, path):
        if not isinstance(value, dict):
            raise _Invalid(path, f"expected a mapping, got {_describe(value)}")
        for key in value:
            if key not in self.fields:
                known = ", ".join(self.fields)
                raise _Invalid(_join(path, str(key)), f"unknown key (expected one of: {known})")
        out = {}
        for key, spec in self.fields.items():
            field = spec if isinstance(spec, Field) else Field(spec)
            if key in value:
                out[key] = field.schema(value[key], _join(path, key))
            elif field.default is _REQUIRED:
                raise _Invalid(_join(path, key), "missing key")
            else:
                out[key] = field.default
        return out


@dataclass(frozen=True)
class Table:
    """A mapping from user-chosen names to values of one schema → dict in file order."""

    value: Any
    min_len: int = 0

    def __call__(self, value, path):
        if not isinstance(value, dict):
            raise _Invalid(path, f"expected a mapping of names, got {_describe(value)}")
        if len(value) < self.min_len:
            raise _Invalid(path, f"expected at least {self.min_len} entries, got {len(value)}")
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise _Invalid(path, f"expected string names, got {_describe(key)}")
            out[key] = self.value(item, _join(path, key))
        return out


@dataclass(frozen=True)
class List:
    """A list of values of one schema → tuple."""

    item: Any
    min_len: int = 0

    def __call__(self, value, path):
        if not isinstance(value, list):
            raise _Invalid(path, f"expected a list, got {_describe(value)}")
        if len(value) < self.min_len:
            raise _Invalid(path, f"expected at least {self.min_len} items, got {len(value)}")
        return tuple(self.item(v, f"{path}[{i}]") for i, v in enumerate(value))


@dataclass(frozen=True)
class Nullable:
    """``null`` (→ None) or a value of ``schema``."""

    schema: Any

    def __call__(self, value, path):
        return None if value is None else self.schema(value, path)


# ----------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """Safe loader with YAML 1.2 floats and duplicate-key detection."""


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.yaml_implicit_resolvers = {
    k: [(tag, rx) for tag, rx in v if tag != "tag:yaml.org,2002:float"]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def _construct_mapping(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # keys merged in with << may be overridden
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def packaged(*parts):
    """A built-in configuration file, e.g. ``packaged("robots", "corin.yaml")``: from the
    installed package (``vfi_jax.configs``, mapped from the repository's ``configs/``), or
    from ``configs/`` beside the package when running from an uninstalled checkout
    (``<repo>/vfi_jax/config/schema.py`` → ``<repo>/configs``)."""
    try:
        return importlib.resources.files("vfi_jax.configs").joinpath(*parts)
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2].joinpath("configs", *parts)


def load_yaml(path) -> Any:
    """Parse a YAML file; syntax errors and duplicate keys raise ``ConfigError``.

    ``path`` is a path or an ``importlib.resources`` traversable (packaged configs). A
    missing or unreadable file raises ``OSError`` (the CLI reports both as bad input).
    """
    text = (path if hasattr(path, "read_text") else Path(path)).read_text()
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(err, "problem", None) or str(err)
        raise ConfigError(str(path), "", f"invalid YAML: {where}{problem}") from None


def validate(data: Any, schema, source: str = "<string>"):
    """Check ``data`` against ``schema`` and return the converted values."""
    try:
        return schema(data, "")
    except _Invalid as err:
        raise ConfigError(source, err.path, err.message) from None


def load(path, schema):
    """``validate(load_yaml(path), schema)``, errors naming ``path``."""
    return validate(load_yaml(path), schema, source=str(path))
