"""The sweep's results: the table of the logged runs and the counts of its log.

:func:`results_table`: one row per run in plan order, ``run_id``, one column per swept parameter
and one per metric (SI names); :func:`sweep_summary`: runs planned, logged, restarted from a
cruise, diverged, and the summed run wall time [s].
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from scooter_drake.sweep.checkpoint import checkpoint_path
from scooter_drake.sweep.plan import plan_runs

if TYPE_CHECKING:
    from scooter_drake.sweep.spec import SweepSpec

__all__ = ["results_table", "sweep_summary"]

_BOOLEAN_METRICS = ("stopped", "passes_min_decel")


def results_table(spec: SweepSpec, plan: list[dict], records: Mapping[str, dict]) -> pd.DataFrame:
    """The table of the ``plan``'s runs from their log ``records`` (every run must be logged)."""
    rows = []
    for run in plan:
        record = records[run["run_id"]]
        row = {"run_id": run["run_id"], **run["values"]}
        row.update({name: record["metrics"][name] for name in spec.metrics})
        rows.append(row)
    table = pd.DataFrame(rows)
    for name in spec.metrics:
        if name in _BOOLEAN_METRICS:
            table[name] = table[name].astype(bool)
    return table


def sweep_summary(spec: SweepSpec, out: str | Path) -> dict:
    """Counts of the log of ``out``: runs in the plan, logged, restarted from a cruise, diverged,
    and the runs' summed wall time [s]."""
    log_path = checkpoint_path(out)
    records = [json.loads(x) for x in log_path.read_text().splitlines() if x.strip()]
    return {
        "runs": len(plan_runs(spec)),
        "logged": len(records),
        "from_cruise": sum(r["start"] == "cruise" for r in records),
        "diverged": sum(bool(r["error"]) for r in records),
        "run_wall_time_s": float(sum(r["wall_time_s"] for r in records)),
    }
