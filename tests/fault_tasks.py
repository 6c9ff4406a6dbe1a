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
