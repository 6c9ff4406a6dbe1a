"""Evaluation log and checkpointed runs: exact replay, truncated last line, SIGKILL and resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from scooter_drake.tuning.checkpoint import (
    BatchEvaluator,
    CheckpointedObjective,
    EvaluationLog,
    x_key,
)


def bowl(x):
    x = np.asarray(x, dtype=float)
    return float(np.sum((x - 0.3) ** 2))


def test_log_round_trips_exact_floats(tmp_path):
    path = tmp_path / "log.jsonl"
    x = np.array([0.1, 1.0 / 3.0, -2.5e-300, 123456.789])
    with EvaluationLog(path) as log:
        log.append(x, 1.0 / 7.0, 0.25, "w:1", tag="t")
        log.append(x + 1.0, float("inf"), 0.25, "w:1")
    with EvaluationLog(path) as log:
        assert log.n_loaded == 2 and not log.dropped_partial_line
        record = log.lookup(x.copy())
        assert record.cost == 1.0 / 7.0 and record.tag == "t" and record.worker == "w:1"
        assert np.array_equal(record.x, x)
        assert log.lookup(x + 1.0).cost == float("inf")
        assert log.lookup(np.nextafter(x, 1.0)) is None  # exact match only
    line = json.loads(path.read_text().splitlines()[0])
    assert [float.fromhex(h) for h in line["x_hex"]] == list(x)
    assert {"x", "cost", "wall_time_s", "worker", "timestamp"} <= set(line)


def test_truncated_last_line_is_dropped_and_the_log_stays_appendable(tmp_path):
    path = tmp_path / "log.jsonl"
    with EvaluationLog(path) as log:
        log.append([1.0, 2.0], 3.0)
        log.append([2.0, 2.0], 4.0)
    full = path.read_bytes()
    path.write_bytes(full + full.splitlines(keepends=True)[0][:25])  # killed mid-write
    with EvaluationLog(path) as log:
        assert log.dropped_partial_line and log.n_loaded == 2
        log.append([5.0, 5.0], 6.0)
    with EvaluationLog(path) as log:
        assert [r.cost for r in log.records] == [3.0, 4.0, 6.0]
    path.write_bytes(path.read_bytes()[:-1])  # complete record, newline lost
    with EvaluationLog(path) as log:
        assert len(log) == 3 and not log.dropped_partial_line
        log.append([7.0, 7.0], 8.0)
    assert len(EvaluationLog(path).records) == 4
    path.write_text('{"x": [1.0]}\n' + path.read_text())
    with pytest.raises(ValueError, match=r"log.jsonl:1: malformed"):
        EvaluationLog(path)


def test_checkpointed_objective_answers_from_the_log(tmp_path):
    path = tmp_path / "log.jsonl"
    calls = []

    def counted(x):
        calls.append(x_key(x))
        return bowl(x)

    with CheckpointedObjective(counted, path) as f:
        first = [f(np.array([v, 0.0])) for v in (0.0, 0.5, 0.0)]
        assert f.n_hits == 1 and len(calls) == 2
    with CheckpointedObjective(counted, path) as f:
        again = [f(np.array([v, 0.0])) for v in (0.0, 0.5, 0.7)]
        assert f.n_hits == 2
    assert again[:2] == first[:2] and len(calls) == 3


def test_batch_evaluator_dedupes_and_records_history(tmp_path):
    log = EvaluationLog(tmp_path / "log.jsonl")
    ev = BatchEvaluator(bowl, log=log, penalty=99.0)
    X = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    costs = ev.evaluate(X, stage="s")
    assert costs[0] == costs[2] == bowl(X[0]) and costs[1] == bowl(X[1])
    ev.evaluate(X[:1])
    assert ev.n_objective_calls == 2 and ev.n_evaluations == 4 and ev.n_cached == 2
    assert len(log) == 2
    frame = ev.history_frame(["a", "b"])
    assert list(frame["cached"]) == [False, False, True, True]
    assert list(frame["best_so_far"]) == [bowl(X[0])] * 4
    assert list(frame.columns[-2:]) == ["a", "b"]
    nan_ev = BatchEvaluator(lambda x: float("nan"), penalty=99.0)
    assert nan_ev.evaluate(X[:1])[0] == 99.0 and np.isnan(nan_ev.history[0].cost)


SCRIPT = textwrap.dedent(
    """
    import json, os, sys, time
    import numpy as np
    from scooter_drake.parameters import Parameter, ParameterSet
    from scooter_drake.tuning.problem import TuningProblem
    from scooter_drake.tuning.solvers import solve

    log_path, counter_path, out_path = sys.argv[1:4]
    delay = float(sys.argv[4])
    CENTRE = np.array([0.2, -0.4, 1.3])

    def objective(x):
        time.sleep(delay)
        value = float(np.sum((x - CENTRE) ** 2))
        with open(counter_path, "a") as f:  # one line per real evaluation
            f.write(json.dumps([float(v).hex() for v in x]) + "\\n")
            f.flush()
            os.fsync(f.fileno())
        return value

    params = ParameterSet([Parameter(n, n, -2.0, 2.0) for n in ("a", "b", "c")])
    OPTIONS = dict(population_size=12, max_generations=5, cost_limit=None, ps_max_iterations=8)
    result = solve(TuningProblem(params, objective), "ga-ps", seed=7, progress=False,
                   checkpoint_path=log_path, options=OPTIONS)
    with open(out_path, "w") as f:
        json.dump({"x": [v.hex() for v in result.x], "cost": result.cost.hex(),
                   "n_evaluations": result.n_evaluations, "n_cached": result.n_cached,
                   "n_objective_calls": result.n_objective_calls,
                   "loaded": result.details["checkpoint_loaded"],
                   "sequence": [[float(v).hex() for v in row]
                                for row in result.history[["a", "b", "c"]].to_numpy()]}, f)
    """
)


def _run(script: Path, args: list[str]) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    return subprocess.Popen([sys.executable, str(script), *args], env=env)


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def test_killed_run_resumes_from_the_checkpoint(tmp_path):
    script = tmp_path / "tune.py"
    script.write_text(SCRIPT)
    log, counter = tmp_path / "log.jsonl", tmp_path / "counter.txt"
    args = [str(log), str(counter), str(tmp_path / "out.json"), "0.02"]

    proc = _run(script, args)
    deadline = time.monotonic() + 60.0
    while len(_lines(log)) < 30:
        assert proc.poll() is None, "the run finished before it could be killed"
        assert time.monotonic() < deadline
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=10) == -signal.SIGKILL
    with EvaluationLog(log) as partial:
        logged_at_kill = {x_key(r.x) for r in partial.records}
    counted_at_kill = [tuple(json.loads(line)) for line in _lines(counter)]
    in_flight = set(counted_at_kill) - logged_at_kill  # computed, not yet logged
    assert len(in_flight) <= 1  # serial executor: one evaluation at a time

    resumed = _run(script, args)
    assert resumed.wait(timeout=120) == 0
    out = json.loads((tmp_path / "out.json").read_text())
    assert out["loaded"] == len(logged_at_kill) >= 30
    assert out["n_cached"] >= len(logged_at_kill)

    # no evaluation lost, none repeated except the one(s) in flight at the kill
    with EvaluationLog(log) as final:
        distinct = {x_key(r.x) for r in final.records}
        assert len(final.records) == len(distinct)
    runs = Counter(tuple(json.loads(line)) for line in _lines(counter))
    assert sum(runs.values()) == len(distinct) + len(in_flight)
    assert {k for k, n in runs.items() if n > 1} == in_flight
    assert set(runs) == distinct

    # same seed, same sequence: the resumed run equals an uninterrupted one
    ref_args = [str(tmp_path / "ref.jsonl"), str(tmp_path / "ref_counter.txt")]
    reference = _run(script, [*ref_args, str(tmp_path / "ref.json"), "0"])
    assert reference.wait(timeout=120) == 0
    ref = json.loads((tmp_path / "ref.json").read_text())
    assert ref["sequence"] == out["sequence"]
    assert (ref["x"], ref["cost"]) == (out["x"], out["cost"])
    assert ref["n_objective_calls"] == len(distinct)
