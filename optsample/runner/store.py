"""The on-disk record of a study's runs: ``DIR/runs.jsonl`` and ``DIR/runs/<id>.json`` + ``.npz``.

Every finished run (ok or failed) is one JSON line of ``runs.jsonl``, appended as soon as it
finishes: its ``key`` (identity in the study; ``id`` is its hash, :func:`run_id`), the study's
:func:`config_hash`, ``status``, the record's plain fields, and ``blob``, the record as data only
(JSON and ``.npz``, :func:`encode_record` / :func:`decode_record`, :data:`RECORD_TYPES`), from
which a resume rebuilds it; nothing read back can run code. A partial last line (a study killed
mid-write) is dropped on reopening; the last line of an id wins. The line format:
``docs/runner.md``, "The run record".
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
from collections.abc import Mapping
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from optsample.errors import ConfigError
from optsample.estimation.result import Estimate
from optsample.recorder import FitRecord, MissionLog

__all__ = ["RunStore", "read_entries", "config_hash", "run_id", "canonical_json", "to_jsonable",
           "encode_record", "decode_record", "RECORD_TYPES", "RUNS_FILE", "BLOB_DIR"]

RUNS_FILE = "runs.jsonl"
BLOB_DIR = "runs"

#: The dataclasses a stored record may hold, by the tag written for them (their fields are stored
#: one by one and the class rebuilt from this table: a file never names code to run).
RECORD_TYPES: dict[str, type] = {"MissionLog": MissionLog, "FitRecord": FitRecord,
                                 "Estimate": Estimate}
_TAG = {cls: name for name, cls in RECORD_TYPES.items()}


def to_jsonable(obj: Any) -> Any:
    """Plain JSON types from numpy arrays/scalars, dataclasses, tuples and paths.

    Non-finite floats become ``None`` (JSON has no NaN or infinity); readers treat ``None`` as
    "not available".
    """
    if is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def encode_record(record: Any) -> tuple[Any, dict[str, np.ndarray]]:
    """``(tree, arrays)``: a record as a JSON tree and the arrays it refers to (``{"__array__":
    name}``); tuples are ``{"__tuple__": [...]}``, the :data:`RECORD_TYPES` ``{"__record__": tag,
    "fields": {...}}``, numpy scalars plain numbers.

    Raises
    ------
    TypeError
        For a value of any other type (or a dict with a key that is not a string).
    """
    arrays: dict[str, np.ndarray] = {}

    def enc(v: Any) -> Any:
        if v is None or isinstance(v, (bool, int, float, str)):
            return v
        if isinstance(v, np.generic):
            return v.item()
        if isinstance(v, np.ndarray):
            if v.dtype.hasobject:
                raise TypeError("an object array is not data")
            name = f"a{len(arrays)}"
            arrays[name] = v
            return {"__array__": name}
        if isinstance(v, tuple):
            return {"__tuple__": [enc(x) for x in v]}
        if isinstance(v, list):
            return [enc(x) for x in v]
        if isinstance(v, dict):
            if not all(isinstance(k, str) and not k.startswith("__") for k in v):
                raise TypeError("a record's dict keys must be strings (not starting with '__')")
            return {k: enc(x) for k, x in v.items()}
        tag = _TAG.get(type(v))
        if tag is None:
            raise TypeError(f"a record may not hold a {type(v).__name__}")
        return {"__record__": tag, "fields": {f.name: enc(getattr(v, f.name)) for f in fields(v)}}

    return enc(record), arrays


def decode_record(tree: Any, arrays: Mapping[str, np.ndarray]) -> Any:
    """The record :func:`encode_record` wrote, rebuilt from its tree and arrays."""
    if isinstance(tree, list):
        return [decode_record(x, arrays) for x in tree]
    if not isinstance(tree, dict):
        return tree
    if "__array__" in tree:
        return arrays[tree["__array__"]]
    if "__tuple__" in tree:
        return tuple(decode_record(x, arrays) for x in tree["__tuple__"])
    if "__record__" in tree:
        cls = RECORD_TYPES[tree["__record__"]]
        return cls(**{k: decode_record(x, arrays) for k, x in tree["fields"].items()})
    return {k: decode_record(x, arrays) for k, x in tree.items()}


def canonical_json(obj: Any) -> str:
    """JSON text of ``obj`` (numpy and tuples made plain) with sorted keys and no spaces: equal
    inputs give equal text, whichever process made them."""
    return json.dumps(to_jsonable(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def _digest(text: str, n: int = 16) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:n]


def config_hash(config: Any) -> str:
    """16 hex digits identifying a resolved study configuration (a nested dict)."""
    return _digest(canonical_json(config))


def run_id(key: dict) -> str:
    """16 hex digits identifying a run inside its study, from its key dict."""
    return _digest(canonical_json(key))


def _plain_fields(record: Any) -> Any:
    """The record's fields that read well as JSON: no ``_private`` keys, no arrays, no logs, no
    field that JSON cannot hold."""
    if not isinstance(record, dict):
        return None
    plain = {}
    for k, v in record.items():
        if str(k).startswith("_") or isinstance(v, np.ndarray) or (
                is_dataclass(v) and not isinstance(v, type)):
            continue
        try:
            value = to_jsonable(v)
            json.dumps(value, allow_nan=False)
        except (TypeError, ValueError):  # an exotic value: the blob still has everything
            continue
        plain[str(k)] = value
    return plain


def read_entries(path: str | Path, *, repair: bool = False) -> dict[str, dict]:
    """The last entry of every id in a ``runs.jsonl`` ({} without the file). A partial last line
    (a study killed while writing it) is skipped, and with ``repair`` cut off the file so that
    the next line starts on a line of its own."""
    path = Path(path)
    if not path.exists():
        return {}
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if repair and end < len(data):
        with open(path, "r+b") as fh:
            fh.truncate(end)
    entries: dict[str, dict] = {}
    for line in data[:end].decode("utf-8", errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(entry, dict) and "id" in entry:
            entries[str(entry["id"])] = entry
    return entries


class RunStore:
    """The runs of one study folder.

    Parameters
    ----------
    out : path
        The study's output folder (created if missing).
    config_hash : str
        :func:`config_hash` of the study's resolved configuration.
    resume : bool
        Keep the runs already recorded (refusing a folder made with another configuration);
        otherwise start a new record (the folder's previous ``runs.jsonl`` and blobs are removed).

    Raises
    ------
    ConfigError
        With ``resume``, when the folder's runs were made with another configuration.
    """

    def __init__(self, out: str | Path, config_hash: str, *, resume: bool = False) -> None:
        self.out = Path(out)
        self.config_hash = str(config_hash)
        self.path = self.out / RUNS_FILE
        self.blob_dir = self.out / BLOB_DIR
        #: the failed runs recorded in this session: ``{"id", "key", "error"}``
        self.failed: list[dict] = []
        #: how many runs were reloaded instead of run
        self.n_reused = 0
        self.out.mkdir(parents=True, exist_ok=True)
        self._entries: dict[str, dict] = {}
        if resume:
            self._entries = self._read()
            other = sorted({e.get("config_hash") for e in self._entries.values()} - {self.config_hash},
                           key=str)
            if other:
                raise ConfigError(
                    f"--resume: {str(self.out)!r} holds runs of another configuration (config hash "
                    f"{other[0]}, this study's {self.config_hash}); use another --out or drop --resume")
        else:
            if self.path.exists():
                self.path.unlink()
            if self.blob_dir.is_dir():  # only the files this module wrote
                for pattern in ("*.json", "*.npz", "*.tmp"):
                    for f in self.blob_dir.glob(pattern):
                        f.unlink()
        self.blob_dir.mkdir(exist_ok=True)

    # ------------------------------------------------------------------------------- reading
    def _read(self) -> dict[str, dict]:
        return read_entries(self.path, repair=True)

    def finished(self, rid: str) -> bool:
        """Whether run ``rid`` finished ok in this folder (and its record's files are there)."""
        e = self._entries.get(rid)
        blob = str(e.get("blob")) if e else ""
        return bool(e and e.get("status") == "ok" and blob.endswith(".json")
                    and (self.out / blob).is_file() and (self.out / blob).with_suffix(".npz").is_file())

    def load(self, rid: str) -> Any:
        """The record of a finished run, rebuilt from its JSON tree and its arrays."""
        blob = self.out / str(self._entries[rid]["blob"])
        tree = json.loads(blob.read_text(encoding="utf-8"))
        with np.load(blob.with_suffix(".npz"), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        self.n_reused += 1
        return decode_record(tree, arrays)

    def entries(self) -> list[dict]:
        """Every recorded run (the last line of each id), in the order of the file."""
        return list(self._entries.values())

    # ------------------------------------------------------------------------------- writing
    def _append(self, entry: dict) -> None:
        line = json.dumps(entry, sort_keys=True, allow_nan=False) + "\n"
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(line)
            fh.flush()
        self._entries[entry["id"]] = entry

    @staticmethod
    def _now() -> str:
        return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")

    def add_ok(self, rid: str, key: dict, record: Any, wall_time_s: float) -> None:
        """Record a finished run: its arrays and tree first, then its line."""
        blob: str | None = f"{BLOB_DIR}/{rid}.json"
        try:
            tree, arrays = encode_record(record)
        except TypeError:  # a record that is not data is kept in memory only: a resume reruns it
            blob = None
        else:
            path = self.out / blob
            tmp = path.with_suffix(".npz.tmp")
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
            os.replace(tmp, path.with_suffix(".npz"))
            tmp = path.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(tree, allow_nan=True), encoding="utf-8")
            os.replace(tmp, path)
        self._append({"id": rid, "key": to_jsonable(key), "config_hash": self.config_hash,
                      "status": "ok", "error": None, "blob": blob,
                      "record": _plain_fields(record), "wall_time_s": float(wall_time_s),
                      "finished": self._now()})

    def add_failed(self, rid: str, key: dict, error: str, traceback: str | None,
                   wall_time_s: float) -> None:
        """Record a failed run (its one-line error and the traceback)."""
        for suffix in (".json", ".npz"):  # a stale record of an earlier, ok try must not be reloaded
            (self.out / BLOB_DIR / f"{rid}{suffix}").unlink(missing_ok=True)
        self._append({"id": rid, "key": to_jsonable(key), "config_hash": self.config_hash,
                      "status": "failed", "error": error, "traceback": traceback, "blob": None,
                      "record": None, "wall_time_s": float(wall_time_s), "finished": self._now()})
        self.failed.append({"id": rid, "key": to_jsonable(key), "error": error})
