"""Parameter sweeps: a grid or a seeded random sample of braking runs, one table of metrics.

``scooter-drake sweep SPEC.yaml --out results.parquet`` and :func:`run_sweep` run every point of
a sweep spec, compute the braking metrics of each run (:mod:`scooter_drake.evaluation.metrics`) and write
one tidy table: one row per run, ``run_id``, one column per swept parameter and one per metric
(SI names), in plan order.

Spec (YAML; :func:`load_spec`)::

    base: base_config.yaml        # simulation config YAML (relative to the spec file), or inline:
    # base: {model: {rider: lumped}, maneuver: {braking_s: 12.0}}
    design: grid                  # grid (every combination) or random (seeded sample)
    samples: 50                   # random only: number of runs
    seed: 0                       # random only
    parameters:
      - {name: braking_level, values: [0.2, 0.5, 1.0]}          # path from the alias table
      - {name: rider_mass_kg, linspace: [60, 95, 3]}             # derived: lumped rider mass
      - {name: kp_ankle, path: model.rider_gains.ankle_flexion.0, values: [2.2, 20.0]}
      # random design: distribution uniform (lower, upper) or normal (mean, std, optional
      # lower/upper: truncated by resampling), or values (drawn with equal probability)
      - {name: rear_Nm, path: powertrain.rear_brake_torque_Nm, distribution: normal,
         mean: 30, std: 3, lower: 20, upper: 40}
    metrics: [stopping_distance_m, mfdd_mps2]   # default: every metric of braking_metrics
    plots: [stopping_distance_m]                # metrics plotted by the CLI (default: 2 first)

A parameter's ``path`` is a dotted path into :class:`~scooter_drake.config.SimulationConfig`
(``maneuver.braking_level``, ``powertrain.front_brake_torque_Nm``,
``model.rider_gains.<dof>.0``, ``effects.<effect>.<parameter>``: the effect entry is created and
must be registered in :func:`scooter_drake.effects.registry`), or a derived quantity:

* ``brake_split``: front share of the total brake torque, at the base config's total
  (``front = s T``, ``rear = (1 - s) T``, ``T = front + rear``);
* ``rider_mass_kg``: mass of the lumped rider (``model.rider == "lumped"``). The model file is
  rewritten with every link's mass and inertia scaled by ``m / m_file`` (same radii of gyration,
  same centre of mass) into a cache folder, ``<system temp>/scooter_drake/riders``, under a name
  carrying the content's SHA-256 (written atomically; an existing file is reused), and
  ``model.lumped_rider_sdf`` points at it. The anatomical rider has no single mass parameter
  (14 segments at one density) and is refused.

Without ``path`` the name is looked up in :data:`ALIASES` (``braking_level``,
``front_brake_torque_Nm``, ``rear_brake_torque_Nm``, ``brake_split``, ``rider_mass_kg``,
``road_friction`` = ``effects.road_friction.level``, ``initial_speed_kmh`` =
``powertrain.cutoff_speed_kmh``, ``time_step_s``).

Execution. Runs whose parameters act only after the braking onset (:data:`POST_ONSET_PATHS`:
braking level and duration, brake torques, brake split) share a cruise: the runs are grouped by
the values of the other parameters, each group of two or more runs simulates its cruise once
(:func:`scooter_drake.simulate.cruise_state`, 0.5 s before the onset) and restarts every braking
run from it (:func:`scooter_drake.simulate.simulate_from`); a group of one is simulated from rest.
Which way a run goes depends on the whole plan only, so a resumed sweep computes every run
exactly as an uninterrupted one. Cruises and runs go through
:func:`scooter_drake.executors.make_executor` (local processes, or Dask: a scheduler
address or a ``LocalCluster``).

Resuming. Every finished run is appended (flushed, fsync-ed) to ``<out>.runs.jsonl``, one JSON
line with the spec's fingerprint, the run id, its parameter values, metrics, wall time and worker.
Started again with the same spec and output, a sweep reads the log (a truncated last line, from a
kill mid-write, is dropped), runs only what is missing and writes the table (atomically: temporary
file, then rename). A log written by another spec is refused rather than mixed in.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import os
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from scooter_drake.config import SimulationConfig, dump_config, resolve_model_path, validate
from scooter_drake.io import content_addressed_file

__all__ = [
    "ALIASES",
    "DERIVED",
    "POST_ONSET_PATHS",
    "SweepParameter",
    "SweepSpec",
    "load_spec",
    "plan_runs",
    "build_config",
    "simulate_point",
    "run_sweep",
    "write_plots",
    "checkpoint_path",
    "scaled_rider_sdf",
    "METRIC_NAMES",
]

DERIVED = ("brake_split", "rider_mass_kg")
ALIASES = {
    "braking_level": "maneuver.braking_level",
    "braking_s": "maneuver.braking_s",
    "front_brake_torque_Nm": "powertrain.front_brake_torque_Nm",
    "rear_brake_torque_Nm": "powertrain.rear_brake_torque_Nm",
    "brake_split": "brake_split",
    "rider_mass_kg": "rider_mass_kg",
    "road_friction": "effects.road_friction.level",
    "initial_speed_kmh": "powertrain.cutoff_speed_kmh",
    "time_step_s": "numerics.time_step_s",
}
# Parameters that act only once the brake lever moves (t >= t_b): runs differing only in them
# restart from one cruise state.
POST_ONSET_PATHS = (
    "maneuver.braking_level",
    "maneuver.braking_s",
    "powertrain.front_brake_torque_Nm",
    "powertrain.rear_brake_torque_Nm",
    "brake_split",
)
CRUISE_LEAD_S = 0.5  # cruise snapshot this long before the onset
RIDER_CACHE_SUBDIR = ("scooter_drake", "riders")
DESIGNS = ("grid", "random")
DISTRIBUTIONS = ("uniform", "normal")
DEFAULT_PLOT_METRICS = ("stopping_distance_m", "mfdd_mps2", "peak_decel_mps2")


def _metric_names() -> tuple[str, ...]:
    """Keys of :func:`braking_metrics` (from a tiny synthetic run)."""
    from scooter_drake.evaluation.metrics import braking_metrics

    t = np.linspace(0.0, 2.0, 21)
    frame = pd.DataFrame({"time_s": t, "speed_mps": np.maximum(5.0 - 5.0 * t, 0.0)})
    return tuple(braking_metrics(frame, 0.0))


METRIC_NAMES = _metric_names()


# --------------------------------------------------------------------------------------------
# Spec
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SweepParameter:
    """One swept quantity: a column ``name`` written at ``path`` (config path or derived)."""

    name: str
    path: str
    values: tuple[float, ...] = ()  # grid values, or the choices of a random draw
    distribution: str = ""  # random: uniform | normal (empty: draw from values)
    lower: float | None = None
    upper: float | None = None
    mean: float | None = None
    std: float | None = None
    unit: str = ""

    @property
    def post_onset(self) -> bool:
        return self.path in POST_ONSET_PATHS


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep spec (see the module docstring)."""

    base: SimulationConfig
    parameters: tuple[SweepParameter, ...]
    design: str = "grid"
    samples: int = 0
    seed: int = 0
    metrics: tuple[str, ...] = METRIC_NAMES
    plots: tuple[str, ...] = ()
    source: str = "<inline>"

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    def fingerprint(self) -> str:
        """SHA-256 of everything that determines the results (base config, plan, metrics)."""
        text = json.dumps(
            {
                "base": dump_config(self.base),
                "parameters": [dataclasses.asdict(p) for p in self.parameters],
                "design": self.design,
                "samples": self.samples,
                "seed": self.seed,
                "metrics": list(self.metrics),
            },
            sort_keys=True,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{where} = {value!r}: expected a number")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{where} = {value!r}: must be finite")
    return value


def _load_base(base: Any, folder: Path, where: str) -> SimulationConfig:
    from pydrake.common.yaml import yaml_load_typed

    from scooter_drake.effects import active_effects
    from scooter_drake.effects import load_checked_config as load_config

    if base is None:
        return SimulationConfig()
    if isinstance(base, str | Path):
        path = Path(base).expanduser()
        return load_config(path if path.is_absolute() else folder / path)
    if not isinstance(base, Mapping):
        raise ValueError(f"{where}: base must be a config file path or a mapping, got {base!r}")
    try:
        config = yaml_load_typed(
            schema=SimulationConfig,
            data=yaml.safe_dump(dict(base)),
            defaults=SimulationConfig(),
        )
        validate(config)
        active_effects(config)
    except (RuntimeError, ValueError, TypeError, AssertionError) as err:
        raise ValueError(f"{where}: invalid base config: {err}") from None
    return config


_PARAMETER_KEYS = {
    "name",
    "path",
    "values",
    "linspace",
    "distribution",
    "lower",
    "upper",
    "mean",
    "std",
    "unit",
}


def _parse_parameter(entry: Any, number: int, design: str, where: str) -> SweepParameter:
    label = f"{where}: parameters[{number}]"
    if not isinstance(entry, Mapping):
        raise ValueError(f"{label} must be a mapping, got {entry!r}")
    unknown = sorted(set(entry) - _PARAMETER_KEYS)
    if unknown:
        raise ValueError(f"{label}: unknown key(s) {unknown}; known: {sorted(_PARAMETER_KEYS)}")
    name = entry.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"{label}: needs a name")
    label = f"{where}: parameter {name!r}"
    path = entry.get("path") or ALIASES.get(name)
    if not path:
        raise ValueError(
            f"{label}: give a path (dotted config path) or use a known name: {sorted(ALIASES)}"
        )
    values: tuple[float, ...] = ()
    if "values" in entry and "linspace" in entry:
        raise ValueError(f"{label}: give values or linspace, not both")
    if "values" in entry:
        raw = entry["values"]
        if not isinstance(raw, list) or not raw:
            raise ValueError(f"{label}: values must be a non-empty list, got {raw!r}")
        values = tuple(_number(f"{label} value", v) for v in raw)
    elif "linspace" in entry:
        raw = entry["linspace"]
        if not (isinstance(raw, list) and len(raw) == 3):
            raise ValueError(f"{label}: linspace must be [start, stop, count], got {raw!r}")
        start, stop = (_number(f"{label} linspace", v) for v in raw[:2])
        count = raw[2]
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ValueError(f"{label}: linspace count must be an integer >= 1, got {count!r}")
        # 12 significant digits: 0.6, not linspace's 0.6000000000000001
        values = tuple(float(f"{v:.12g}") for v in np.linspace(start, stop, count))
    if len(set(values)) != len(values):
        raise ValueError(f"{label}: repeated values {list(values)}")
    bounds = ("lower", "upper", "mean", "std")
    fields = {k: _number(f"{label} {k}", entry[k]) for k in bounds if k in entry}
    distribution = entry.get("distribution", "")
    if design == "grid":
        if not values:
            raise ValueError(f"{label}: a grid parameter needs values or linspace")
        if distribution or fields:
            raise ValueError(f"{label}: distribution and bounds belong to a random design")
    else:
        if values and distribution:
            raise ValueError(f"{label}: give values (choices) or a distribution, not both")
        if not values:
            if distribution not in DISTRIBUTIONS:
                raise ValueError(
                    f"{label}: distribution = {distribution!r}: expected one of {DISTRIBUTIONS}"
                    " (or values to choose from)"
                )
            if distribution == "uniform":
                if set(fields) != {"lower", "upper"}:
                    raise ValueError(f"{label}: a uniform distribution needs lower and upper")
            else:
                if not {"mean", "std"} <= set(fields) or not set(fields) <= {
                    "mean",
                    "std",
                    "lower",
                    "upper",
                }:
                    raise ValueError(
                        f"{label}: a normal distribution needs mean and std (lower, upper optional)"
                    )
                if fields["std"] <= 0:
                    raise ValueError(f"{label}: std = {fields['std']} must be > 0")
            lo, hi = fields.get("lower", -math.inf), fields.get("upper", math.inf)
            if not lo < hi:
                raise ValueError(f"{label}: needs lower < upper, got [{lo}, {hi}]")
            if distribution == "normal" and not lo <= fields["mean"] <= hi:
                raise ValueError(f"{label}: mean {fields['mean']} outside [{lo}, {hi}]")
    unit = entry.get("unit", "")
    return SweepParameter(
        name=name,
        path=str(path),
        values=values,
        distribution=str(distribution),
        unit=str(unit),
        **fields,
    )


def load_spec(source: str | Path | Mapping) -> SweepSpec:
    """Parse a sweep spec from a YAML file or a mapping; every error names the field."""
    if isinstance(source, Mapping):
        data, folder, where = dict(source), Path.cwd(), "sweep spec"
    else:
        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"sweep spec {str(path)!r} not found")
        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as err:
            raise ValueError(f"{path}: not valid YAML: {err}") from None
        folder, where = path.resolve().parent, str(path)
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: a sweep spec is a mapping (base, design, parameters, ...)")
    known = {"base", "design", "samples", "seed", "parameters", "metrics", "plots", "name"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; known: {sorted(known)}")
    design = data.get("design", "grid")
    if design not in DESIGNS:
        raise ValueError(f"{where}: design = {design!r}: expected one of {DESIGNS}")
    samples, seed = data.get("samples", 0), data.get("seed", 0)
    if design == "random":
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ValueError(f"{where}: samples = {samples!r}: a random design needs samples >= 1")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ValueError(f"{where}: seed = {seed!r}: expected an integer")
    elif "samples" in data or "seed" in data:
        raise ValueError(f"{where}: samples and seed belong to a random design")
    raw_parameters = data.get("parameters")
    if not isinstance(raw_parameters, list) or not raw_parameters:
        raise ValueError(f"{where}: parameters must be a non-empty list")
    parameters = tuple(
        _parse_parameter(entry, i, design, where) for i, entry in enumerate(raw_parameters)
    )
    for attr in ("name", "path"):
        seen = [getattr(p, attr) for p in parameters]
        duplicates = sorted({s for s in seen if seen.count(s) > 1})
        if duplicates:
            raise ValueError(f"{where}: parameter {attr}(s) {duplicates} appear twice")
    paths = {p.path for p in parameters}
    if "brake_split" in paths and paths & {
        "powertrain.front_brake_torque_Nm",
        "powertrain.rear_brake_torque_Nm",
    }:
        raise ValueError(
            f"{where}: brake_split sets both brake torques; do not sweep them at the same time"
        )
    reserved = {"run_id", *METRIC_NAMES}
    clash = sorted(reserved & {p.name for p in parameters})
    if clash:
        raise ValueError(f"{where}: parameter name(s) {clash} clash with the table's columns")
    metrics = data.get("metrics", list(METRIC_NAMES))
    if isinstance(metrics, str):
        metrics = [metrics]
    if not isinstance(metrics, list) or not metrics:
        raise ValueError(f"{where}: metrics must be a non-empty list")
    bad = [m for m in metrics if m not in METRIC_NAMES]
    if bad:
        raise ValueError(f"{where}: unknown metric(s) {bad}; known: {list(METRIC_NAMES)}")
    plots = data.get("plots")
    if plots is None:
        plots = [m for m in DEFAULT_PLOT_METRICS if m in metrics][:2] or [
            m for m in metrics if m not in ("brakes", "stopped", "passes_min_decel")
        ][:1]
    if isinstance(plots, str):
        plots = [plots]
    bad = [m for m in plots if m not in metrics]
    if bad:
        raise ValueError(f"{where}: plots {bad} are not among the metrics {list(metrics)}")
    spec = SweepSpec(
        base=_load_base(data.get("base"), folder, where),
        parameters=parameters,
        design=design,
        samples=int(samples),
        seed=int(seed),
        metrics=tuple(metrics),
        plots=tuple(plots),
        source=where,
    )
    # Every parameter must apply to the base config: check one point now (in this process).
    first = plan_runs(spec)[0]
    try:
        build_config(spec.base, spec.parameters, first["values"])
    except (ValueError, FileNotFoundError) as err:
        raise ValueError(f"{where}: {err}") from None
    return spec


# --------------------------------------------------------------------------------------------
# Plan
# --------------------------------------------------------------------------------------------


def _draw(parameter: SweepParameter, rng: np.random.Generator, n: int) -> np.ndarray:
    if parameter.values:
        return np.asarray(parameter.values)[rng.integers(len(parameter.values), size=n)]
    lo = parameter.lower if parameter.lower is not None else -math.inf
    hi = parameter.upper if parameter.upper is not None else math.inf
    if parameter.distribution == "uniform":
        return rng.uniform(lo, hi, size=n)
    out = rng.normal(parameter.mean, parameter.std, size=n)
    for _ in range(1000):  # truncated normal: redraw what falls outside the bounds
        bad = (out < lo) | (out > hi)
        if not bad.any():
            return out
        out[bad] = rng.normal(parameter.mean, parameter.std, size=int(bad.sum()))
    raise ValueError(f"parameter {parameter.name!r}: bounds [{lo}, {hi}] too narrow to sample")


def plan_runs(spec: SweepSpec) -> list[dict]:
    """Every run of the sweep, in table order: ``{"run_id": str, "values": {name: float}}``.

    Grid: every combination, the last parameter varying fastest. Random: ``samples`` draws from
    ``numpy.random.default_rng(seed)``, parameters drawn one after another in spec order.
    """
    names = spec.names
    if spec.design == "grid":
        points = list(itertools.product(*(p.values for p in spec.parameters)))
    else:
        rng = np.random.default_rng(spec.seed)
        columns = [_draw(p, rng, spec.samples) for p in spec.parameters]
        points = list(zip(*columns, strict=True))
    width = max(4, len(str(len(points) - 1)))
    return [
        {
            "run_id": f"run_{i:0{width}d}",
            "values": {n: float(v) for n, v in zip(names, point, strict=True)},
        }
        for i, point in enumerate(points)
    ]


# --------------------------------------------------------------------------------------------
# Configs
# --------------------------------------------------------------------------------------------


def _rider_cache() -> Path:
    return Path(tempfile.gettempdir()).joinpath(*RIDER_CACHE_SUBDIR)


def scaled_rider_sdf(source: str | Path, mass_kg: float) -> Path:
    """The rider model ``source`` with total mass ``mass_kg`` (every link's mass and inertia
    scaled by one factor), written once to the cache folder; returns its path."""
    mass_kg = float(mass_kg)
    if not (math.isfinite(mass_kg) and mass_kg > 0):
        raise ValueError(f"rider_mass_kg = {mass_kg!r}: must be > 0")
    source = Path(source)
    root = ET.fromstring(source.read_text())
    masses = root.findall(".//link/inertial/mass")
    if not masses:
        raise ValueError(f"{source}: no <link><inertial><mass> to scale")
    total = sum(float(m.text) for m in masses)
    factor = mass_kg / total
    for inertial in root.findall(".//link/inertial"):
        mass = inertial.find("mass")
        mass.text = repr(float(mass.text) * factor)
        inertia = inertial.find("inertia")
        if inertia is not None:
            for element in inertia:
                element.text = repr(float(element.text) * factor)
    body = ET.tostring(root, encoding="unicode")
    text = (
        '<?xml version="1.0"?>\n'
        f"<!-- {source.name} scaled to {mass_kg!r} kg (x {factor!r}: masses and inertias; same "
        "centre of mass and radii of gyration) by scooter_drake.sweep -->\n"
        f"{body}\n"
    )
    stem = f"{source.stem.split('-mass-')[0]}-mass"
    return content_addressed_file(_rider_cache(), stem, ".sdf", text)


def _set_effect(config: SimulationConfig, path: str, value: float) -> SimulationConfig:
    from scooter_drake.effects import registry

    segments = path.split(".")
    if len(segments) != 3:
        raise ValueError(f"path {path!r}: expected effects.<effect>.<parameter>")
    _, effect, name = segments
    known = registry()
    if effect not in known:
        raise ValueError(
            f"path {path!r}: effect {effect!r} is not registered; known: {sorted(known)}"
        )
    names = [p.name for p in known[effect].parameters]
    if name not in names:
        raise ValueError(f"path {path!r}: effect {effect!r} has no parameter {name!r}: {names}")
    config = copy.deepcopy(config)
    config.effects = dict(config.effects)
    config.effects[effect] = {**config.effects.get(effect, {}), name: float(value)}
    known[effect].validate(config.effects[effect])  # bounds, naming the value
    return config


def build_config(
    base: SimulationConfig, parameters: Sequence[SweepParameter], values: Mapping[str, float]
) -> SimulationConfig:
    """``base`` with the swept ``values`` written (config paths first, then derived ones)."""
    from scooter_drake.effects import active_effects
    from scooter_drake.parameters import set_path

    config = copy.deepcopy(base)
    derived = []
    for p in parameters:
        value = float(values[p.name])
        if p.path in DERIVED:
            derived.append((p, value))
        elif p.path.startswith("effects."):
            config = _set_effect(config, p.path, value)
        else:
            config = set_path(config, p.path, value)
    for p, value in derived:
        if p.path == "brake_split":
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"parameter {p.name!r}: brake_split = {value} outside [0, 1]")
            train = config.powertrain
            total = train.front_brake_torque_Nm + train.rear_brake_torque_Nm
            config.powertrain = dataclasses.replace(
                train, front_brake_torque_Nm=value * total, rear_brake_torque_Nm=(1 - value) * total
            )
        elif p.path == "rider_mass_kg":
            if config.model.rider != "lumped":
                raise ValueError(
                    f"parameter {p.name!r}: rider_mass_kg needs model.rider = lumped (the "
                    f"anatomical rider's mass is spread over 14 segments), got "
                    f"{config.model.rider!r}"
                )
            source = resolve_model_path(config.model.lumped_rider_sdf)
            config.model = dataclasses.replace(
                config.model, lumped_rider_sdf=str(scaled_rider_sdf(source, value))
            )
    validate(config)
    active_effects(config)
    return config


def _brakes_used(config: SimulationConfig) -> str:
    front = config.powertrain.front_brake_torque_Nm > 0
    rear = config.powertrain.rear_brake_torque_Nm > 0
    return "front" if front and not rear else "rear" if rear and not front else "both"


def _metrics(frame: pd.DataFrame, config: SimulationConfig, names: Sequence[str]) -> dict:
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


def simulate_point(spec: SweepSpec, values: Mapping[str, float]) -> pd.DataFrame:
    """The full simulation (from rest) of one point of the sweep: its time series."""
    from scooter_drake.simulate import simulate

    return simulate(build_config(spec.base, spec.parameters, values))


# --------------------------------------------------------------------------------------------
# Worker tasks (module level: they pickle)
# --------------------------------------------------------------------------------------------


def _cruise_task(task: dict):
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
    from scooter_drake.executors import worker_id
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


def _missing(name: str):
    return {"brakes": "", "stopped": False, "passes_min_decel": False}.get(name, math.nan)


# --------------------------------------------------------------------------------------------
# Checkpoint
# --------------------------------------------------------------------------------------------


def checkpoint_path(out: str | Path) -> Path:
    """``<out>.runs.jsonl``: the append-only log of finished runs."""
    out = Path(out)
    return out.with_name(out.name + ".runs.jsonl")


class RunLog:
    """Append-only JSON-lines log of finished runs (one line per run, fsync-ed)."""

    def __init__(self, path: Path, fingerprint: str):
        self.path = Path(path)
        self.fingerprint = fingerprint
        self.records: dict[str, dict] = {}
        self.n_loaded = 0
        self._lock = threading.Lock()
        self._load()
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115

    def _load(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        good_end = data.rfind(b"\n") + 1
        if good_end < len(data):  # killed mid-line: cut the partial line
            with open(self.path, "r+b") as handle:
                handle.truncate(good_end)
                handle.flush()
                os.fsync(handle.fileno())
        for number, line in enumerate(data[:good_end].decode("utf-8").splitlines(), start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
                spec = record["spec"]
                run_id = record["run_id"]
            except (ValueError, KeyError, TypeError) as err:
                raise ValueError(f"{self.path}:{number}: malformed run record: {err}") from None
            if spec != self.fingerprint:
                raise ValueError(
                    f"{self.path} was written by another sweep spec (fingerprint {spec}, this "
                    f"spec {self.fingerprint}): delete it or choose another output"
                )
            self.records.setdefault(run_id, record)
        self.n_loaded = len(self.records)

    def append(self, run: dict, result: dict) -> dict:
        record = {"spec": self.fingerprint, "run_id": run["run_id"], "values": run["values"]}
        record.update(result)
        line = json.dumps(record, allow_nan=True) + "\n"
        with self._lock:
            self._file.write(line)
            self._file.flush()
            os.fsync(self._file.fileno())
            self.records.setdefault(run["run_id"], record)
        return record

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


# --------------------------------------------------------------------------------------------
# Sweep
# --------------------------------------------------------------------------------------------


def _group_key(spec: SweepSpec, values: Mapping[str, float]) -> tuple:
    return tuple(float(values[p.name]).hex() for p in spec.parameters if not p.post_onset)


def _table(spec: SweepSpec, plan: list[dict], records: Mapping[str, dict]) -> pd.DataFrame:
    rows = []
    for run in plan:
        record = records[run["run_id"]]
        row = {"run_id": run["run_id"], **run["values"]}
        row.update({name: record["metrics"][name] for name in spec.metrics})
        rows.append(row)
    table = pd.DataFrame(rows)
    for name in spec.metrics:
        if name in ("stopped", "passes_min_decel"):
            table[name] = table[name].astype(bool)
    return table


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

    from scooter_drake.executors import make_executor
    from scooter_drake.io import write_frame

    spec = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    out = Path(out)
    if out.suffix.lower() not in (".parquet", ".pq", ".csv"):
        raise ValueError(f"{out}: the sweep table is written as .parquet (or .csv)")
    plan = plan_runs(spec)
    log = RunLog(checkpoint_path(out), spec.fingerprint())
    try:
        known = {run["run_id"]: run for run in plan}
        for run_id, record in log.records.items():
            run = known.get(run_id)
            if run is None or any(
                float(record["values"].get(n, math.nan)).hex() != float(v).hex()
                for n, v in run["values"].items()
            ):
                raise ValueError(f"{log.path}: run {run_id} does not match this spec's plan")
        missing = [run for run in plan if run["run_id"] not in log.records]
        # Restart from a cruise for groups of >= 2 runs of the whole plan (resume-independent).
        sizes: dict[tuple, int] = {}
        for run in plan:
            key = _group_key(spec, run["values"])
            sizes[key] = sizes.get(key, 0) + 1
        restartable = spec.base.maneuver.t_brake_s > CRUISE_LEAD_S + 1e-9
        cruise_groups: dict[tuple, dict] = {}
        for run in missing:
            key = _group_key(spec, run["values"])
            if restartable and sizes[key] > 1 and key not in cruise_groups:
                neutral = {
                    p.name: (run["values"][p.name] if not p.post_onset else None)
                    for p in spec.parameters
                }
                cruise_groups[key] = neutral
        bar = tqdm(
            total=len(plan),
            initial=len(plan) - len(missing),
            desc="sweep",
            unit="run",
            disable=not progress,
        )
        if missing:
            with make_executor(
                workers=workers,
                scheduler=scheduler,
                local_cluster=local_cluster,
                preload=("scooter_drake.sweep",),  # forkserver imports Drake once
            ) as executor:
                saved: dict[tuple, Any] = {}
                if cruise_groups:
                    keys = list(cruise_groups)
                    cruise_parameters = tuple(p for p in spec.parameters if not p.post_onset)
                    tasks = [
                        {
                            "base": spec.base,
                            "parameters": cruise_parameters,
                            "values": {
                                k: v for k, v in cruise_groups[key].items() if v is not None
                            },
                        }
                        for key in keys
                    ]
                    bar.set_postfix_str(f"{len(tasks)} cruise(s)")
                    for i, state in executor.map_as_completed(_cruise_task, tasks):
                        saved[keys[i]] = state
                    bar.set_postfix_str("")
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
        bar.close()
        table = _table(spec, plan, log.records)
    finally:
        log.close()
    write_frame(table, out)
    return table


def sweep_summary(spec: SweepSpec, out: str | Path) -> dict:
    """Counts of the log of ``out``: runs in the plan, logged, from rest, from a cruise."""
    log_path = checkpoint_path(out)
    records = [json.loads(x) for x in log_path.read_text().splitlines() if x.strip()]
    return {
        "runs": len(plan_runs(spec)),
        "logged": len(records),
        "from_cruise": sum(r["start"] == "cruise" for r in records),
        "diverged": sum(bool(r["error"]) for r in records),
        "run_wall_time_s": float(sum(r["wall_time_s"] for r in records)),
    }


def write_plots(table: pd.DataFrame, spec: SweepSpec, out: str | Path) -> list[Path]:
    """Standard figures beside ``out``: for each plotted metric, metric vs the first parameter
    (one line per value of the second), and a heat map over the first two parameters."""
    from scooter_drake.viz import plot_sweep_heatmap, plot_sweep_metric, save_figure

    out = Path(out)
    names = spec.names
    units = {p.name: p.unit for p in spec.parameters}
    paths = []
    for metric in spec.plots:
        by = names[1] if len(names) > 1 else None
        fig = plot_sweep_metric(table, names[0], metric, by=by, units=units)
        paths.append(save_figure(fig, out.with_name(f"{out.stem}_{metric}_vs_{names[0]}.png")))
        if len(names) > 1:
            fig = plot_sweep_heatmap(table, names[0], names[1], metric, units=units)
            paths.append(save_figure(fig, out.with_name(f"{out.stem}_{metric}_heatmap.png")))
    return paths
