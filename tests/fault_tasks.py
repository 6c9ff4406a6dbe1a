"""Worker tasks of tests/test_faults.py, in a module of their own so that a worker process
started to run one imports nothing heavy (no Drake): a restarted pool is ready at once."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path


def marked_square(task):
    """``(i, folder, sleep_s) -> (i * i, pid)``; a file ``start-<i>-<pid>-<ns>`` per start."""
    i, folder, sleep_s = task
    Path(folder, f"start-{i}-{os.getpid()}-{time.monotonic_ns()}").touch()
    time.sleep(sleep_s)
    return i * i, os.getpid()


def poisoned(x, folder, poison):
    """The objective ``sum(x)``; at ``x == poison`` it kills its own worker until the file
    ``cured`` exists. Each computation leaves a file ``done-<x>-<ns>``."""
    value = float(sum(float(v) for v in x))
    if value == poison and not Path(folder, "cured").exists():
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.05)
    Path(folder, f"done-{value:g}-{time.monotonic_ns()}").touch()
    return value


def stage_one(task):
    """``(i, folder) -> (i + 1, start, end)``: the first stage of a chained task (0.2 s)."""
    i, _ = task
    start = time.monotonic()
    time.sleep(0.2)
    return i + 1, start, time.monotonic()


def stage_two(task, first):
    """``((i, folder), first) -> (10 (i + 1), the first stage's start, end, pid)`` (0.6 s);
    task 1's second stage
    kills its own worker once (a file ``killed`` marks it) when the folder holds ``kill``."""
    i, folder = task
    if i == 1 and Path(folder, "kill").exists() and not Path(folder, "killed").exists():
        Path(folder, "killed").touch()
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.6)
    return 10 * first[0], first[1], time.monotonic(), os.getpid()
