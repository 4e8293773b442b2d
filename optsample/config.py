"""Study configuration: YAML in and out, strict keys, typed defaults, dotted overrides.

This is the only module of optsample that imports ``yaml``. A study's configuration is a nested dict
resolved against the experiment's defaults (:func:`resolve`): every key must exist in the defaults
(an unknown key is an error that suggests the closest valid one), and every value must have the type
of its default. The experiment then checks the meaning of the values (``validate``).

Type rules, by the type of the default value:

* ``float``: an int or a float (a bool is refused); stored as float;
* ``int``: an int (a bool, or a float, is refused);
* ``bool``, ``str``: exactly that type;
* ``list``: any list (the experiment checks its entries);
* ``dict`` with keys: a nested section, resolved recursively;
* an empty ``dict``: a free-form mapping, taken as given;
* ``None``: anything.
"""

from __future__ import annotations

import copy
import difflib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from optsample.errors import ConfigError

__all__ = ["load_yaml", "loads_yaml", "dump_yaml", "parse_override", "resolve", "get", "flat_keys"]

#: Keys every study may have on top of its experiment's defaults.
COMMON_KEYS = {"kind": None, "name": None, "description": ""}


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


def flat_keys(defaults: Mapping, prefix: str = "") -> list[str]:
    """All dotted keys of a defaults tree (sections and leaves)."""
    out = []
    for k, v in defaults.items():
        dotted = f"{prefix}{k}"
        out.append(dotted)
        if isinstance(v, dict) and v:
            out.extend(flat_keys(v, dotted + "."))
    return out


def _suggest(key: str, dotted: str, candidates: Iterable[str], all_keys: list[str]) -> str:
    close = difflib.get_close_matches(key, list(candidates), n=1, cutoff=0.5)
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


def _coerce(default: Any, value: Any, dotted: str) -> Any:
    if default is None:
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{dotted} must be true or false, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{dotted} must be a number, got {value!r} ({_type_name(value)})")
        return float(value)
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{dotted} must be an integer, got {value!r} ({_type_name(value)})")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{dotted} must be a string, got {value!r} ({_type_name(value)})")
        return value
    if isinstance(default, (list, tuple)):
        if not isinstance(value, list):
            raise ConfigError(f"{dotted} must be a list, got {value!r} ({_type_name(value)})")
        return value
    if isinstance(default, dict):
        if not isinstance(value, dict):
            raise ConfigError(f"{dotted} must be a mapping, got {value!r} ({_type_name(value)})")
        return value
    return value


def _merge(defaults: dict, user: Mapping, prefix: str, all_keys: list[str]) -> dict:
    out = copy.deepcopy(defaults)
    for key, value in user.items():
        key = str(key)
        dotted = f"{prefix}{key}"
        if key not in defaults:
            raise ConfigError(f"unknown key {dotted!r}" + _suggest(key, dotted, defaults, all_keys))
        default = defaults[key]
        if isinstance(default, dict) and default:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{dotted} must be a mapping, got {value!r} ({_type_name(value)})")
            out[key] = _merge(default, value, dotted + ".", all_keys)
        else:
            out[key] = _coerce(default, value, dotted)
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
    """The study's configuration: ``defaults`` updated by ``user`` and then by ``--set`` overrides.

    Parameters
    ----------
    defaults : mapping
        The experiment's full schema with default values (see the module docstring for types).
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
        On an unknown key (with the closest valid key suggested) or a value of the wrong type.
    """
    schema = {**COMMON_KEYS, **copy.deepcopy(dict(defaults))}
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
