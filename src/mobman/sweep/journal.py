"""A sweep folder's journal: ``sweep.json`` (the specification) and ``runs.jsonl`` (one line per
finished run, appended as runs finish, so an interrupted sweep resumes and redoes nothing)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mobman._io import atomic_write_text

__all__ = ["json_default", "claim_folder", "read_rows", "Journal"]


def json_default(x: Any) -> Any:
    """``json.dumps``'s ``default``: numpy scalars and arrays as Python values, anything else as text."""
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def claim_folder(out: Path, header: Mapping[str, Any]) -> None:
    """Write ``out/sweep.json``, or check that the one there is the same sweep (same "digest").

    Raises
    ------
    ValueError
        The folder holds another sweep, or a sweep.json that is not one.
    """
    spec_path = out / "sweep.json"
    if spec_path.exists():
        try:
            old = json.loads(spec_path.read_text())
        except json.JSONDecodeError:
            raise ValueError(f"out: {spec_path} is not a sweep specification; use another --out") from None
        if old.get("digest") != header["digest"]:
            raise ValueError(f"out: {out} holds a different sweep ({old.get('spec', {}).get('scenario')!r}, "
                             f"{old.get('n_runs')} runs); use another --out or remove it")
    else:
        atomic_write_text(spec_path, json.dumps(dict(header), indent=2, default=json_default))


def read_rows(path: Path) -> dict[int, dict]:
    """The finished runs of a journal, run -> row; a line cut by an interruption is dropped,
    and the file truncated before it."""
    rows: dict[int, dict] = {}
    if not path.exists():
        return rows
    good = 0
    with open(path, "rb") as fh:
        data = fh.read()
    for line in data.split(b"\n"):
        if not line.strip():
            good += len(line) + 1
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:   # a line cut by an interruption: drop it and what follows
            break
        rows[int(row["run"])] = row
        good += len(line) + 1
    if good < len(data):
        with open(path, "r+b") as fh:
            fh.truncate(min(good, len(data)))
    return rows


class Journal:
    """``runs.jsonl`` open for appending: ``with Journal(path) as j: j.write(row)``; every row is
    flushed as written, and the file synced when the block ends, however it ends."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._fh = None

    def __enter__(self) -> "Journal":
        self._fh = open(self.path, "a", encoding="utf-8")
        return self

    def write(self, row: Mapping[str, Any]) -> None:
        """Append one finished run."""
        self._fh.write(json.dumps(row, default=json_default) + "\n")
        self._fh.flush()

    def __exit__(self, *exc: Any) -> None:
        try:
            os.fsync(self._fh.fileno())
        finally:
            self._fh.close()
