"""The resume log of a sweep: ``<out>.runs.jsonl``, one fsync-ed JSON line per finished run.

Each line holds the spec's fingerprint, the run id, its parameter values, metrics, error (empty
unless the run diverged), start (``rest`` or ``cruise``), wall time [s] and worker. A truncated
last line (a kill mid-write) is cut when the log is opened again; a log written by another spec
is refused rather than mixed in.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

__all__ = ["RunLog", "checkpoint_path"]


def checkpoint_path(out: str | Path) -> Path:
    """``<out>.runs.jsonl``: the append-only log of finished runs."""
    out = Path(out)
    return out.with_name(out.name + ".runs.jsonl")


class RunLog:
    """Append-only JSON-lines log of finished runs (one line per run, fsync-ed)."""

    def __init__(self, path: Path, fingerprint: str):
        self.path = Path(path)
        self.fingerprint = fingerprint
        self.records: dict[str, dict] = {}
        self._lock = threading.Lock()
        self._load()
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115

    def _load(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        good_end = data.rfind(b"\n") + 1
        if good_end < len(data):  # killed mid-line: cut the partial line
            with open(self.path, "r+b") as handle:
                handle.truncate(good_end)
                handle.flush()
                os.fsync(handle.fileno())
        try:
            text = data[:good_end].decode("utf-8")
        except UnicodeDecodeError as err:
            raise ValueError(
                f"{self.path}: not UTF-8 text (byte {err.start}): not a run log"
            ) from None
        for number, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
                spec = record["spec"]
                run_id = record["run_id"]
            except (ValueError, KeyError, TypeError) as err:
                raise ValueError(f"{self.path}:{number}: malformed run record: {err}") from None
            if spec != self.fingerprint:
                raise ValueError(
                    f"{self.path} was written by another sweep spec (fingerprint {spec}, this "
                    f"spec {self.fingerprint}): delete it or choose another output"
                )
            self.records.setdefault(run_id, record)

    def append(self, run: dict, result: dict) -> dict:
        """Log the ``result`` of ``run`` (flushed and fsync-ed); returns the record."""
        record = {"spec": self.fingerprint, "run_id": run["run_id"], "values": run["values"]}
        record.update(result)
        line = json.dumps(record, allow_nan=True) + "\n"
        with self._lock:
            self._file.write(line)
            self._file.flush()
            os.fsync(self._file.fileno())
            self.records.setdefault(run["run_id"], record)
        return record

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
