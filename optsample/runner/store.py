"""The on-disk record of a study's runs: ``DIR/runs.jsonl`` and ``DIR/runs/<id>.pkl``.

Every finished run (ok or failed) is one JSON line, appended and flushed as soon as the run
finishes::

    {"id": "9f2c...", "key": {"fn": "...", "strategy": "greedy", "start": [20.0, 20.0], "seed": 0},
     "config_hash": "41ab...", "status": "ok", "error": null, "blob": "runs/9f2c....pkl",
     "record": {...the record's plain fields...}, "wall_time_s": 7.1, "finished": "2026-...Z"}

``key`` is the run's identity inside its study (the function that ran it and the task fields the
experiment names: strategy, start, seed, ...); ``id`` is a hash of it. ``config_hash`` is a hash of
the study's resolved configuration: a resume into a folder whose runs were made with another
configuration is refused. The line's ``record`` is for people and tools reading the folder (plain
JSON: NaN and infinities become null, arrays and logs are left out); the record exactly as the run
returned it, MissionLog and arrays included, is pickled to ``blob`` *before* the line is written,
so a line always has its blob. A resume reloads the blobs, which is why a resumed study's results
equal an uninterrupted one's: the summaries see the same objects.

A study killed mid-write leaves at most a partial last line; it is dropped when the store is opened
again. Failed runs are recorded (``status: "failed"``, the error's one-line message and its
traceback) and run again on resume; the last line of an id wins.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import pickle
from dataclasses import is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from optsample.errors import ConfigError

__all__ = ["RunStore", "read_entries", "config_hash", "run_id", "canonical_json", "RUNS_FILE", "BLOB_DIR"]

RUNS_FILE = "runs.jsonl"
BLOB_DIR = "runs"


def canonical_json(obj: Any) -> str:
    """JSON text of ``obj`` (numpy and tuples made plain) with sorted keys and no spaces: equal
    inputs give equal text, whichever process made them."""
    from optsample.study import to_jsonable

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
    from optsample.study import to_jsonable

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
            if self.blob_dir.is_dir():  # only the blobs this module wrote
                for f in list(self.blob_dir.glob("*.pkl")) + list(self.blob_dir.glob("*.pkl.tmp")):
                    f.unlink()
        self.blob_dir.mkdir(exist_ok=True)

    # ------------------------------------------------------------------------------- reading
    def _read(self) -> dict[str, dict]:
        return read_entries(self.path, repair=True)

    def finished(self, rid: str) -> bool:
        """Whether run ``rid`` finished ok in this folder (and its blob is there)."""
        e = self._entries.get(rid)
        return bool(e and e.get("status") == "ok" and (self.out / str(e.get("blob"))).is_file())

    def load(self, rid: str) -> Any:
        """The record of a finished run, exactly as its function returned it."""
        e = self._entries[rid]
        with open(self.out / str(e["blob"]), "rb") as fh:
            record = pickle.load(fh)
        self.n_reused += 1
        return record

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
        """Record a finished run: its blob first, then its line."""
        from optsample.study import to_jsonable

        blob: str | None = f"{BLOB_DIR}/{rid}.pkl"
        tmp = self.out / f"{blob}.tmp"
        try:
            with open(tmp, "wb") as fh:
                pickle.dump(record, fh, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, self.out / blob)
        except (pickle.PicklingError, TypeError, AttributeError):
            # a record that does not pickle is kept in memory only: a resume runs it again
            tmp.unlink(missing_ok=True)
            blob = None
        self._append({"id": rid, "key": to_jsonable(key), "config_hash": self.config_hash,
                      "status": "ok", "error": None, "blob": blob,
                      "record": _plain_fields(record), "wall_time_s": float(wall_time_s),
                      "finished": self._now()})

    def add_failed(self, rid: str, key: dict, error: str, traceback: str | None,
                   wall_time_s: float) -> None:
        """Record a failed run (its one-line error and the traceback)."""
        from optsample.study import to_jsonable

        blob = self.out / BLOB_DIR / f"{rid}.pkl"
        if blob.exists():  # a stale blob of an earlier, ok try must not be reloaded
            blob.unlink()
        self._append({"id": rid, "key": to_jsonable(key), "config_hash": self.config_hash,
                      "status": "failed", "error": error, "traceback": traceback, "blob": None,
                      "record": None, "wall_time_s": float(wall_time_s), "finished": self._now()})
        self.failed.append({"id": rid, "key": to_jsonable(key), "error": error})
