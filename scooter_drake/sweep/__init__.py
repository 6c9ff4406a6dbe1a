"""Parameter sweeps: a grid or a seeded random sample of braking runs, one table of metrics.

``scooter-drake sweep SPEC.yaml --out results.parquet`` and :func:`run_sweep` run every point of
a sweep spec, compute the braking metrics of each run (:mod:`scooter_drake.evaluation.metrics`)
and write one tidy table: one row per run, ``run_id``, one column per swept parameter and one per
metric (SI names), in plan order.

Modules, lower first:

* :mod:`~scooter_drake.sweep.plan`: the points of a sweep (:func:`plan_runs`) and the config of
  each (:func:`build_config`; derived parameters, the mass-scaled rider of
  :func:`scaled_rider_sdf`);
* :mod:`~scooter_drake.sweep.spec`: the spec format (documented there), :func:`load_spec`;
* :mod:`~scooter_drake.sweep.checkpoint`: the resume log ``<out>.runs.jsonl``;
* :mod:`~scooter_drake.sweep.summary`: the results table and the counts of the log
  (:func:`sweep_summary`);
* :mod:`~scooter_drake.sweep.run`: the worker tasks, cruise-state reuse and :func:`run_sweep`;
* :mod:`~scooter_drake.sweep.plots`: the standard figures (:func:`write_plots`).
"""

from scooter_drake.sweep.checkpoint import RunLog, checkpoint_path
from scooter_drake.sweep.plan import DERIVED, build_config, plan_runs, scaled_rider_sdf
from scooter_drake.sweep.plots import write_plots
from scooter_drake.sweep.run import CRUISE_LEAD_S, run_sweep, simulate_point
from scooter_drake.sweep.spec import (
    ALIASES,
    METRIC_NAMES,
    POST_ONSET_PATHS,
    SweepParameter,
    SweepSpec,
    load_spec,
)
from scooter_drake.sweep.summary import results_table, sweep_summary

__all__ = [
    "ALIASES",
    "CRUISE_LEAD_S",
    "DERIVED",
    "METRIC_NAMES",
    "POST_ONSET_PATHS",
    "RunLog",
    "SweepParameter",
    "SweepSpec",
    "build_config",
    "checkpoint_path",
    "load_spec",
    "plan_runs",
    "results_table",
    "run_sweep",
    "scaled_rider_sdf",
    "simulate_point",
    "sweep_summary",
    "write_plots",
]
