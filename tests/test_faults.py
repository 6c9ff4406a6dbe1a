"""Faults in long jobs: a worker process killed mid-way (a real SIGKILL of its pid).

A killed worker costs its tasks, not the job: the process pool is started again and the tasks
without a result are run again; on a Dask LocalCluster the scheduler reschedules them and the
nanny starts a new worker. Workers that keep dying stop the job with one message, and a rerun
resumes from the checkpoint without recomputing what was finished. "No lost or duplicated
result" is checked on the logs: every point or run once, and a rerun adds nothing.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fault_tasks import marked_square, poisoned
from tiny_data import SIGNALS

from scooter_drake import executors
from scooter_drake.executors import DaskExecutor, ProcessExecutor, WorkerLostError
from scooter_drake.tuning.checkpoint import BatchEvaluator, EvaluationLog

# --------------------------------------------------------------------------------------------
# Markers of the worker tasks (tests/fault_tasks.py) and the killer


def starts(folder: Path) -> dict[int, list[int]]:
    """Index -> pids that started it."""
    found: dict[int, list[int]] = {}
    for path in folder.glob("start-*"):
        _, i, pid, _ = path.name.split("-")
        found.setdefault(int(i), []).append(int(pid))
    return found


def done(folder: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for path in folder.glob("done-*"):
        key = path.name.split("-")[1]
        counts[key] = counts.get(key, 0) + 1
    return counts


class Killer(threading.Thread):
    """SIGKILLs the worker process named by a source of pids as soon as one appears."""

    def __init__(self, find_pid, timeout_s: float = 60.0):
        super().__init__(daemon=True)
        self.find_pid, self.deadline = find_pid, time.monotonic() + timeout_s
        self.killed: int | None = None

    def run(self):
        while self.killed is None and time.monotonic() < self.deadline:
            pid = self.find_pid()
            if pid is not None and pid != os.getpid():
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    continue
                self.killed = pid
            time.sleep(0.005)


def records(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.endswith("}")]


def first_logged_worker(path: Path):
    """The pid of the worker that wrote the first record of a JSON-lines log."""

    def find():
        found = records(path)
        return int(found[0]["worker"].rsplit(":", 1)[1]) if found else None

    return find


def first_started_worker(folder: Path):
    def find():
        found = starts(folder)
        return next(iter(found.values()))[0] if found else None

    return find


# --------------------------------------------------------------------------------------------
# Executors


def test_process_pool_runs_the_tasks_of_a_killed_worker_again(tmp_path):
    tasks = [(i, str(tmp_path), 0.3) for i in range(6)]
    with ProcessExecutor(2) as pool:
        killer = Killer(first_started_worker(tmp_path))
        killer.start()
        out = list(pool.map_as_completed(marked_square, tasks))
        killer.join()
        assert pool.restarts == 1
    assert killer.killed is not None
    assert sorted(i for i, _ in out) == list(range(6))  # each result once
    assert all(value == i * i for i, (value, _) in out)
    assert all(pid != killer.killed for _, (_, pid) in out)  # nothing from the dead worker
    started = starts(tmp_path)
    killed_task = next(i for i, pids in started.items() if killer.killed in pids)
    assert len(started[killed_task]) == 2  # its task ran again, on a new worker


def test_a_chained_map_runs_the_stage_of_a_killed_worker_again(tmp_path):
    """A worker killed in a second stage: that stage runs again on a new pool, from its first
    stage's result (not run again); every task's value once, in order."""
    from fault_tasks import stage_one, stage_two

    (tmp_path / "kill").touch()
    tasks = [(i, str(tmp_path)) for i in range(4)]
    with ProcessExecutor(2) as pool:
        out = pool.map_chained(stage_one, stage_two, tasks)
        assert pool.restarts == 1
    assert (tmp_path / "killed").exists()
    assert [value for value, *_ in out] == [10 * (i + 1) for i in range(4)]


def test_workers_that_keep_dying_stop_the_batch_and_a_rerun_resumes(tmp_path):
    objective = partial(poisoned, folder=str(tmp_path), poison=3.0)
    X = np.arange(6.0).reshape(-1, 1)
    log_path = tmp_path / "log.jsonl"
    with ProcessExecutor(2) as pool, EvaluationLog(log_path) as log:
        evaluator = BatchEvaluator(objective, executor=pool, log=log)
        with pytest.raises(WorkerLostError, match="died 4 time.*run the same command again"):
            evaluator.evaluate(X)
        assert pool.restarts == executors.MAX_RESTARTS
    before = [r["x"][0] for r in records(log_path)]
    assert 3.0 not in before and 1 <= len(before) == len(set(before)) < 6  # finished, once
    counts = done(tmp_path)
    (tmp_path / "cured").touch()
    with ProcessExecutor(2) as pool, EvaluationLog(log_path) as log:
        evaluator = BatchEvaluator(objective, executor=pool, log=log)
        np.testing.assert_array_equal(evaluator.evaluate(X), X[:, 0])
        assert evaluator.n_objective_calls == 6 - len(before)  # only the missing points
    after = [r["x"][0] for r in records(log_path)]
    assert after[: len(before)] == before and sorted(after) == list(X[:, 0])
    again = done(tmp_path)
    assert all(again[f"{x:g}"] == counts[f"{x:g}"] for x in before)  # none computed again
    assert again["3"] == 1


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of two worker processes (nannies restart killed workers)."""
    import logging

    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as local:
        yield local


def test_dask_runs_the_task_of_a_killed_worker_again(cluster, tmp_path):
    tasks = [(i, str(tmp_path), 0.4) for i in range(4)]
    with DaskExecutor(scheduler=cluster.scheduler_address) as dask:
        killer = Killer(first_started_worker(tmp_path))
        killer.start()
        out = list(dask.map_as_completed(marked_square, tasks))
        killer.join()
    assert killer.killed is not None
    assert sorted(i for i, _ in out) == list(range(4))
    assert all(value == i * i and pid != killer.killed for i, (value, pid) in out)
    killed_task = next(i for i, pids in starts(tmp_path).items() if killer.killed in pids)
    assert len(starts(tmp_path)[killed_task]) == 2


# --------------------------------------------------------------------------------------------
# Tuning and sweeps on the tiny data set


@pytest.fixture(scope="module")
def inputs(tiny_files):
    return tiny_files


def _tune(inputs, out, **kwargs):
    from scooter_drake.tuning.workflow import tune

    options = {
        "population_size": 6,
        "max_generations": 2,
        "max_stall_generations": 3,
        "cost_limit": 0.0,
        "function_tolerance": 0.0,
        "pattern_search": False,
    }
    return tune(
        inputs["dataset"],
        out,
        model=inputs["model"],
        parameters=inputs["parameters"],
        levels=("medium",),
        signals=SIGNALS,
        options=options,
        progress=False,
        report=False,
        **kwargs,
    )


def _assert_complete_once(log: Path, killed: int, key: str, where: str) -> list[dict]:
    """Every record once (by ``key``); the killed worker wrote one, and with a process pool
    new workers went on (the pool of two was started again: three pids or more)."""
    found = records(log)
    keys = [json.dumps(r[key]) for r in found]
    assert len(keys) == len(set(keys)), "a result was logged twice"
    pids = {int(r["worker"].rsplit(":", 1)[1]) for r in found}
    assert killed in pids and len(pids) >= (3 if where == "processes" else 1)
    return found


@pytest.mark.parametrize("where", ["processes", pytest.param("dask", marks=pytest.mark.slow)])
def test_tuning_goes_on_when_a_worker_is_killed(inputs, cluster, tmp_path, where):
    out = tmp_path / "tuned.yaml"
    log = tmp_path / "tuned.evaluations.jsonl"
    killer = Killer(first_logged_worker(log))
    killer.start()
    place = {"workers": 2} if where == "processes" else {"scheduler": cluster.scheduler_address}
    first = _tune(inputs, out, **place)
    killer.join()
    assert killer.killed is not None and out.is_file()
    found = _assert_complete_once(log, killer.killed, "x_hex", where)
    # Nothing lost: every point the solver asked for is in the log, with the cost it was given.
    logged = {r["x_hex"][0]: float.fromhex(r["cost_hex"]) for r in found}
    history = first.result.history
    asked = {float(x).hex(): c for x, c in zip(history.rear_brake_Nm, history.cost, strict=True)}
    assert asked == logged and len(history) >= 6


def test_tuning_stops_with_one_line_when_workers_keep_dying_and_resumes(
    inputs, tmp_path, capsys, monkeypatch
):
    from scooter_drake.cli import main

    monkeypatch.setattr(executors, "MAX_RESTARTS", 0)  # the first lost worker stops the job
    out = tmp_path / "tuned.yaml"
    log = tmp_path / "tuned.evaluations.jsonl"
    command = [
        "tune", str(inputs["dataset"]), "--out", str(out), "--model", str(inputs["model"]),
        "--parameters", str(inputs["parameters"]), "--levels", "medium", "--signals", *SIGNALS,
        "--population", "2", "--generations", "1", "--workers", "2",
    ]  # fmt: skip
    killer = Killer(first_logged_worker(log))
    killer.start()
    assert main(command) == 1
    killer.join()
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("scooter-drake tune: a worker process died") and "again" in last
    assert killer.killed is not None and not out.exists()
    before = records(log)
    assert before and len({r["x_hex"][0] for r in before}) == len(before)
    monkeypatch.setattr(executors, "MAX_RESTARTS", 3)
    assert main(command) == 0
    after = records(log)
    assert after[: len(before)] == before  # kept, not redone
    assert len({r["x_hex"][0] for r in after}) == len(after) > len(before)


@pytest.fixture(scope="module")
def sweep_spec(inputs, tmp_path_factory):
    """Six runs: three levels by two brake splits (each a cruise group of three)."""
    import yaml

    path = tmp_path_factory.mktemp("sweep6") / "spec6.yaml"
    data = yaml.safe_load(inputs["spec"].read_text())
    data["parameters"] = [
        {"name": "braking_level", "values": [0.4, 0.7, 1.0]},
        {"name": "rear_brake_torque_Nm", "values": [20.0, 30.0]},
    ]
    data["metrics"] = ["initial_speed_mps", "stopping_time_s"]
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize("where", ["processes", "dask"])
def test_sweep_goes_on_when_a_worker_is_killed(sweep_spec, cluster, tmp_path, where):
    from scooter_drake.sweep import checkpoint_path, run_sweep

    out = tmp_path / "sweep.parquet"
    log = checkpoint_path(out)
    killer = Killer(first_logged_worker(log))
    killer.start()
    place = {"workers": 2} if where == "processes" else {"scheduler": cluster.scheduler_address}
    table = run_sweep(sweep_spec, out, progress=False, **place)
    killer.join()
    assert killer.killed is not None
    found = _assert_complete_once(log, killer.killed, "run_id", where)
    assert len(found) == len(table) == 6 and not any(r["error"] for r in found)
    assert table.initial_speed_mps.between(5.0, 7.5).all()  # every run simulated
    again = run_sweep(sweep_spec, out, workers=1, progress=False)  # a complete log: no run
    assert len(records(log)) == 6
    pd.testing.assert_frame_equal(again, table)
