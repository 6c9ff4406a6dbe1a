"""Command line: ``scooter-drake SUBCOMMAND ...``. Argument parsing only; the work is elsewhere.

Sub-commands
------------
simulate   run a braking maneuver and write its DataFrame (CSV/Parquet) and a figure (PNG)
check      validate a measured run or a data set folder and print a summary
rig        virtual test rig: write a measured campaign (3 levels x 3 repetitions) from a truth model
tune       tune the rider's joint gains to a measured data set (paper section 3.2)
validate   compare a model with a measured data set: the paper's errors, Pearson R, RMS, figures
sweep      run a grid or random sample of braking runs from a spec YAML: metrics table and plots
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr, no usage dump, no traceback."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _braking_level(text: str) -> float:
    from scooter_drake.schema import braking_level_value

    try:
        return braking_level_value(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def _output_path(text: str) -> Path:
    path = Path(text)
    if path.suffix.lower() not in (".csv", ".parquet", ".pq"):
        raise argparse.ArgumentTypeError(f"{text!r}: output must end in .csv or .parquet")
    return path


def _add_simulate(sub) -> None:
    """The ``simulate`` sub-command's arguments."""
    sim = sub.add_parser("simulate", help="simulate a braking maneuver")
    sim.add_argument(
        "--braking",
        type=_braking_level,
        default=None,
        help="braking level: heavy (S_b = 1), medium (0.5), light (0.2) or a number in [0, 1]; "
        "default heavy",
    )
    sim.add_argument(
        "--config", type=Path, help="simulation config YAML (fields override defaults)"
    )
    sim.add_argument("--out", type=_output_path, default=Path("run.csv"), help="CSV or Parquet")
    sim.add_argument("--figure", type=Path, help="figure path (default: --out with .png)")
    sim.add_argument("--time-step", type=_positive_float, help="plant time step [s]")
    sim.add_argument(
        "--rider",
        choices=("lumped", "anatomical"),
        help="rider model: lumped rigid body (default) or the paper's 14-body anatomical rider",
    )
    sim.add_argument(
        "--meshcat", action="store_true", help="show the maneuver live in Meshcat (browser)"
    )
    sim.add_argument("--replay", type=Path, help="write a self-contained HTML replay here")


def _add_check(sub) -> None:
    """The ``check`` sub-command's arguments."""
    check = sub.add_parser("check", help="validate a measured run or data set")
    check.add_argument("path", type=Path, help="run file (CSV/Parquet with YAML sidecar) or folder")


def _add_rig(sub) -> None:
    """The ``rig`` sub-command's arguments."""
    rig = sub.add_parser("rig", help="write a virtual measured campaign")
    rig.add_argument("--out", type=Path, default=Path("rig_data"), help="data set folder")
    rig.add_argument("--seed", type=int, default=None, help="random seed (default fixed)")
    rig.add_argument("--repetitions", type=int, default=None, help="runs per level (default 3)")
    rig.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    rig.add_argument(
        "--config", type=Path, help="truth simulation config YAML (default: anatomical rider)"
    )
    rig.add_argument("--overwrite", action="store_true", help="replace an existing data set")


def _add_tune(sub) -> None:
    """The ``tune`` sub-command's arguments."""
    tune = sub.add_parser("tune", help="tune the rider gains to a measured data set")
    tune.add_argument("dataset", type=Path, help="data set folder")
    tune.add_argument("--out", type=Path, default=Path("tuned.yaml"), help="tuned parameter set")
    tune.add_argument("--model", type=Path, help="starting model YAML (default parameters)")
    tune.add_argument("--parameters", type=Path, help="decision variables YAML (default: 12 gains)")
    tune.add_argument("--solver", choices=("ga-ps", "cmaes", "bobyqa"), default="ga-ps")
    tune.add_argument("--levels", nargs="+", default=["heavy"], help="levels tuned on, or all")
    tune.add_argument("--seed", type=int, default=0)
    where = tune.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=2, help="local worker processes")
    where.add_argument("--scheduler", help="address of a Dask scheduler (tcp://host:8786)")
    tune.add_argument(
        "--signals", nargs="+", help="compared columns (default: ax, trunk w_y, thigh/shank w_z)"
    )
    tune.add_argument("--population", type=int, help="GA population (default 120, Table 7)")
    tune.add_argument("--generations", type=int, help="GA generations (default 20, Table 7)")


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
    diagnose.add_argument("--fit-levels", nargs="+", default=["heavy"], help="levels fitted on")
    diagnose.add_argument(
        "--candidates", nargs="+", help="effects to try (default: all but lumbar_compliance)"
    )
    diagnose.add_argument("--workers", type=int, default=2, help="parallel processes")
    diagnose.add_argument(
        "--max-effects", type=int, default=2, help="forward-selection steps (effects to add)"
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
    validate.add_argument("--overwrite", action="store_true", help="replace an existing report")


def _add_sweep(sub) -> None:
    """The ``sweep`` sub-command's arguments."""
    sweep = sub.add_parser("sweep", help="parameter sweep of braking runs: metrics table, plots")
    sweep.add_argument("spec", type=Path, help="sweep spec YAML (base config, parameters, metrics)")
    sweep.add_argument(
        "--out",
        type=_output_path,
        default=Path("sweep.parquet"),
        help="results table (Parquet or CSV); finished runs are logged to <out>.runs.jsonl and a "
        "rerun does only the missing ones",
    )
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a Dask scheduler (tcp://host:8786)")
    where.add_argument(
        "--local-cluster", action="store_true", help="run on a Dask LocalCluster of --workers"
    )
    sweep.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    sweep.add_argument("--no-plots", action="store_true", help="write the table only")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="scooter-drake", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    _add_simulate(sub)
    _add_check(sub)
    _add_rig(sub)
    _add_tune(sub)
    _add_diagnose(sub)
    _add_validate(sub)
    _add_sweep(sub)
    return parser


def _sweep(args) -> int:
    from scooter_drake.simulate import SimulationDivergedError
    from scooter_drake.sweep import load_spec, run_sweep, sweep_summary, write_plots

    if args.workers < 1:
        print("scooter-drake sweep: --workers must be >= 1", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        spec = load_spec(args.spec)
    except (OSError, ValueError) as err:
        print(f"scooter-drake sweep: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        table = run_sweep(
            spec,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            local_cluster=args.local_cluster,
            progress=not args.quiet,
        )
    except (OSError, ValueError) as err:
        print(f"scooter-drake sweep: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationDivergedError as err:
        print(f"scooter-drake sweep: {err}", file=sys.stderr)
        return EXIT_FAILED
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
    return 0


def _tune(args) -> int:
    from scooter_drake.runs import RunFormatError
    from scooter_drake.tuning.workflow import tune

    options = {}
    if args.population is not None:
        options["population_size"] = args.population
    if args.generations is not None:
        options["max_generations"] = args.generations
    try:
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
    except (OSError, ValueError, RunFormatError) as err:
        print(f"scooter-drake tune: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    result = outcome.result
    print(
        f"wrote {args.out}: cost {result.cost:.4f} after {result.n_evaluations} evaluations "
        f"in {outcome.wall_time_s:.0f} s; report in {args.out.stem}_report/"
    )
    return 0


def _diagnose(args) -> int:
    from scooter_drake.diagnosis.report import diagnose
    from scooter_drake.runs import RunFormatError
    from scooter_drake.tuning.workflow import load_model

    try:
        result = diagnose(
            args.dataset,
            args.out,
            model=load_model(args.model) if args.model else None,
            fit_levels=tuple(args.fit_levels),
            candidates=args.candidates,
            workers=args.workers,
            max_effects=args.max_effects,
            onset=args.onset,
            match_speeds=args.match_speeds,
            overwrite=args.overwrite,
        )
    except (OSError, ValueError, RunFormatError) as err:
        print(f"scooter-drake diagnose: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    found = " + ".join(result.chosen) or "no library effect"
    print(
        f"wrote {args.out}/report.md and verdict.json in {result.wall_time_s:.0f} s; verdict: "
        f"{result.verdict.replace('_', ' ')} ({found}; residual "
        f"{result.remaining_over_floor:.2f} x its floor)"
    )
    return 0


def _validate(args) -> int:
    from scooter_drake.runs import RunFormatError
    from scooter_drake.tuning.workflow import validate

    try:
        tables = validate(args.dataset, args.out, model=args.model, overwrite=args.overwrite)
    except (OSError, ValueError, RunFormatError) as err:
        print(f"scooter-drake validate: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    totals = ", ".join(f"{r.level} {r.total_eps:.2f}" for r in tables["totals"].itertuples())
    print(f"wrote {args.out}/report.md; total error per level: {totals}")
    return 0


def _rig(args) -> int:
    from scooter_drake.effects import load_checked_config as load_config
    from scooter_drake.runs.rig import RigConfig, timed_rig

    try:
        options = {}
        if args.config is not None:
            options["truth"] = load_config(args.config)
        if args.seed is not None:
            options["seed"] = args.seed
        if args.repetitions is not None:
            options["repetitions"] = args.repetitions
        config = RigConfig(**options)
        paths, wall = timed_rig(config, args.out, workers=args.workers, overwrite=args.overwrite)
    except (OSError, ValueError) as err:
        print(f"scooter-drake rig: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"wrote {len(paths)} runs to {args.out} in {wall:.1f} s")
    return 0


def _simulate(args) -> int:
    from scooter_drake.effects import load_checked_config as load_config
    from scooter_drake.io import write_frame
    from scooter_drake.simulate import SimulationDivergedError, simulate
    from scooter_drake.viz import plot_maneuver, save_figure

    try:
        config = load_config(args.config)
    except (OSError, ValueError) as err:
        print(f"scooter-drake simulate: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.braking is not None:
        config.maneuver.braking_level = args.braking
    if args.time_step is not None:
        config.numerics.time_step_s = args.time_step
    if args.rider is not None:
        config.model.rider = args.rider
    meshcat = None
    if args.meshcat or args.replay:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    try:
        frame = simulate(config, meshcat=meshcat, realtime_rate=1.0 if args.meshcat else 0.0)
    except (SimulationDivergedError, ValueError) as err:
        print(f"scooter-drake simulate: {err}", file=sys.stderr)
        return EXIT_FAILED
    write_frame(frame, args.out)
    figure_path = args.figure or args.out.with_suffix(".png")
    level = config.maneuver.braking_level
    fig = plot_maneuver(frame, title=f"braking maneuver, S_b = {level:g}")
    save_figure(fig, figure_path)
    if args.replay:
        from scooter_drake.io import atomic_write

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
    return 0


def _check(args) -> int:
    from scooter_drake.runs import RunFormatError
    from scooter_drake.runs.check import check_path

    try:
        print(check_path(args.path))
    except (RunFormatError, OSError) as err:
        print(f"scooter-drake check: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    # No sub-command: the main job, simulate, with whatever options follow.
    if not argv or (argv[0].startswith("-") and argv[0] not in ("-h", "--help")):
        argv = ["simulate", *argv]
    args = parser.parse_args(argv)
    # Figures are written to files, never shown: a non-interactive backend for every command
    # (set here, not at library import, so a notebook keeps its own backend).
    import matplotlib

    matplotlib.use("Agg")
    handlers = {
        "simulate": _simulate,
        "check": _check,
        "rig": _rig,
        "tune": _tune,
        "validate": _validate,
        "diagnose": _diagnose,
        "sweep": _sweep,
    }
    return handlers[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
