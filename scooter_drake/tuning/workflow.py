"""``scooter-drake tune`` and ``validate``: data set in, tuned parameter set and report out."""

import dataclasses
import time
from pathlib import Path

from scooter_drake.config import (
    SimulationConfig,
    dump_config,
    load_config,
    model_directory,
    results_key,
)
from scooter_drake.effects import load_checked_config
from scooter_drake.evaluation.cost import DEFAULT_SIGNALS, DEFAULT_WINDOW_S
from scooter_drake.evaluation.prepared import prepare_run
from scooter_drake.evaluation.validation import default_validation_config, write_report
from scooter_drake.io import atomic_write
from scooter_drake.parameters import ParameterSet
from scooter_drake.runs import read_dataset
from scooter_drake.schema import level_name
from scooter_drake.tuning.checkpoint import claim_log
from scooter_drake.tuning.objective import BrakingObjective

DEFAULT_PARAMETERS = "tuning_parameters.yaml"  # in the model folder (sdf/)
PRELOAD = ("scooter_drake.tuning.objective",)  # the forkserver imports Drake once for all workers


def load_model(path: str | Path | None) -> SimulationConfig:
    """A model parameter set (simulation config YAML); without one, the default parameters with
    the anatomical rider (the body signals need it)."""
    if path is None:
        return default_validation_config(load_config(None))
    return load_checked_config(path)


def load_parameters(path: str | Path | None) -> ParameterSet:
    return ParameterSet.from_yaml(path or model_directory() / DEFAULT_PARAMETERS)


def prepared_runs(dataset: str | Path, signals=DEFAULT_SIGNALS, *, onset_from_metadata=False):
    return [
        prepare_run(run, signals, onset_from_metadata=onset_from_metadata)
        for run in read_dataset(dataset)
    ]


def checkpoint_path(out: str | Path) -> Path:
    """``<out stem>.evaluations.jsonl``: the evaluation log of the tuning written to ``out``."""
    out = Path(out)
    return out.with_name(out.stem + ".evaluations.jsonl")


def _same_path(a: str | Path, b: str | Path) -> bool:
    return Path(a).expanduser().resolve() == Path(b).expanduser().resolve()


def check_outputs(out: Path, dataset: str | Path, inputs=()) -> None:
    """The tuned file ``out`` is YAML, not one of the ``inputs`` and not in the data set's
    folder (a YAML there would read as a run's sidecar)."""
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise ValueError(f"{out}: the tuned parameter set is written as YAML (.yaml)")
    for source in inputs:
        if source is not None and _same_path(out, source):
            raise ValueError(f"{out}: is an input of the tuning; choose another --out")
    if Path(dataset).is_dir() and _same_path(out.parent, dataset):
        raise ValueError(
            f"{out}: inside the data set folder {dataset} (it would read as a run's sidecar); "
            "choose another --out"
        )


def _check_solver(solver: str, options) -> None:
    """A known solver and options it has (checked before any simulation)."""
    from scooter_drake.tuning.solvers import DEFAULT_OPTIONS, METHODS

    if solver not in METHODS:
        raise ValueError(f"solver {solver!r}: choose one of {METHODS}")
    unknown = sorted(set(options or {}) - set(DEFAULT_OPTIONS[solver]))
    if unknown:
        raise ValueError(f"solver {solver}: unknown option(s) {unknown}")


def problem_fingerprint(objective: BrakingObjective) -> str:
    """SHA-256 (16 hex digits) of what sets the cost of a point: the model, the parameters,
    the measured runs (data, level, onset), the signals and the window."""
    import hashlib
    import json

    import pandas as pd

    digest = hashlib.sha256()
    digest.update(results_key(objective.base_config).encode())
    digest.update(json.dumps(objective.parameters.to_dict(), sort_keys=True).encode())
    digest.update(repr((objective.signals, float(objective.window_s).hex())).encode())
    digest.update(float(objective.lead_s).hex().encode())
    for run in objective.runs:
        digest.update(f"{run.run_id}|{run.braking_level!r}|{run.t_brake_s!r}".encode())
        digest.update(pd.util.hash_pandas_object(run.data, index=False).to_numpy().tobytes())
    return digest.hexdigest()[:16]


@dataclasses.dataclass
class TuneOutcome:
    config: SimulationConfig
    result: object  # TuningResult
    objective: BrakingObjective
    wall_time_s: float


def tune(
    dataset: str | Path,
    out: str | Path,
    *,
    model: str | Path | None = None,
    parameters: str | Path | None = None,
    levels: tuple[str, ...] = ("heavy",),
    solver: str = "ga-ps",
    seed: int = 0,
    workers: int = 1,
    scheduler: str | None = None,
    options: dict | None = None,
    signals=DEFAULT_SIGNALS,
    window_s: float = DEFAULT_WINDOW_S,
    progress: bool = True,
    report: bool = True,
) -> TuneOutcome:
    """Tune ``parameters`` of ``model`` to the ``levels`` runs of ``dataset``; write ``out``.

    The evaluations are logged to ``<out>.evaluations.jsonl``: a killed run started again with the
    same output resumes from it without re-simulating what was evaluated. The log belongs to one
    problem (:func:`problem_fingerprint`, kept in ``<out>.evaluations.problem``): a log of
    another data set, model, parameter set or signals is refused rather than reused. ``out``
    (the tuned parameter set, a simulation config YAML loadable by ``simulate --config``) and
    the report folder ``<out stem>_report/`` are written at the end.
    """
    from scooter_drake.executors import make_executor
    from scooter_drake.tuning.problem import TuningProblem
    from scooter_drake.tuning.solvers import solve

    out = Path(out)
    check_outputs(out, dataset, (model, parameters))
    _check_solver(solver, options)
    base, parameter_set = load_model(model), load_parameters(parameters)
    try:
        parameter_set.apply(base, parameter_set.initial)  # every path exists in the model
    except ValueError as err:
        raise ValueError(f"{parameters or DEFAULT_PARAMETERS}: {err}") from None
    runs = prepared_runs(dataset, signals)
    wanted = {level_name(r.braking_level) for r in runs} if levels == ("all",) else set(levels)
    fit_runs = [r for r in runs if level_name(r.braking_level) in wanted]
    if not fit_runs:
        raise ValueError(f"{dataset}: no run at level(s) {sorted(wanted)}")
    objective = BrakingObjective(base, parameter_set, tuple(fit_runs), tuple(signals), window_s)
    checkpoint = checkpoint_path(out)
    claim_log(checkpoint, problem_fingerprint(objective))
    start = time.perf_counter()
    # The executor first: a scheduler that cannot be reached fails before any simulation.
    with make_executor(workers=workers, scheduler=scheduler, preload=PRELOAD) as executor:
        objective.precompute()
        problem = TuningProblem(parameter_set, objective)
        result = solve(
            problem,
            method=solver,
            seed=seed,
            executor=executor,
            checkpoint_path=checkpoint,
            progress=progress,
            options=options,
        )
    wall = time.perf_counter() - start
    tuned = parameter_set.apply(base, result.x)
    with atomic_write(out) as handle:
        handle.write(
            f"# Tuned by scooter-drake tune ({solver}, seed {seed}) on {len(fit_runs)} run(s) of "
            f"{Path(dataset)} at {sorted(wanted)}: cost {result.cost:.4f} after "
            f"{result.n_evaluations} evaluations, {wall:.0f} s.\n" + dump_config(tuned)
        )
    if report:
        write_report(
            tuned,
            runs,
            out.with_name(out.stem + "_report"),
            signals=signals,
            window_s=window_s,
            overwrite=True,
            title=f"Validation of {out.name}",
        )
    return TuneOutcome(tuned, result, objective, wall)


def validate(dataset, out_dir, *, model=None, signals=DEFAULT_SIGNALS, overwrite=False) -> dict:
    """Write the validation report of ``model`` (default parameters) against ``dataset``."""
    if Path(dataset).is_dir() and _same_path(out_dir, dataset):
        raise ValueError(
            f"{out_dir}: is the data set folder (the report's tables would read as runs); "
            "choose another --out"
        )
    config = load_model(model)
    runs = prepared_runs(dataset, signals)
    title = f"Validation of {Path(model).name if model else 'the default model'} on {dataset}"
    return write_report(config, runs, out_dir, signals=signals, overwrite=overwrite, title=title)
