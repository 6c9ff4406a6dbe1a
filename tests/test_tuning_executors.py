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
