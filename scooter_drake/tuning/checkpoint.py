"""Append-only evaluation log, checkpointed objective and the batch evaluator of the solvers.

Log format (JSON Lines, one evaluation a line, written in the order evaluations finish)::

    {"x": [0.1, 2.5], "x_hex": ["0x1.999999999999ap-4", "0x1.4000000000000p+1"],
     "cost": 0.73, "cost_hex": "0x1.75c28f5c28f5cp-1", "wall_time_s": 0.104,
     "worker": "host:1234", "timestamp": 1760000000.123, "tag": "ga-ps seed=0"}

``x_hex`` / ``cost_hex`` (``float.hex``) are the exact values; ``x`` / ``cost`` (``repr``, also
exact in Python) are for reading. Each line is flushed and ``fsync``-ed before the evaluation
counts as done, so a killed run loses at most the evaluations in flight. On opening, a truncated
last line (no newline: the process died mid-write) is dropped and cut from the file; a malformed
line elsewhere raises ``ValueError``.

A resumed run answers every ``x`` already in the log (exact match of all bits) from the log
without calling the objective; a solver driven by the same seed replays the same sequence of
points (the cached costs are bit-identical), so it walks through the cache and continues where
the killed run stopped.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from scooter_drake.executors import Executor, SerialExecutor, timed_call, worker_id

__all__ = [
    "EvaluationLog",
    "EvaluationRecord",
    "CheckpointedObjective",
    "BatchEvaluator",
    "claim_log",
    "x_key",
]

Key = tuple[str, ...]


def x_key(x: Any) -> Key:
    """Exact cache key of a point: the ``float.hex`` of each entry."""
    return tuple(float(v).hex() for v in np.asarray(x, dtype=float).reshape(-1))


@dataclass(frozen=True)
class EvaluationRecord:
    """One logged evaluation."""

    x: tuple[float, ...]
    cost: float
    wall_time_s: float
    worker: str
    timestamp: float
    tag: str = ""

    def to_json(self) -> str:
        return json.dumps(
            {
                "x": list(self.x),
                "x_hex": [v.hex() for v in self.x],
                "cost": self.cost,
                "cost_hex": float(self.cost).hex(),
                "wall_time_s": self.wall_time_s,
                "worker": self.worker,
                "timestamp": self.timestamp,
                "tag": self.tag,
            },
            allow_nan=True,
        )

    @classmethod
    def from_json(cls, line: str) -> EvaluationRecord:
        data = json.loads(line)
        if "x_hex" in data:
            x = tuple(float.fromhex(v) for v in data["x_hex"])
        else:
            x = tuple(float(v) for v in data["x"])
        cost = float.fromhex(data["cost_hex"]) if "cost_hex" in data else float(data["cost"])
        return cls(
            x=x,
            cost=cost,
            wall_time_s=float(data.get("wall_time_s", math.nan)),
            worker=str(data.get("worker", "")),
            timestamp=float(data.get("timestamp", math.nan)),
            tag=str(data.get("tag", "")),
        )


class EvaluationLog:
    """Append-only JSON-lines log of evaluations with an exact-match lookup.

    Parameters
    ----------
    path : str or Path
        Created (with parent folders) if missing; loaded if present.

    Attributes
    ----------
    records : list of EvaluationRecord
        Everything in the file, old and new, in file order.
    n_loaded : int
        Records read from the file on opening.
    dropped_partial_line : bool
        Whether a truncated last line was found (and removed) on opening.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.records: list[EvaluationRecord] = []
        self._index: dict[Key, EvaluationRecord] = {}
        self.dropped_partial_line = False
        self._lock = threading.Lock()
        self._load()
        self.n_loaded = len(self.records)
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115

    def _load(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        good_end = data.rfind(b"\n") + 1  # bytes up to and including the last newline
        tail = data[good_end:]
        if tail.strip():
            # A line without its newline: the writer died mid-line. Try it; drop it if broken.
            try:
                EvaluationRecord.from_json(tail.decode("utf-8"))
            except (ValueError, KeyError, UnicodeDecodeError):
                self.dropped_partial_line = True
            else:
                data = data + b"\n"
                good_end = len(data)
                with open(self.path, "ab") as f:
                    f.write(b"\n")
                    f.flush()
                    os.fsync(f.fileno())
        if good_end < len(data) or self.dropped_partial_line:
            with open(self.path, "r+b") as f:
                f.truncate(good_end)
                f.flush()
                os.fsync(f.fileno())
        try:
            text = data[:good_end].decode("utf-8")
        except UnicodeDecodeError as err:
            raise ValueError(f"{self.path}: not UTF-8 text (byte {err.start}): not a log") from None
        for number, raw in enumerate(text.splitlines(), start=1):
            if not raw.strip():
                continue
            try:
                record = EvaluationRecord.from_json(raw)
            except (ValueError, KeyError) as err:
                raise ValueError(
                    f"{self.path}:{number}: malformed evaluation record: {err}"
                ) from None
            self._add(record)

    def _add(self, record: EvaluationRecord) -> None:
        self.records.append(record)
        self._index.setdefault(x_key(record.x), record)

    def __len__(self) -> int:
        return len(self.records)

    def __contains__(self, x: Any) -> bool:
        return x_key(x) in self._index

    def lookup(self, x: Any) -> EvaluationRecord | None:
        """The first logged evaluation of exactly ``x``, or ``None``."""
        return self._index.get(x_key(x))

    def append(
        self,
        x: Any,
        cost: float,
        wall_time_s: float = math.nan,
        worker: str = "",
        tag: str = "",
    ) -> EvaluationRecord:
        """Write one evaluation (flushed and fsync-ed) and index it."""
        record = EvaluationRecord(
            x=tuple(float(v) for v in np.asarray(x, dtype=float).reshape(-1)),
            cost=float(cost),
            wall_time_s=float(wall_time_s),
            worker=worker,
            timestamp=time.time(),
            tag=tag,
        )
        with self._lock:
            if self._file is None:
                raise RuntimeError(f"evaluation log {self.path} is closed")
            self._file.write(record.to_json() + "\n")
            self._file.flush()
            os.fsync(self._file.fileno())
            self._add(record)
        return record

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None

    def __enter__(self) -> EvaluationLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


class CheckpointedObjective:
    """Serial objective wrapper: answers logged points from the log, logs new ones.

    Parameters
    ----------
    objective : callable
        ``x -> float``.
    path : str or Path
        Evaluation log (see :class:`EvaluationLog`).
    tag : str
        Stored with every new record.

    Attributes
    ----------
    n_calls, n_hits : int
        Calls answered in total and from the log.
    """

    def __init__(self, objective: Callable[[np.ndarray], float], path: str | Path, tag: str = ""):
        self.objective = objective
        self.log = EvaluationLog(path)
        self.tag = tag
        self.n_calls = 0
        self.n_hits = 0

    def __call__(self, x: Any) -> float:
        x = np.asarray(x, dtype=float).reshape(-1)
        self.n_calls += 1
        record = self.log.lookup(x)
        if record is not None:
            self.n_hits += 1
            return record.cost
        t0 = time.perf_counter()
        cost = float(self.objective(x))
        self.log.append(x, cost, time.perf_counter() - t0, worker_id(), self.tag)
        return cost

    def close(self) -> None:
        self.log.close()

    def __enter__(self) -> CheckpointedObjective:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def claim_log(path: str | Path, fingerprint: str) -> Path:
    """Tie the evaluation log ``path`` to one problem: its ``fingerprint`` is kept beside it in
    ``<path stem>.problem``. A log written for another problem raises ``ValueError`` (its costs
    would be wrong here); a log without a fingerprint file (an older run) is claimed as is.
    Returns the fingerprint file."""
    from scooter_drake.io import atomic_write

    path = Path(path)
    if path.exists():
        EvaluationLog(path).close()  # a malformed log fails here, before any simulation
    marker = path.with_suffix(".problem")
    if marker.is_file():
        found = marker.read_text(encoding="utf-8", errors="replace").strip()
        if found != fingerprint and path.exists() and path.stat().st_size > 0:
            raise ValueError(
                f"{path} holds the evaluations of another tuning problem (fingerprint {found}, "
                f"this one {fingerprint}: other data, model, parameters or signals); delete it "
                "or choose another --out"
            )
        if found == fingerprint:
            return marker
    with atomic_write(marker) as handle:
        handle.write(fingerprint + "\n")
    return marker


@dataclass
class _HistoryRow:
    x: np.ndarray
    cost: float
    cached: bool
    stage: str
    wall_time_s: float
    worker: str


@dataclass
class BatchEvaluator:
    """Evaluate batches of points through an executor, with memo, checkpoint log and history.

    Every requested point is one history row (in request order). A point is computed at most
    once: repeats (within a batch, across batches, or in the checkpoint log) are answered from
    memory and flagged ``cached``. New results are logged as each one finishes.

    Parameters
    ----------
    objective : callable
        ``x -> float``, picklable if the executor runs other processes.
    executor : Executor, optional
        Default: in-process serial.
    log : EvaluationLog, optional
        Checkpoint; its records seed the memo.
    tag : str
        Stored with new log records.
    penalty : float
        Cost returned to the solver in place of a non-finite objective value (the history keeps
        the raw value).
    on_evaluation : callable, optional
        ``on_evaluation(cost, best)`` after each history row (progress bars).
    """

    objective: Callable[[np.ndarray], float]
    executor: Executor | None = None
    log: EvaluationLog | None = None
    tag: str = ""
    penalty: float = 1e12
    on_evaluation: Callable[[float, float], None] | None = None
    history: list[_HistoryRow] = field(default_factory=list)
    n_objective_calls: int = 0
    best_cost: float = math.inf
    best_x: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.executor is None:
            self.executor = SerialExecutor()
        self._memo: dict[Key, tuple[float, float, str]] = {}
        self._prefetched: set[Key] = set()  # computed ahead, not yet asked for
        if self.log is not None:
            for record in self.log.records:
                self._memo.setdefault(x_key(record.x), (record.cost, record.wall_time_s, ""))

    def _solver_cost(self, cost: float) -> float:
        return cost if math.isfinite(cost) else float(self.penalty)

    def __call__(self, x: Any) -> float:
        """One point (serial solvers, e.g. Drake's cost callback)."""
        return float(self.evaluate(np.asarray(x, dtype=float).reshape(1, -1))[0])

    def _compute(self, X: np.ndarray, keys: list) -> None:
        """Compute the rows of ``X`` not in the memo (each once), in parallel, into the memo."""
        pending: dict[Key, int] = {}
        for i, k in enumerate(keys):
            if k not in self._memo and k not in pending:
                pending[k] = i
        order = list(pending.items())
        if not order:
            return
        fn = partial(timed_call, self.objective)
        xs = [X[i].copy() for _, i in order]
        for j, result in self.executor.map_as_completed(fn, xs):
            key, i = order[j]
            cost = float(result.value)
            self.n_objective_calls += 1
            if self.log is not None:
                self.log.append(X[i], cost, result.wall_time_s, result.worker, self.tag)
            self._memo[key] = (cost, result.wall_time_s, result.worker)

    def prefetch(self, X: Any) -> None:
        """Compute the rows of ``X`` now, in one parallel batch, for a solver that will ask for
        some of them one at a time (the pattern search's two directions along a coordinate).
        No history row: a point counts as evaluated when the solver asks for it (the checkpoint
        log holds every computed point, so a resumed run answers it from there). Computed only
        with a parallel executor (serially, the look-ahead would only add evaluations)."""
        if self.executor.workers < 2:
            return
        X = np.atleast_2d(np.asarray(X, dtype=float))
        keys = [x_key(x) for x in X]
        self._prefetched.update(k for k in keys if k not in self._memo)
        self._compute(X, keys)

    @property
    def n_speculative(self) -> int:
        """Points computed by :meth:`prefetch` that the solver has not asked for (yet)."""
        return len(self._prefetched)

    def evaluate(self, X: Any, stage: str = "") -> np.ndarray:
        """Costs of the rows of ``X`` (shape ``(m, n)``, physical units), non-finite -> penalty."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        keys = [x_key(x) for x in X]
        # a prefetched point is the solver's own evaluation the first time it asks for it
        hit = [k in self._memo and k not in self._prefetched for k in keys]
        self._compute(X, keys)
        self._prefetched.difference_update(keys)
        out = np.empty(len(X))
        first_seen: set[Key] = set()
        for i, k in enumerate(keys):
            cost, wall, worker = self._memo[k]
            cached = hit[i] or k in first_seen
            first_seen.add(k)
            self.history.append(
                _HistoryRow(
                    x=X[i].copy(),
                    cost=cost,
                    cached=cached,
                    stage=stage,
                    wall_time_s=wall if not cached else 0.0,
                    worker=worker if not cached else "",
                )
            )
            if cost < self.best_cost:
                self.best_cost = cost
                self.best_x = X[i].copy()
            if self.on_evaluation is not None:
                self.on_evaluation(cost, self.best_cost)
            out[i] = self._solver_cost(cost)
        return out

    @property
    def n_evaluations(self) -> int:
        """Points requested by the solver (history rows)."""
        return len(self.history)

    @property
    def n_cached(self) -> int:
        return sum(row.cached for row in self.history)

    def history_frame(self, names: Sequence[str]):
        """History as a DataFrame: ``evaluation, stage, cost, best_so_far, cached, wall_time_s,
        worker`` and one column per parameter name."""
        import pandas as pd

        costs = np.array([row.cost for row in self.history], dtype=float)
        finite = np.where(np.isnan(costs), np.inf, costs)
        best = np.minimum.accumulate(finite) if len(costs) else costs
        data: dict[str, Any] = {
            "evaluation": np.arange(len(self.history), dtype=int),
            "stage": [row.stage for row in self.history],
            "cost": costs,
            "best_so_far": best,
            "cached": np.array([row.cached for row in self.history], dtype=bool),
            "wall_time_s": [row.wall_time_s for row in self.history],
            "worker": [row.worker for row in self.history],
        }
        X = np.array([row.x for row in self.history]) if self.history else np.empty((0, len(names)))
        for j, name in enumerate(names):
            data[name] = X[:, j]
        return pd.DataFrame(data)
