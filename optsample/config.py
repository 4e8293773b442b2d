"""Study configuration: one declared schema per experiment, YAML in and out, dotted overrides.

An experiment declares its keys once, as a nested dict ``SCHEMA`` of sections whose leaves are
:class:`Field` objects (default, type, range or choices, unit, a one-line ``doc``), and its
cross-field rules as ``CHECKS``. :func:`defaults_of` gives the complete configuration,
:func:`resolve` merges a study and ``--set`` overrides into it (strict keys, types coerced,
:class:`Renamed` keys refused with the new name), :func:`validate_config` checks every field and
then the rules; each error is one :class:`~optsample.errors.ConfigError` line naming the key, the
value and what was expected. This is the only module of optsample that imports ``yaml``. The type
rules and how to declare a schema: ``docs/experiments.md``, "The schema".
"""

from __future__ import annotations

import copy
import difflib
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from optsample.errors import ConfigError

__all__ = ["Field", "Renamed", "defaults_of", "validate_config", "describe", "load_yaml",
           "loads_yaml", "dump_yaml", "parse_override", "resolve", "get", "flat_keys"]


@dataclass(frozen=True)
class Field:
    """One key of an experiment's schema: its default, type, allowed values and a one-line doc.

    Parameters
    ----------
    default : any
        The value when the study does not set it (copied, never shared).
    doc : str
        One line: what the key is, or why its default (shown by :func:`describe`).
    type : type, optional
        ``float``, ``int``, ``bool``, ``str``, ``list`` or ``dict``; inferred from ``default``.
    gt, ge, lt, le : float, optional
        Bounds on a number (strict ``gt``/``lt``, inclusive ``ge``/``le``).
    choices : tuple, optional
        The allowed values.
    nullable : bool
        ``None`` (YAML ``null``) is also allowed.
    finite : bool
        For numbers: refuse NaN and infinities (default).
    unit : str
        Unit named in messages (``"s"``, ``"m"``).
    items : Field, optional
        For lists: the field every entry must satisfy (named ``key[i]`` in messages).
    length, min_length : int, optional
        For lists: the exact or the least number of entries.
    unique : bool
        For lists: no entry repeated.
    expect : str
        What was expected, in words, replacing the generated text of range and list messages
        (``"[x, y] in m"``).
    """

    default: Any
    doc: str = ""
    type: type | None = None
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple | None = None
    nullable: bool = False
    finite: bool = True
    unit: str = ""
    items: Field | None = None
    length: int | None = None
    min_length: int | None = None
    unique: bool = False
    expect: str = ""

    @property
    def kind(self) -> type | None:
        """The value type: ``type`` if given, else the default's (None: anything)."""
        if self.type is not None:
            return self.type
        d = self.default
        if d is None:
            return None
        for t in (bool, int, float, str, dict):
            if isinstance(d, t):
                return t
        if isinstance(d, (list, tuple)):
            return list
        return None

    def coerce(self, value: Any, dotted: str) -> Any:
        """The value with this field's type (an int becomes a float for a float field)."""
        if value is None and (self.nullable or self.default is None):
            return None
        return _coerce_type(self.kind, value, dotted)

    def check(self, value: Any, dotted: str) -> None:
        """Type, range, choices and list shape of ``value``; ConfigError naming ``dotted``."""
        if value is None and (self.nullable or (self.default is None and self.type is None)):
            return
        kind = self.kind
        _coerce_type(kind, value, dotted)
        if self.choices is not None and value not in self.choices:
            raise ConfigError(f"{dotted} must be {_one_of(self.choices)}, got {value!r}"
                              + _closest(value, self.choices))
        if kind in (int, float) and not isinstance(value, bool):
            self._check_number(value, dotted)
        if kind is list:
            self._check_list(value, dotted)

    def _bounds_text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        parts = [f"{op} {_num(v)}{unit}" for op, v in
                 ((">", self.gt), (">=", self.ge), ("<", self.lt), ("<=", self.le)) if v is not None]
        return " and ".join(parts)

    def _check_number(self, value, dotted: str) -> None:
        bounds = self._bounds_text()
        if self.finite and not math.isfinite(value):
            what = self.expect or ("a finite number" + (f" {bounds}" if bounds else ""))
            raise ConfigError(f"{dotted} must be {what}, got {value!r}")
        ok = ((self.gt is None or value > self.gt) and (self.ge is None or value >= self.ge)
              and (self.lt is None or value < self.lt) and (self.le is None or value <= self.le))
        if not ok:
            what = self.expect or (f"an integer {bounds}" if self.kind is int else bounds)
            raise ConfigError(f"{dotted} must be {what}, got {value!r}")

    def _check_list(self, value, dotted: str) -> None:
        if self.length is not None and len(value) != self.length:
            what = self.expect or f"a list of {self.length} entries"
            raise ConfigError(f"{dotted} must be {what}, got {value!r}")
        if self.min_length is not None and len(value) < self.min_length:
            n = self.min_length
            what = f"at least {n} entr{'y' if n == 1 else 'ies'}"
            raise ConfigError(f"{dotted} must list {what}" + (f" ({self.expect})" if self.expect
                                                                   else "") + f", got {value!r}")
        if self.items is not None:
            for i, item in enumerate(value):
                try:
                    self.items.check(item, f"{dotted}[{i}]")
                except ConfigError:
                    if self.expect and self.length is not None:
                        raise ConfigError(f"{dotted} must be {self.expect}, got {value!r}") from None
                    raise
        if self.unique:
            seen = [repr(v) for v in value]
            if len(set(seen)) != len(seen):
                raise ConfigError(f"{dotted} must not repeat an entry, got {value!r}")


@dataclass(frozen=True)
class Renamed:
    """A key that was renamed: refused as unknown, with ``new`` (a dotted key) suggested."""

    new: str


def _num(v: float) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _one_of(choices: tuple) -> str:
    shown = [repr(c) for c in choices]
    if len(shown) == 2:
        return f"{shown[0]} or {shown[1]}"
    return "one of " + ", ".join(shown)


def _closest(value: Any, choices: tuple) -> str:
    if not isinstance(value, str):
        return ""
    close = difflib.get_close_matches(value, [str(c) for c in choices], n=1, cutoff=0.7)
    return f"; did you mean {close[0]!r}?" if close else ""


def _not_a_section(section: Mapping, dotted: str, value: Any) -> ConfigError:
    keys = [k for k, v in section.items() if not isinstance(v, Renamed)]
    shown = ", ".join(keys[:4]) + (", ..." if len(keys) > 4 else "")
    return ConfigError(f"{dotted} must be a mapping (keys {shown}), got {value!r} "
                       f"({_type_name(value)})")


def _as_field(node: Any) -> Field:
    return node if isinstance(node, Field) else Field(node)


def _is_section(node: Any) -> bool:
    return isinstance(node, dict) and bool(node)


def defaults_of(schema: Mapping) -> dict:
    """The nested dict of default values of a schema (fresh copies; renamed keys left out)."""
    out = {}
    for key, node in schema.items():
        if isinstance(node, Renamed):
            continue
        if _is_section(node):
            out[key] = defaults_of(node)
        else:
            out[key] = copy.deepcopy(_as_field(node).default)
    return out


def validate_config(schema: Mapping, cfg: Mapping, checks: Iterable[Callable[[dict], None]] = (),
                    prefix: str = "") -> None:
    """Check every field of ``schema`` in ``cfg``, then each cross-field check ``check(cfg)``.

    Raises
    ------
    ConfigError
        The first problem found: a missing key, or a value of the wrong type, out of range, not
        among the choices or of the wrong list shape.
    """
    for key, node in schema.items():
        if isinstance(node, Renamed):
            continue
        dotted = f"{prefix}{key}"
        if key not in cfg:
            raise ConfigError(f"configuration has no key {dotted!r}")
        value = cfg[key]
        if _is_section(node):
            if not isinstance(value, Mapping):
                raise _not_a_section(node, dotted, value)
            validate_config(node, value, (), dotted + ".")
        else:
            _as_field(node).check(value, dotted)
    for check in checks:
        check(cfg)


def describe(schema: Mapping, prefix: str = "") -> list[str]:
    """One line per field, ``dotted.key: default  # doc``: the schema as a reader sees it."""
    lines = []
    for key, node in schema.items():
        dotted = f"{prefix}{key}"
        if isinstance(node, Renamed):
            lines.append(f"{dotted}: (renamed to {node.new})")
        elif _is_section(node):
            lines.extend(describe(node, dotted + "."))
        else:
            f = _as_field(node)
            lines.append(f"{dotted}: {f.default!r}" + (f"  # {f.doc}" if f.doc else ""))
    return lines


#: Keys every study may have on top of its experiment's schema.
COMMON_KEYS = {
    "kind": Field(None, type=str, doc="the experiment: a key of optsample.study.KINDS"),
    "name": Field(None, type=str, nullable=True,
                  doc="the study's name (results/<name>); default: the file's name without .yaml"),
    "description": Field("", doc="one line for the reader"),
}


def loads_yaml(text: str, source: str = "<string>") -> dict:
    """Parse a YAML document that must be a mapping; errors name the source and the line."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{source}{where}: not valid YAML ({problem})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a study must be a YAML mapping, got {type(data).__name__}")
    return data


def load_yaml(path: str | Path) -> dict:
    """Read a YAML study file (a mapping)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"study file {str(path)!r} cannot be read: {exc.strerror}") from None
    return loads_yaml(text, source=path.name)


def _plain(obj: Any) -> Any:
    """numpy scalars/arrays and tuples -> plain Python, so that safe_dump accepts them."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if hasattr(obj, "tolist"):
        return obj.tolist()
    return obj


def dump_yaml(data: Mapping, path: str | Path | None = None) -> str:
    """Write ``data`` as YAML (key order kept) to ``path`` if given; return the text."""
    text = yaml.safe_dump(_plain(data), sort_keys=False, default_flow_style=None, width=100)
    if path is not None:
        Path(path).write_text(text, encoding="utf-8")
    return text


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"a.b=value"`` -> ``(["a", "b"], value)``, the value parsed as YAML (so lists work)."""
    if "=" not in item:
        raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
    key, text = item.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set key must be a dotted name like mission.steps, got {key!r}")
    try:
        value = yaml.safe_load(text) if text.strip() else None
    except yaml.YAMLError:
        raise ConfigError(f"--set {key}: value {text!r} is not valid YAML") from None
    return key.split("."), value


def flat_keys(schema: Mapping, prefix: str = "") -> list[str]:
    """All dotted keys of a schema or a defaults tree (sections and leaves; renamed keys left out)."""
    out = []
    for k, v in schema.items():
        if isinstance(v, Renamed):
            continue
        dotted = f"{prefix}{k}"
        out.append(dotted)
        if _is_section(v):
            out.extend(flat_keys(v, dotted + "."))
    return out


def _suggest(key: str, dotted: str, section: Mapping, all_keys: list[str]) -> str:
    node = section.get(key)
    if isinstance(node, Renamed):
        return f" (renamed); did you mean {node.new!r}?"
    candidates = [k for k, v in section.items() if not isinstance(v, Renamed)]
    close = difflib.get_close_matches(key, candidates, n=1, cutoff=0.5)
    if close:
        parent = dotted.rsplit(".", 1)[0] + "." if "." in dotted else ""
        return f"; did you mean {parent + close[0]!r}?"
    close = difflib.get_close_matches(dotted, all_keys, n=1, cutoff=0.6)
    if close:
        return f"; did you mean {close[0]!r}?"
    return ""


def _type_name(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a mapping", type(None): "null"}.get(type(value), type(value).__name__)


#: ``Field.type`` -> (whether a value is of it, its name in messages); a bool is neither a number
#: nor an integer.
_TYPE_RULES: dict[type, tuple[Callable[[Any], bool], str]] = {
    float: (lambda v: isinstance(v, (int, float)) and not isinstance(v, bool), "a number"),
    int: (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    str: (lambda v: isinstance(v, str), "a string"),
    list: (lambda v: isinstance(v, (list, tuple)), "a list"),
    dict: (lambda v: isinstance(v, Mapping), "a mapping"),
}


def _coerce_type(kind: type | None, value: Any, dotted: str) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{dotted} must be true or false, got {value!r}")
        return value
    if kind not in _TYPE_RULES:
        return value
    accepts, name = _TYPE_RULES[kind]
    if not accepts(value):
        raise ConfigError(f"{dotted} must be {name}, got {value!r} ({_type_name(value)})")
    if kind is float:
        return float(value)
    return list(value) if kind is list else value


def _merge(schema: Mapping, user: Mapping, prefix: str, all_keys: list[str]) -> dict:
    out = defaults_of(schema)
    for key, value in user.items():
        key = str(key)
        dotted = f"{prefix}{key}"
        node = schema.get(key)
        if key not in schema or isinstance(node, Renamed):
            raise ConfigError(f"unknown key {dotted!r}" + _suggest(key, dotted, schema, all_keys))
        if _is_section(node):
            if not isinstance(value, Mapping):
                raise _not_a_section(node, dotted, value)
            out[key] = _merge(node, value, dotted + ".", all_keys)
        else:
            out[key] = _as_field(node).coerce(value, dotted)
    return out


def _nest(keys: list[str], value: Any) -> dict:
    out: dict = {keys[-1]: value}
    for k in reversed(keys[:-1]):
        out = {k: out}
    return out


def _deep_update(base: dict, new: Mapping) -> dict:
    out = dict(base)
    for k, v in new.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict) and v:
            out[k] = _deep_update(out[k], v)
        else:
            out[k] = v
    return out


def resolve(defaults: Mapping, user: Mapping | None = None, overrides: Iterable[str] = ()) -> dict:
    """The study's configuration: the schema's defaults updated by ``user``, then by ``--set``.

    Parameters
    ----------
    defaults : mapping
        The experiment's schema (nested sections of :class:`Field`), or a plain tree of default
        values (each value ``v`` read as ``Field(v)``: its type only).
    user : mapping, optional
        The study file's content.
    overrides : iterable of str
        ``"dotted.key=value"`` items; values are parsed as YAML.

    Returns
    -------
    dict
        A new nested dict; the inputs are not changed.

    Raises
    ------
    ConfigError
        On an unknown key (with the closest valid key, or a renamed key's new name, suggested) or
        a value of the wrong type. Ranges and choices are :func:`validate_config`'s.
    """
    schema = {**COMMON_KEYS, **dict(defaults)}
    all_keys = flat_keys(schema)
    merged_user: dict = dict(user or {})
    for item in overrides:
        keys, value = parse_override(item)
        merged_user = _deep_update(merged_user, _nest(keys, value))
    return _merge(schema, merged_user, "", all_keys)


def get(cfg: Mapping, dotted: str) -> Any:
    """``get(cfg, "plume.truth.Dxx")``: a value by dotted key (ConfigError if absent)."""
    node: Any = cfg
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise ConfigError(f"configuration has no key {dotted!r}")
        node = node[part]
    return node
