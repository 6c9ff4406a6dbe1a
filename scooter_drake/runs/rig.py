"""Virtual test rig: a campaign of measured runs produced by a known "truth" model.

The paper's measurements are not public, and a diagnosis of missing effects must be proven on
data whose truth is known. The rig simulates each run of a campaign with a truth configuration
(which may differ from any fitting model: other gains, other parameters, and extra physical
effects added to its Diagram through hooks), then measures it with the sensor models of
:mod:`scooter_drake.runs.sensors` (noise, bias, quantisation, 200 Hz sampling, trigger offset
between the vehicle and body acquisition systems) and writes a data set in the run format.

Run-to-run variation (braking level jitter, braking onset time, initial speed) and sensor noise
are drawn from one seeded generator per run, ``numpy.random.default_rng([seed, level, rep])``,
so a campaign is reproducible file for file and each run is independent of the others.
"""

import copy
import dataclasses
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from scooter_drake.config import SimulationConfig
from scooter_drake.runs.format import RunMetadata
from scooter_drake.runs.io import write_run
from scooter_drake.runs.sensors import RunVariation, SensorConfig, draw_run_variation
from scooter_drake.schema import braking_level_value

# Columns a measurement campaign records (the commands and the true speed are not measured).
NOT_MEASURED = ("throttle", "brake", "speed_mps")


def anatomical_truth() -> SimulationConfig:
    """The default truth model: the paper's maneuver with the anatomical rider (body signals)."""
    config = SimulationConfig()
    config.model.rider = "anatomical"
    return config


@dataclasses.dataclass
class RigConfig:
    """A campaign: which runs, the truth model, the sensors and the run-to-run variation."""

    seed: int = 20260913
    levels: tuple[str, ...] = ("heavy", "medium", "light")
    repetitions: int = 3
    rider_mass_kg: float = 76.0
    truth: SimulationConfig = dataclasses.field(default_factory=anatomical_truth)
    sensors: SensorConfig = dataclasses.field(default_factory=SensorConfig)
    variation: RunVariation = dataclasses.field(default_factory=RunVariation)
    file_format: str = "csv"  # csv or parquet

    def __post_init__(self):
        if self.repetitions < 1:
            raise ValueError(f"rig repetitions = {self.repetitions}: must be >= 1")
        for level in self.levels:
            braking_level_value(level)
        if self.file_format not in ("csv", "parquet"):
            raise ValueError(f"rig file_format = {self.file_format!r}: expected csv or parquet")


@dataclasses.dataclass(frozen=True)
class RigRun:
    """One run of the campaign: its id, level and the values drawn for it."""

    run_id: str
    level: str
    repetition: int
    braking_level: float  # S_b actually applied [-]
    t_brake_s: float  # true braking onset [s]
    cutoff_speed_kmh: float  # motor cut-off, sets the speed at t_b [km/h]
    trigger_offset_s: float  # body clock offset [s]


def plan_campaign(config: RigConfig) -> list[RigRun]:
    """Draw every run's variation (same seed, same plan)."""
    nominal = config.truth
    nominal_speed = nominal.powertrain.cutoff_speed_kmh / 3.6
    step = nominal.numerics.time_step_s
    plan = []
    for level_number, level in enumerate(config.levels):
        for repetition in range(1, config.repetitions + 1):
            rng = np.random.default_rng([config.seed, level_number, repetition, 0])
            draw = draw_run_variation(
                config.variation,
                rng,
                braking_level=braking_level_value(level),
                t_brake_s=nominal.maneuver.t_brake_s,
                initial_speed_mps=nominal_speed,
            )
            plan.append(
                RigRun(
                    run_id=f"{level}_{repetition}",
                    level=level,
                    repetition=repetition,
                    braking_level=draw.braking_level,
                    # on the truth's plant-step grid: the discrete plant applies a lever step at
                    # the first step at or after it, so an onset between two steps would be
                    # logged up to one step (2 ms) early. On the grid, the metadata onset is
                    # the time the brake command really reaches the truth (a lever switch).
                    t_brake_s=round(draw.t_brake_s / step) * step,
                    cutoff_speed_kmh=draw.initial_speed_mps * 3.6,
                    trigger_offset_s=draw.trigger_offset_s,
                )
            )
    return plan


def truth_config(config: RigConfig, run: RigRun) -> SimulationConfig:
    """The truth model's config for one run (the campaign's truth with the run's draws)."""
    truth = copy.deepcopy(config.truth)
    # Log the truth at every plant step: the sensors sample it at their own 200 Hz grid, which is
    # offset from the 5 ms log grid, and interpolating the sharp onset transient (deck a_x, a
    # locking wheel) between 5 ms samples would add an error no sensor makes.
    truth.numerics.log_period_s = truth.numerics.time_step_s
    truth.maneuver.braking_level = run.braking_level
    truth.maneuver.acceleration_s += run.t_brake_s - truth.maneuver.t_brake_s
    truth.powertrain.cutoff_speed_kmh = run.cutoff_speed_kmh
    return truth


def measure_run(
    config: RigConfig,
    run: RigRun,
    out_dir: Path,
    extra_systems: Sequence[Callable] = (),
    *,
    overwrite: bool = False,
) -> Path:
    """Simulate one run with the truth model, measure it and write it; returns the data file."""
    from scooter_drake.runs.sensors import apply_sensors
    from scooter_drake.simulate import simulate

    truth = truth_config(config, run)
    clean = simulate(truth, extra_systems=extra_systems)
    clean = clean.drop(columns=[c for c in NOT_MEASURED if c in clean.columns])
    level_number = config.levels.index(run.level)
    rng = np.random.default_rng([config.seed, level_number, run.repetition, 1])
    measured = apply_sensors(clean, config.sensors, rng, trigger_offset_s=run.trigger_offset_s)
    biases = measured.attrs.get("sensor_biases", {})
    measured.attrs = {}
    meta = RunMetadata(
        run_id=run.run_id,
        braking_level=run.level,
        repetition=run.repetition,
        sampling_rate_hz=config.sensors.sampling_rate_hz,
        rider_mass_kg=config.rider_mass_kg,
        trigger_offset_s=run.trigger_offset_s,
        t_brake_s=run.t_brake_s,
        filtered={},
        notes="virtual test rig: truth model simulated, then measured with noise, bias, "
        "quantisation and trigger offset; t_brake_s is the true onset",
        extra={
            "rig_seed": int(config.seed),
            "truth_braking_level": float(run.braking_level),
            "truth_cutoff_speed_kmh": float(run.cutoff_speed_kmh),
            "truth_time_step_s": float(truth.numerics.time_step_s),
            "sensor_biases": {k: float(v) for k, v in biases.items()},
        },
    )
    path = Path(out_dir) / f"{run.run_id}.{config.file_format}"
    write_run(measured, meta, path, overwrite=overwrite)
    return path


def run_rig(
    config: RigConfig | None = None,
    out_dir: str | Path = "rig_data",
    *,
    extra_systems: Sequence[Callable] = (),
    workers: int = 1,
    overwrite: bool = False,
    progress: bool = True,
) -> list[Path]:
    """Write the whole campaign to ``out_dir``; returns the data files in plan order.

    ``workers`` > 1 runs the simulations in that many processes (each builds its own diagram;
    ``extra_systems`` hooks must then be picklable, e.g. module-level functions).
    """
    from tqdm import tqdm

    config = config or RigConfig()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plan = plan_campaign(config)
    own = {f"{run.run_id}.{ext}" for run in plan for ext in (config.file_format, "yaml")}
    foreign = sorted(
        p.name
        for p in out_dir.iterdir()
        if p.is_file() and not p.name.startswith(".") and p.name not in own | {"dataset.yaml"}
    )
    if foreign:
        raise FileExistsError(
            f"{out_dir} holds other files ({', '.join(foreign[:3])}): the rig writes its data "
            "set into a new or empty folder, never among other files"
        )
    if not overwrite:
        existing = [
            out_dir / f"{run.run_id}.{ext}"
            for run in plan
            for ext in (config.file_format, "yaml")
            if (out_dir / f"{run.run_id}.{ext}").exists()
        ]
        if existing:
            raise FileExistsError(
                f"{existing[0]} exists: the rig never overwrites a data set (pass overwrite)"
            )
    bar = tqdm(total=len(plan), desc="virtual rig", unit="run", disable=not progress)
    paths: list[Path] = []
    if workers <= 1:
        for run in plan:
            paths.append(measure_run(config, run, out_dir, extra_systems, overwrite=overwrite))
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [
                pool.submit(measure_run, config, run, out_dir, extra_systems, overwrite=overwrite)
                for run in plan
            ]
            for future in futures:
                paths.append(future.result())
                bar.update()
    bar.close()
    return paths


def timed_rig(*args, **kwargs) -> tuple[list[Path], float]:
    """:func:`run_rig` and its wall time [s]."""
    start = time.perf_counter()
    paths = run_rig(*args, **kwargs)
    return paths, time.perf_counter() - start
