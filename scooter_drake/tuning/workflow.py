"""``scooter-drake tune`` and ``validate``: data set in, tuned parameter set and report out."""

import dataclasses
import time
from pathlib import Path

from scooter_drake.config import SimulationConfig, dump_config, load_config, model_directory
from scooter_drake.effects import load_checked_config
from scooter_drake.evaluation.cost import DEFAULT_SIGNALS, DEFAULT_WINDOW_S
from scooter_drake.evaluation.prepared import prepare_run
from scooter_drake.evaluation.validation import default_validation_config, write_report
from scooter_drake.io import atomic_write
from scooter_drake.parameters import ParameterSet
from scooter_drake.runs import read_dataset
from scooter_drake.schema import level_name
from scooter_drake.tuning.objective import BrakingObjective

DEFAULT_PARAMETERS = "tuning_parameters.yaml"  # in the model folder (sdf/)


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
    same output resumes from it without re-simulating what was evaluated. ``out`` (the tuned
    parameter set, a simulation config YAML loadable by ``simulate --config``) and the report
    folder ``<out stem>_report/`` are written at the end.
    """
    from scooter_drake.executors import make_executor
    from scooter_drake.tuning.problem import TuningProblem
    from scooter_drake.tuning.solvers import solve

    out = Path(out)
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise ValueError(f"{out}: the tuned parameter set is written as YAML (.yaml)")
    base = load_model(model)
    parameter_set = load_parameters(parameters)
    runs = prepared_runs(dataset, signals)
    wanted = {level_name(r.braking_level) for r in runs} if levels == ("all",) else set(levels)
    fit_runs = [r for r in runs if level_name(r.braking_level) in wanted]
    if not fit_runs:
        raise ValueError(f"{dataset}: no run at level(s) {sorted(wanted)}")
    objective = BrakingObjective(base, parameter_set, tuple(fit_runs), tuple(signals), window_s)
    objective.precompute()
    problem = TuningProblem(parameter_set, objective)
    start = time.perf_counter()
    checkpoint = out.with_name(out.stem + ".evaluations.jsonl")
    with make_executor(workers=workers, scheduler=scheduler) as executor:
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
    header = (
        f"# Tuned by scooter-drake tune ({solver}, seed {seed}) on {len(fit_runs)} run(s) of "
        f"{Path(dataset)} at {sorted(wanted)}: cost {result.cost:.4f} after "
        f"{result.n_evaluations} evaluations, {wall:.0f} s.\n"
    )
    with atomic_write(out) as handle:
        handle.write(header + dump_config(tuned))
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
    config = load_model(model)
    runs = prepared_runs(dataset, signals)
    title = f"Validation of {Path(model).name if model else 'the default model'} on {dataset}"
    return write_report(config, runs, out_dir, signals=signals, overwrite=overwrite, title=title)
