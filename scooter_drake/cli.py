"""Command line: ``scooter-drake SUBCOMMAND ...``. Argument parsing only; the work is elsewhere.

Sub-commands
------------
simulate   run a braking maneuver and write its DataFrame (CSV/Parquet) and a figure (PNG)
check      validate a measured run or a data set folder and print a summary
rig        virtual test rig: write a measured campaign (3 levels x 3 repetitions) from a truth model
tune       tune the rider's joint gains to a measured data set (paper section 3.2)
validate   compare a model with a measured data set: the paper's errors, Pearson R, RMS, figures
diagnose   find the physical effect the model lacks, or say that none of the library explains it
sweep      run a grid or random sample of braking runs from a spec YAML: metrics table and plots

Exit codes: 0 done; 1 the job failed (a simulation diverged, worker processes kept dying, an
internal error); 2 bad input (arguments, files, an output that exists). Every failure is one
line on stderr naming the file, the field and the value; set ``SCOOTER_DRAKE_TRACEBACK=1`` to
see the traceback of an internal error.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from scooter_drake import cli_checks as C

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
TRACEBACK_ENV = "SCOOTER_DRAKE_TRACEBACK"


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr, no usage dump, no traceback."""

    def error(self, message):
        self.exit(
            EXIT_BAD_INPUT, f"{self.prog}: error: {C.one_line(message)} (see {self.prog} --help)\n"
        )


# --------------------------------------------------------------------------------------------
# Sub-commands' arguments
# --------------------------------------------------------------------------------------------


def _add_simulate(sub) -> None:
    """The ``simulate`` sub-command's arguments."""
    sim = sub.add_parser("simulate", help="simulate a braking maneuver")
    sim.add_argument(
        "--braking",
        type=C.braking_level,
        default=None,
        help="braking level: heavy (S_b = 1), medium (0.5), light (0.2) or a number in [0, 1]; "
        "default heavy",
    )
    sim.add_argument(
        "--config", type=Path, help="simulation config YAML (fields override defaults)"
    )
    sim.add_argument("--out", type=C.output_path, default=Path("run.csv"), help="CSV or Parquet")
    sim.add_argument(
        "--figure", type=C.figure_path, help="figure path, .png/.pdf/.svg (default: --out .png)"
    )
    sim.add_argument("--time-step", type=C.positive_float, help="plant time step [s]")
    sim.add_argument(
        "--rider",
        choices=("lumped", "anatomical"),
        help="rider model: lumped rigid body (default) or the paper's 14-body anatomical rider",
    )
    sim.add_argument(
        "--meshcat", action="store_true", help="show the maneuver live in Meshcat (browser)"
    )
    sim.add_argument("--replay", type=C.html_path, help="write a self-contained HTML replay here")
    sim.add_argument("--overwrite", action="store_true", help="replace existing output files")


def _add_check(sub) -> None:
    """The ``check`` sub-command's arguments."""
    check = sub.add_parser("check", help="validate a measured run or data set")
    check.add_argument("path", type=Path, help="run file (CSV/Parquet with YAML sidecar) or folder")


def _add_rig(sub) -> None:
    """The ``rig`` sub-command's arguments."""
    rig = sub.add_parser("rig", help="write a virtual measured campaign")
    rig.add_argument("--out", type=Path, default=Path("rig_data"), help="data set folder")
    rig.add_argument("--seed", type=C.seed, default=None, help="random seed (default fixed)")
    rig.add_argument("--repetitions", type=C.count, default=None, help="runs per level (default 3)")
    rig.add_argument("--workers", type=C.count, default=2, help="parallel processes (default 2)")
    rig.add_argument(
        "--config", type=Path, help="truth simulation config YAML (default: anatomical rider)"
    )
    rig.add_argument("--overwrite", action="store_true", help="replace an existing data set")


def _add_tune(sub) -> None:
    """The ``tune`` sub-command's arguments."""
    tune = sub.add_parser("tune", help="tune the rider gains to a measured data set")
    tune.add_argument("dataset", type=Path, help="data set folder")
    tune.add_argument(
        "--out", type=C.yaml_path, default=Path("tuned.yaml"), help="tuned parameter set"
    )
    tune.add_argument("--model", type=Path, help="starting model YAML (default parameters)")
    tune.add_argument("--parameters", type=Path, help="decision variables YAML (default: 12 gains)")
    tune.add_argument("--solver", choices=("ga-ps", "cmaes", "bobyqa"), default="ga-ps")
    tune.add_argument(
        "--levels", nargs="+", type=C.level, default=["heavy"], help="levels tuned on, or all"
    )
    tune.add_argument("--seed", type=C.seed, default=0)
    where = tune.add_mutually_exclusive_group()
    where.add_argument("--workers", type=C.count, default=2, help="local worker processes")
    where.add_argument(
        "--scheduler", type=C.scheduler, help="address of a Dask scheduler (tcp://host:8786)"
    )
    tune.add_argument(
        "--signals",
        nargs="+",
        type=C.signal,
        help="compared columns (default: ax, trunk w_y, thigh/shank w_z)",
    )
    tune.add_argument(
        "--population", type=C.int_at_least(2), help="GA population (default 120, Table 7)"
    )
    tune.add_argument("--generations", type=C.count, help="GA generations (default 20, Table 7)")
    tune.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing tuned file (evaluations in its log are reused)",
    )


def _add_diagnose(sub) -> None:
    """The ``diagnose`` sub-command's arguments."""
    diagnose = sub.add_parser("diagnose", help="find the physical effect the model lacks")
    diagnose.add_argument("dataset", type=Path, help="data set folder")
    diagnose.add_argument(
        "--model",
        type=Path,
        help="(tuned) model YAML (default: the default parameters, with the anatomical rider when "
        "the data have body signals, else the lumped rider)",
    )
    diagnose.add_argument("--out", type=Path, default=Path("diagnosis"), help="report folder")
    diagnose.add_argument(
        "--fit-levels",
        nargs="+",
        type=C.level,
        help="levels fitted on, the others held out (default: the first repetition of every "
        "level fitted on, the others held out; heavy when a level has a single run)",
    )
    diagnose.add_argument(
        "--candidates", nargs="+", help="effects to try (default: all but lumbar_compliance)"
    )
    where = diagnose.add_mutually_exclusive_group()
    where.add_argument("--workers", type=C.count, default=2, help="parallel processes")
    where.add_argument(
        "--scheduler", type=C.scheduler, help="address of a Dask scheduler (tcp://host:8786)"
    )
    diagnose.add_argument(
        "--max-effects", type=C.count, default=2, help="forward-selection steps (effects to add)"
    )
    diagnose.add_argument(
        "--onset",
        choices=["auto", "metadata", "detect"],
        default="auto",
        help="braking onsets: metadata t_brake_s (a lever switch), detected, or auto",
    )
    diagnose.add_argument(
        "--match-speeds",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="fit the cruise speed per run as a nuisance: the model's cut-off scaled so that it "
        "cruises at the run's measured speed, with each candidate on (default on)",
    )
    diagnose.add_argument("--overwrite", action="store_true", help="replace an existing report")


def _add_validate(sub) -> None:
    """The ``validate`` sub-command's arguments."""
    validate = sub.add_parser("validate", help="validation report of a model on a data set")
    validate.add_argument("dataset", type=Path, help="data set folder")
    validate.add_argument("--model", type=Path, help="model YAML (default parameters)")
    validate.add_argument("--out", type=Path, default=Path("validation"), help="report folder")
    validate.add_argument(
        "--signals",
        nargs="+",
        type=C.signal,
        help="compared columns (default: ax, trunk w_y, thigh/shank w_z)",
    )
    validate.add_argument("--overwrite", action="store_true", help="replace an existing report")


def _add_sweep(sub) -> None:
    """The ``sweep`` sub-command's arguments."""
    sweep = sub.add_parser("sweep", help="parameter sweep of braking runs: metrics table, plots")
    sweep.add_argument("spec", type=Path, help="sweep spec YAML (base config, parameters, metrics)")
    sweep.add_argument(
        "--out",
        type=C.output_path,
        default=Path("sweep.parquet"),
        help="results table (Parquet or CSV); finished runs are logged to <out>.runs.jsonl and a "
        "rerun does only the missing ones",
    )
    where = sweep.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler", type=C.scheduler, help="address of a Dask scheduler (tcp://host:8786)"
    )
    where.add_argument(
        "--local-cluster", action="store_true", help="run on a Dask LocalCluster of --workers"
    )
    sweep.add_argument(
        "--workers", type=C.count, default=2, help="local worker processes (default 2)"
    )
    sweep.add_argument("--no-plots", action="store_true", help="write the table only")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing table and its plots (finished runs come from the log)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="scooter-drake", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    for add in (
        _add_simulate,
        _add_check,
        _add_rig,
        _add_tune,
        _add_diagnose,
        _add_validate,
        _add_sweep,
    ):
        add(sub)
    return parser


# --------------------------------------------------------------------------------------------
# Sub-commands
# --------------------------------------------------------------------------------------------


def _sweep(args) -> int:
    from scooter_drake.sweep import load_spec, run_sweep, sweep_summary, write_plots

    spec = load_spec(args.spec)
    C.check_output(args.out, overwrite=args.overwrite, inputs=(args.spec,))
    table = run_sweep(
        spec,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        local_cluster=args.local_cluster,
        progress=not args.quiet,
    )
    figures = [] if args.no_plots else write_plots(table, spec, args.out)
    summary = sweep_summary(spec, args.out)
    print(
        f"wrote {args.out} ({len(table)} runs, {summary['from_cruise']} restarted from a cruise, "
        f"{summary['diverged']} diverged)"
        + (
            f" and {len(figures)} figures ({figures[0].parent}/{args.out.stem}_*.png)"
            if figures
            else ""
        )
    )
    return EXIT_OK


def _tune(args) -> int:
    from scooter_drake.tuning.workflow import tune

    C.check_distinct("--signals", args.signals)
    C.check_distinct("--levels", args.levels)
    C.check_output(
        args.out, overwrite=args.overwrite, inputs=(args.model, args.parameters, args.dataset)
    )
    if args.solver != "ga-ps" and (args.population or args.generations):
        raise ValueError(
            f"--population and --generations set the GA (--solver ga-ps), not {args.solver}"
        )
    options = {}
    if args.population is not None:
        options["population_size"] = args.population
    if args.generations is not None:
        options["max_generations"] = args.generations
    outcome = tune(
        args.dataset,
        args.out,
        model=args.model,
        parameters=args.parameters,
        levels=tuple(args.levels),
        solver=args.solver,
        seed=args.seed,
        workers=args.workers if args.scheduler is None else 1,
        scheduler=args.scheduler,
        options=options or None,
        **({"signals": tuple(args.signals)} if args.signals else {}),
    )
    result = outcome.result
    print(
        f"wrote {args.out}: cost {result.cost:.4f} after {result.n_evaluations} evaluations "
        f"in {outcome.wall_time_s:.0f} s; report in {args.out.stem}_report/"
    )
    return EXIT_OK


def _diagnose(args) -> int:
    from scooter_drake.diagnosis.report import diagnose
    from scooter_drake.tuning.workflow import load_model

    C.check_candidates(args.candidates)
    C.check_distinct("--fit-levels", args.fit_levels)
    C.check_report_folder(args)
    C.check_levels(args.dataset, args.fit_levels, "--fit-levels")
    result = diagnose(
        args.dataset,
        args.out,
        model=load_model(args.model) if args.model else None,
        fit_levels=tuple(args.fit_levels) if args.fit_levels else None,
        candidates=args.candidates,
        workers=args.workers if args.scheduler is None else 1,
        max_effects=args.max_effects,
        onset=args.onset,
        match_speeds=args.match_speeds,
        overwrite=args.overwrite,
        scheduler=args.scheduler,
    )
    found = " + ".join(result.chosen) or "no library effect"
    print(
        f"wrote {args.out}/report.md and verdict.json in {result.wall_time_s:.0f} s; verdict: "
        f"{result.verdict.replace('_', ' ')} ({found}; residual "
        f"{result.remaining_over_floor:.2f} x its floor)"
    )
    return EXIT_OK


def _validate(args) -> int:
    from scooter_drake.tuning.workflow import validate

    C.check_distinct("--signals", args.signals)
    C.check_report_folder(args)
    signals = {"signals": tuple(args.signals)} if args.signals else {}
    tables = validate(args.dataset, args.out, model=args.model, overwrite=args.overwrite, **signals)
    totals = ", ".join(f"{r.level} {r.total_eps:.2f}" for r in tables["totals"].itertuples())
    print(f"wrote {args.out}/report.md; total error per level: {totals}")
    return EXIT_OK


def _rig(args) -> int:
    from scooter_drake.effects import load_checked_config as load_config
    from scooter_drake.runs.rig import RigConfig, timed_rig

    options = {}
    if args.config is not None:
        options["truth"] = load_config(args.config)
    if args.seed is not None:
        options["seed"] = args.seed
    if args.repetitions is not None:
        options["repetitions"] = args.repetitions
    config = RigConfig(**options)
    if args.config is not None and C.same(args.out, args.config):
        raise ValueError(f"{args.out}: is the truth config; choose another --out")
    C.writable_folder(args.out)
    paths, wall = timed_rig(config, args.out, workers=args.workers, overwrite=args.overwrite)
    print(f"wrote {len(paths)} runs to {args.out} in {wall:.1f} s")
    return EXIT_OK


def _simulate_config(args):
    """The config of ``simulate``: the file, then the options, checked together."""
    from scooter_drake.config import check_config
    from scooter_drake.effects import load_checked_config as load_config

    config = load_config(args.config)
    if args.braking is not None:
        config.maneuver.braking_level = args.braking
    if args.time_step is not None:
        config.numerics.time_step_s = args.time_step
    if args.rider is not None:
        config.model.rider = args.rider
    check_config(config, "command line")
    return config


def _simulate(args) -> int:
    from scooter_drake.io import atomic_write, write_frame
    from scooter_drake.simulate import simulate
    from scooter_drake.viz import plot_maneuver, save_figure

    config = _simulate_config(args)
    figure_path = args.figure or args.out.with_suffix(".png")
    for path in (args.out, figure_path, args.replay):
        C.check_output(path, overwrite=args.overwrite, inputs=(args.config,))
    meshcat = None
    if args.meshcat or args.replay:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    frame = simulate(config, meshcat=meshcat, realtime_rate=1.0 if args.meshcat else 0.0)
    write_frame(frame, args.out)
    level = config.maneuver.braking_level
    fig = plot_maneuver(frame, title=f"braking maneuver, S_b = {level:g}")
    save_figure(fig, figure_path)
    if args.replay:
        with atomic_write(args.replay) as handle:
            handle.write(meshcat.StaticHtml())
        print(f"wrote replay {args.replay}")
    t_b = config.maneuver.t_brake_s
    speed_at_brake = float(frame.loc[frame["time_s"] <= t_b, "speed_mps"].iloc[-1])
    print(
        f"wrote {args.out} ({len(frame)} samples) and {figure_path}; "
        f"speed at t_b = {t_b:g} s: {speed_at_brake * 3.6:.2f} km/h"
    )
    if args.meshcat and sys.stdin.isatty():
        input(f"replay at {meshcat.web_url()}; press Enter to quit ")
    return EXIT_OK


def _check(args) -> int:
    from scooter_drake.runs.check import check_path

    print(check_path(args.path))
    return EXIT_OK


HANDLERS = {
    "simulate": _simulate,
    "check": _check,
    "rig": _rig,
    "tune": _tune,
    "validate": _validate,
    "diagnose": _diagnose,
    "sweep": _sweep,
}


def _failure_types() -> tuple[type, ...]:
    """The errors of a job that failed on good input: a diverged simulation (only when the
    simulator was imported), worker processes that kept dying."""
    from scooter_drake.executors import WorkerLostError

    found: list[type] = [WorkerLostError]
    simulate = sys.modules.get("scooter_drake.simulate")
    if simulate is not None:
        found.append(simulate.SimulationDivergedError)
    return tuple(found)


def _report(command: str, err: Exception) -> int:
    """One stderr line for ``err``; its exit code (see the module docstring)."""
    if isinstance(err, OSError | ValueError):
        code, message = EXIT_BAD_INPUT, str(err) or type(err).__name__
    elif isinstance(err, _failure_types()):
        code, message = EXIT_FAILED, str(err)
    else:
        if os.environ.get(TRACEBACK_ENV):
            raise err
        code = EXIT_FAILED
        message = (
            f"internal error ({type(err).__name__}: {err}); please report it "
            f"({TRACEBACK_ENV}=1 shows the traceback)"
        )
    print(f"scooter-drake {command}: {C.one_line(message)}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    # No sub-command: the main job, simulate, with whatever options follow.
    if not argv or (argv[0].startswith("-") and argv[0] not in ("-h", "--help")):
        argv = ["simulate", *argv]
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:  # --help, or a bad argument (its one line is printed)
        return done.code if isinstance(done.code, int) else EXIT_BAD_INPUT
    # Figures are written to files, never shown: a non-interactive backend for every command
    # (set here, not at library import, so a notebook keeps its own backend).
    import matplotlib

    matplotlib.use("Agg")
    try:
        return HANDLERS[args.command](args)
    except KeyboardInterrupt:
        print(f"scooter-drake {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as err:  # noqa: BLE001 - every error becomes one line, never a traceback
        return _report(args.command, err)


if __name__ == "__main__":
    sys.exit(main())
