"""Checkpoint of a diagnosis: every finished candidate fit, so that a killed run resumes.

A diagnosis spends its time in the candidate fits (each one a BOBYQA fit of the effect's
parameters, tens of closed-loop simulations). Each finished fit is written at once to
``<out>/checkpoint/<key>.pkl`` (to a temporary file first, then renamed: a file is whole or
absent, never half-written). Run again with the same command, the diagnosis finds every fit
it already made and computes only the others; the checkpoint folder is removed when the report
is written.

The key is a SHA-256 of everything the fit depends on: the model the candidate is added to
(its whole configuration), the candidate's effects and parameter bounds, the fitting and
held-out runs (ids, onset times and a digest of their data), the cruise-speed factors, the
signals, the window, the evaluation budget, and the checkpoint format and package version (a
fit made by other code is not reused). Any change gives another key, so a stale entry is never
used: it is only ignored.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pickle
import shutil
import tempfile
from pathlib import Path

import numpy as np

from scooter_drake.config import results_key

#: Bumped whenever what a stored fit means changes (the likelihood, the simulation of a
#: candidate): a checkpoint of an older format is ignored, never reused.
CHECKPOINT_FORMAT = 6


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("scooter-drake")
    except PackageNotFoundError:
        return "unknown"


def run_digest(run) -> list:
    """[run id, onset, SHA-256 of its data]: the run as a key (checkpoints, remembered records)."""
    values = np.ascontiguousarray(run.data.to_numpy(dtype=float))
    return [run.run_id, float(run.t_brake_s), hashlib.sha256(values.tobytes()).hexdigest()]


def fit_key(model, held_out_runs, max_evaluations: int) -> str:
    """The checkpoint key of fitting ``model`` (an EffectModel) (see the module docstring)."""
    from scooter_drake.diagnosis.attribution import FIT_RESOLUTION
    from scooter_drake.diagnosis.screening import SCREEN_FRACTION

    parts = {
        "format": CHECKPOINT_FORMAT,
        "version": _package_version(),
        "base": results_key(model.base),
        "effects": list(model.effect_names),
        "parameters": [(p.path, p.lower, p.upper) for p in (model.parameters or ())],
        "fit": [run_digest(r) for r in model.runs],
        "held": [run_digest(r) for r in held_out_runs],
        "speed": sorted((k, float(v)) for k, v in model.speed_factor.items()),
        "signals": list(model.signals),
        "window": [model.pre_s, model.post_s, model.settle_s],
        "max_evaluations": int(max_evaluations),
        "resolution": FIT_RESOLUTION,
        "screen": SCREEN_FRACTION,
    }
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:32]


@dataclasses.dataclass
class FitCheckpoint:
    """The finished candidate fits of one diagnosis, in ``folder``."""

    folder: Path

    def __post_init__(self):
        self.folder = Path(self.folder)

    def get(self, key: str):
        """The stored CandidateResult of ``key``, or None."""
        path = self.folder / f"{key}.pkl"
        if not path.exists():
            return None
        with path.open("rb") as f:
            return pickle.load(f)

    def put(self, key: str, result) -> None:
        """Store ``result`` under ``key``, atomically."""
        self.folder.mkdir(parents=True, exist_ok=True)
        handle, tmp = tempfile.mkstemp(dir=self.folder, suffix=".tmp")
        try:
            with os.fdopen(handle, "wb") as f:
                pickle.dump(result, f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.folder / f"{key}.pkl")
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def __len__(self) -> int:
        return len(list(self.folder.glob("*.pkl"))) if self.folder.exists() else 0

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
