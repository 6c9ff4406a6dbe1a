"""Executors: order-preserving map, equal to serial, for a process pool and a real LocalCluster."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from scooter_drake.executors import (
    DaskExecutor,
    ProcessExecutor,
    SerialExecutor,
    make_executor,
    timed_call,
)


def slow_square(x):
    """Later items finish first (sleep shrinks with x), so completion order != input order."""
    x = np.asarray(x, dtype=float)
    time.sleep(0.05 * max(0.0, 1.0 - float(x.sum()) / 10.0))
    return float(np.sum(x**2)), os.getpid()


def inputs():
    return [np.array([0.1 * i, 0.2 * i]) for i in range(8)]


def serial_values():
    return [slow_square(x)[0] for x in inputs()]


def test_make_executor_kinds_and_errors():
    with make_executor() as ex:
        assert isinstance(ex, SerialExecutor) and ex.workers == 1
        assert ex.map(slow_square, []) == []
    with pytest.raises(ValueError, match="workers"):
        make_executor(0)
    with pytest.raises(ValueError, match="not both"):
        make_executor(2, scheduler="tcp://127.0.0.1:1", local_cluster=True)
    with pytest.raises(ValueError, match="fork"):
        ProcessExecutor(2, start_method="fork")


def test_serial_map_in_order():
    with make_executor(1) as ex:
        out = ex.map(slow_square, inputs())
    assert [v for v, _ in out] == serial_values()
    assert {pid for _, pid in out} == {os.getpid()}


@pytest.mark.parametrize("start_method", ["forkserver", "spawn"])
def test_process_pool_map_preserves_order(start_method):
    with make_executor(2, start_method=start_method) as ex:
        assert isinstance(ex, ProcessExecutor)
        out = ex.map(slow_square, inputs())
        completed = [i for i, _ in ex.map_as_completed(slow_square, inputs())]
    assert [v for v, _ in out] == serial_values()  # bit-identical and in input order
    pids = {pid for _, pid in out}
    assert os.getpid() not in pids and len(pids) == 2
    assert sorted(completed) == list(range(8))


def test_local_cluster_map_preserves_order():
    t0 = time.perf_counter()
    with make_executor(2, local_cluster=True) as ex:
        assert isinstance(ex, DaskExecutor) and ex.workers == 2
        assert len(ex.client.scheduler_info()["workers"]) == 2
        out = ex.map(slow_square, inputs())
        timed = ex.map(lambda x: timed_call(slow_square, x), inputs()[:2])  # cloudpickle
    assert [v for v, _ in out] == serial_values()
    assert len({pid for _, pid in out}) == 2
    assert [t.value[0] for t in timed] == serial_values()[:2]
    assert time.perf_counter() - t0 < 20.0


@pytest.mark.parametrize("kind", ["serial", "process", "dask"])
def test_chained_map_is_the_second_stage_of_the_first_in_order(kind, tmp_path):
    """``map_chained(first, then, xs) == [then(x, first(x)) for x in xs]`` on every executor
    (a speed-matched window: the run to the onset, then the rematched window)."""
    from fault_tasks import stage_one, stage_two

    tasks = [(i, str(tmp_path)) for i in range(5)]
    options = {"serial": {}, "process": {"workers": 2}, "dask": {"workers": 2,
                                                               "local_cluster": True}}  # fmt: skip
    with make_executor(**options[kind]) as ex:
        out = ex.map_chained(stage_one, stage_two, tasks)
    assert [value for value, *_ in out] == [10 * (i + 1) for i in range(5)]


def test_a_chained_second_stage_starts_as_soon_as_its_first_is_done(tmp_path):
    """Three two-stage tasks (0.2 s + 0.6 s) on two processes. Run as one task each, the
    third task's first stage would start only when a whole task is done (0.8 s); chained, it
    starts once the first stages of the other two are done (0.2 s), while their second stages
    run."""
    from fault_tasks import stage_one, stage_two

    tasks = [(i, str(tmp_path)) for i in range(3)]
    with make_executor(workers=2) as ex:
        assert len(ex.map(stage_one, tasks)) == 3  # both workers started
        out = ex.map_chained(stage_one, stage_two, tasks)
    first_starts = [start for _, start, _, _ in out]
    second_ends = [end for _, _, end, _ in out]
    assert max(first_starts) < min(second_ends)
