"""Model tuning: the paper's cost (Eq. 4-9), tuning variables, problem, solvers, executors.

Submodules: :mod:`~scooter_drake.evaluation.cost`, :mod:`~scooter_drake.parameters`,
:mod:`~scooter_drake.tuning.problem`, :mod:`~scooter_drake.tuning.solvers`,
:mod:`~scooter_drake.executors`, :mod:`~scooter_drake.tuning.checkpoint`.

The names below are imported lazily, so that ``import scooter_drake.evaluation.cost`` (or a worker
process unpickling an objective) does not import pydrake, pymoo or dask.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Parameter": "parameters",
    "ParameterSet": "parameters",
    "TuningProblem": "problem",
    "TuningResult": "solvers",
    "solve": "solvers",
    "restarts": "solvers",
    "restart_spread": "solvers",
    "DEFAULT_OPTIONS": "solvers",
    "make_executor": "executors",
    "EvaluationLog": "checkpoint",
    "CheckpointedObjective": "checkpoint",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
