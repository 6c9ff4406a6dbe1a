"""Running a sweep: the worker tasks, cruise-state reuse, the resume log and :func:`run_sweep`.

Execution. Runs whose parameters act only after the braking onset
(:data:`~scooter_drake.sweep.spec.POST_ONSET_PATHS`: braking level and duration, brake torques,
brake split) share a cruise: the runs are grouped by the values of the other parameters, each
group of two or more runs simulates its cruise once (:func:`scooter_drake.simulate.cruise_state`,
:data:`CRUISE_LEAD_S` = 0.5 s before the onset) and restarts every braking run from it
(:func:`scooter_drake.simulate.simulate_from`); a group of one is simulated from rest. Which way
a run goes depends on the whole plan only, so a resumed sweep computes every run exactly as an
uninterrupted one. Cruises and runs go through :func:`scooter_drake.executors.make_executor`
(local processes, or Dask: a scheduler address or a ``LocalCluster``).

Resuming. Every finished run is appended (flushed, fsync-ed) to ``<out>.runs.jsonl``
(:mod:`scooter_drake.sweep.checkpoint`). Started again with the same spec and output, a sweep
reads the log, runs only what is missing and writes the table (atomically: temporary file, then
rename). A log written by another spec is refused rather than mixed in.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.executors import Executor, make_executor, worker_id
from scooter_drake.io import write_frame
from scooter_drake.sweep.checkpoint import RunLog, checkpoint_path
from scooter_drake.sweep.plan import build_config, plan_runs
from scooter_drake.sweep.spec import SweepSpec, load_spec
from scooter_drake.sweep.summary import results_table

__all__ = ["CRUISE_LEAD_S", "run_sweep", "simulate_point"]

CRUISE_LEAD_S = 0.5  # cruise snapshot this long before the onset [s]
TABLE_SUFFIXES = (".parquet", ".pq", ".csv")


# --------------------------------------------------------------------------------------------
# Metrics of one run
# --------------------------------------------------------------------------------------------


def _brakes_used(config: SimulationConfig) -> str:
    """``front``, ``rear`` or ``both``: the brakes with a torque > 0 (the pass/fail threshold of
    a one-brake scooter differs)."""
    front = config.powertrain.front_brake_torque_Nm > 0
    rear = config.powertrain.rear_brake_torque_Nm > 0
    return "front" if front and not rear else "rear" if rear and not front else "both"


def _metrics(frame: pd.DataFrame, config: SimulationConfig, names: Sequence[str]) -> dict:
    """The metrics ``names`` of the run ``frame`` as JSON-ready bools, strings and floats."""
    from scooter_drake.evaluation.metrics import braking_metrics

    values = braking_metrics(frame, config.maneuver.t_brake_s, _brakes_used(config))
    out = {}
    for name in names:
        value = values[name]
        if isinstance(value, bool | np.bool_):
            out[name] = bool(value)
        elif isinstance(value, str):
            out[name] = value
        else:
            out[name] = float(value)
    return out


def _missing(name: str):
    """The value of metric ``name`` for a run that diverged."""
    return {"brakes": "", "stopped": False, "passes_min_decel": False}.get(name, math.nan)


def simulate_point(spec: SweepSpec, values: Mapping[str, float]) -> pd.DataFrame:
    """The full simulation (from rest) of one point of the sweep: its time series."""
    from scooter_drake.simulate import simulate

    return simulate(build_config(spec.base, spec.parameters, values))


# --------------------------------------------------------------------------------------------
# Worker tasks (module level: they pickle)
# --------------------------------------------------------------------------------------------


def _cruise_task(task: dict):
    """The cruise state of a group, :data:`CRUISE_LEAD_S` before the braking onset."""
    from scooter_drake.simulate import cruise_state

    config = build_config(task["base"], task["parameters"], task["values"])
    return cruise_state(config, lead_s=CRUISE_LEAD_S)


def _neutral_key(config: SimulationConfig, base: SimulationConfig) -> str:
    """cruise_key with the brake torques put back to the base's (they act after the onset)."""
    from scooter_drake.simulate import cruise_key

    train = dataclasses.replace(
        config.powertrain,
        front_brake_torque_Nm=base.powertrain.front_brake_torque_Nm,
        rear_brake_torque_Nm=base.powertrain.rear_brake_torque_Nm,
    )
    return cruise_key(dataclasses.replace(config, powertrain=train))


def _run_task(task: dict) -> dict:
    """One braking run (from rest, or from its group's saved cruise): its log record fields."""
    from scooter_drake.simulate import SimulationDivergedError, simulate, simulate_from

    start = time.perf_counter()
    config = build_config(task["base"], task["parameters"], task["values"])
    saved = task.get("saved")
    error = ""
    try:
        if saved is None:
            frame = simulate(config)
        else:
            if _neutral_key(config, task["base"]) != saved.config_key:
                raise RuntimeError("sweep: cruise state of another pre-braking config (bug)")
            frame = simulate_from(config, saved, strict=False)
        metrics = _metrics(frame, config, task["metrics"])
    except SimulationDivergedError as err:
        error = str(err)
        metrics = {name: _missing(name) for name in task["metrics"]}
    return {
        "metrics": metrics,
        "error": error,
        "start": "cruise" if saved is not None else "rest",
        "wall_time_s": time.perf_counter() - start,
        "worker": worker_id(),
    }


# --------------------------------------------------------------------------------------------
# Sweep
# --------------------------------------------------------------------------------------------


def _group_key(spec: SweepSpec, values: Mapping[str, float]) -> tuple:
    """The values of the pre-onset parameters: runs with one key share a cruise."""
    return tuple(float(values[p.name]).hex() for p in spec.parameters if not p.post_onset)


def _check_log_matches_plan(log: RunLog, plan: list[dict]) -> None:
    """Every logged run must be a run of ``plan`` with the same values (bit for bit)."""
    known = {run["run_id"]: run for run in plan}
    for run_id, record in log.records.items():
        run = known.get(run_id)
        if run is None or any(
            float(record["values"].get(n, math.nan)).hex() != float(v).hex()
            for n, v in run["values"].items()
        ):
            raise ValueError(f"{log.path}: run {run_id} does not match this spec's plan")


def _cruise_groups(spec: SweepSpec, plan: list[dict], missing: list[dict]) -> dict[tuple, dict]:
    """Group key -> pre-onset values of the groups that restart from a cruise: groups of two
    or more runs of the whole ``plan`` (so resume-independent) with a run ``missing``, when the
    onset leaves room for the cruise lead."""
    sizes: dict[tuple, int] = {}
    for run in plan:
        key = _group_key(spec, run["values"])
        sizes[key] = sizes.get(key, 0) + 1
    restartable = spec.base.maneuver.t_brake_s > CRUISE_LEAD_S + 1e-9
    pre_onset = [p.name for p in spec.parameters if not p.post_onset]
    groups: dict[tuple, dict] = {}
    for run in missing:
        key = _group_key(spec, run["values"])
        if restartable and sizes[key] > 1 and key not in groups:
            groups[key] = {name: run["values"][name] for name in pre_onset}
    return groups


def _cruise_states(
    executor: Executor, spec: SweepSpec, groups: Mapping[tuple, dict], bar
) -> dict[tuple, Any]:
    """Group key -> saved cruise state, one cruise simulated per group."""
    saved: dict[tuple, Any] = {}
    if not groups:
        return saved
    keys = list(groups)
    parameters = tuple(p for p in spec.parameters if not p.post_onset)
    tasks = [{"base": spec.base, "parameters": parameters, "values": groups[key]} for key in keys]
    bar.set_postfix_str(f"{len(tasks)} cruise(s)")
    for i, state in executor.map_as_completed(_cruise_task, tasks):
        saved[keys[i]] = state
    bar.set_postfix_str("")
    return saved


def _run_missing(
    executor: Executor, spec: SweepSpec, plan: list[dict], missing: list[dict], log: RunLog, bar
) -> None:
    """Simulate the ``missing`` runs (cruises first), logging each as it finishes."""
    saved = _cruise_states(executor, spec, _cruise_groups(spec, plan, missing), bar)
    tasks = [
        {
            "base": spec.base,
            "parameters": spec.parameters,
            "values": run["values"],
            "saved": saved.get(_group_key(spec, run["values"])),
            "metrics": spec.metrics,
        }
        for run in missing
    ]
    for i, result in executor.map_as_completed(_run_task, tasks):
        log.append(missing[i], result)
        bar.update()


def run_sweep(
    spec: SweepSpec | str | Path | Mapping,
    out: str | Path,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    local_cluster: bool = False,
    progress: bool = True,
) -> pd.DataFrame:
    """Run (or finish) the sweep ``spec`` and write its table to ``out`` (Parquet or CSV).

    Returns the table: ``run_id``, the parameters, the metrics, one row per run in plan order.
    ``workers``: local processes (1: in this process), or the size of a Dask ``LocalCluster``
    (``local_cluster=True``); ``scheduler``: address of a running Dask scheduler. Finished runs are
    logged to :func:`checkpoint_path` ``(out)``; a rerun does only the missing ones. Runs that
    diverge get NaN metrics (the reason is in the log's ``error`` field).
    """
    from tqdm import tqdm

    spec = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    out = Path(out)
    if out.suffix.lower() not in TABLE_SUFFIXES:
        raise ValueError(f"{out}: the sweep table is written as .parquet (or .csv)")
    plan = plan_runs(spec)
    log = RunLog(checkpoint_path(out), spec.fingerprint())
    try:
        _check_log_matches_plan(log, plan)
        missing = [run for run in plan if run["run_id"] not in log.records]
        if missing:
            with make_executor(
                workers=workers,
                scheduler=scheduler,
                local_cluster=local_cluster,
                preload=("scooter_drake.sweep",),  # forkserver imports Drake once
            ) as executor:
                with tqdm(
                    total=len(plan),
                    initial=len(plan) - len(missing),
                    desc="sweep",
                    unit="run",
                    disable=not progress,
                ) as bar:
                    _run_missing(executor, spec, plan, missing, log, bar)
        table = results_table(spec, plan, log.records)
    finally:
        log.close()
    write_frame(table, out)
    return table
