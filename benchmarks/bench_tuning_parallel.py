"""Parallel efficiency of the tuning executors on a synthetic ~0.1 s objective.

Evaluations per second through the solvers' evaluation path (``BatchEvaluator`` ->
``Executor.map_as_completed``) for the in-process serial executor, a process pool and a dask
``LocalCluster`` with 1 and 2 workers. Parallel efficiency is ``rate / (workers * serial rate)``.
Worker start-up is timed separately (a warm-up batch, one task per worker) and excluded from the
rates, as the workers persist across a tuning run.

Usage::

    python benchmarks/bench_tuning_parallel.py [--evaluations 40] [--mode mixed|sleep|compute]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

from scooter_drake.executors import DaskExecutor, ProcessExecutor, SerialExecutor
from scooter_drake.tuning.checkpoint import BatchEvaluator


def _spin(n: int) -> float:
    acc = 0.0
    for i in range(n):
        acc += i * 1e-9
    return acc


@dataclasses.dataclass(frozen=True)
class SyntheticObjective:
    """Sleeps ``sleep_s`` and spins a pure-Python loop of ``spin`` iterations; returns a bowl."""

    sleep_s: float
    spin: int

    def __call__(self, x: np.ndarray) -> float:
        if self.sleep_s:
            time.sleep(self.sleep_s)
        extra = _spin(self.spin) * 0.0
        return float(np.sum((np.asarray(x) - 0.5) ** 2)) + extra


def calibrate_spin(seconds: float) -> int:
    """Loop count that takes about ``seconds`` here."""
    if seconds <= 0:
        return 0
    n = 100_000
    while True:
        t0 = time.perf_counter()
        _spin(n)
        dt = time.perf_counter() - t0
        if dt > 0.02:
            return int(n * seconds / dt)
        n *= 4


def measure(name: str, make, objective, xs: np.ndarray, workers: int) -> dict:
    t0 = time.perf_counter()
    executor = make()
    with executor:
        warm = BatchEvaluator(objective, executor=executor)
        warm.evaluate(xs[:workers] + 10.0)  # distinct points: start every worker
        startup = time.perf_counter() - t0
        evaluator = BatchEvaluator(objective, executor=executor)
        t1 = time.perf_counter()
        evaluator.evaluate(xs)
        elapsed = time.perf_counter() - t1
    assert evaluator.n_objective_calls == len(xs)
    return {
        "executor": name,
        "workers": workers,
        "startup_s": startup,
        "elapsed_s": elapsed,
        "evals_per_s": len(xs) / elapsed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=40)
    parser.add_argument(
        "--mode",
        choices=("mixed", "sleep", "compute"),
        default="mixed",
        help="0.1 s of sleep, of pure-Python compute, or 0.05 s of each (default)",
    )
    parser.add_argument("--no-dask", action="store_true", help="skip the LocalCluster runs")
    args = parser.parse_args()

    sleep_s = {"mixed": 0.05, "sleep": 0.1, "compute": 0.0}[args.mode]
    spin = calibrate_spin({"mixed": 0.05, "sleep": 0.0, "compute": 0.1}[args.mode])
    objective = SyntheticObjective(sleep_s, spin)
    t0 = time.perf_counter()
    objective(np.zeros(3))
    print(f"objective: {args.mode}, {time.perf_counter() - t0:.3f} s per call in-process")
    load = os.getloadavg()[0]
    print(f"cores: {os.cpu_count()}, 1-min load average before the runs: {load:.2f}")
    if args.mode != "sleep" and load > 0.5:
        print("note: other processes are using the CPU; compute-bound efficiencies will be low")

    rng = np.random.default_rng(0)
    xs = rng.random((args.evaluations, 3))
    configs = [
        ("serial", SerialExecutor, 1),
        ("process/forkserver", lambda: ProcessExecutor(1), 1),
        ("process/forkserver", lambda: ProcessExecutor(2), 2),
        ("process/spawn", lambda: ProcessExecutor(2, start_method="spawn"), 2),
    ]
    if not args.no_dask:
        configs += [
            ("dask LocalCluster", lambda: DaskExecutor(workers=1), 1),
            ("dask LocalCluster", lambda: DaskExecutor(workers=2), 2),
        ]
    rows = [measure(name, make, objective, xs, w) for name, make, w in configs]
    serial_rate = rows[0]["evals_per_s"]
    one_worker = {r["executor"].split("/")[0]: r["evals_per_s"] for r in rows if r["workers"] == 1}
    header = (
        f"{'executor':<20} {'workers':>7} {'startup s':>9} {'evals/s':>8} "
        f"{'eff. vs serial':>14} {'eff. vs 1 worker':>16}"
    )
    print(header)
    print("-" * len(header))
    for r in rows:
        base = one_worker.get(r["executor"].split("/")[0], serial_rate)
        eff_serial = r["evals_per_s"] / (r["workers"] * serial_rate)
        eff_self = r["evals_per_s"] / (r["workers"] * base)
        print(
            f"{r['executor']:<20} {r['workers']:>7d} {r['startup_s']:>9.2f} "
            f"{r['evals_per_s']:>8.2f} {eff_serial:>14.1%} {eff_self:>16.1%}"
        )


if __name__ == "__main__":
    main()
