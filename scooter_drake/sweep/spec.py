"""The sweep spec: its format, the parameter aliases, the metric names and :func:`load_spec`.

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
must be registered in :func:`scooter_drake.effects.registry`), or a derived quantity
(:data:`scooter_drake.sweep.plan.DERIVED`):

* ``brake_split``: front share of the total brake torque, at the base config's total
  (``front = s T``, ``rear = (1 - s) T``, ``T = front + rear``) [-];
* ``rider_mass_kg``: mass of the lumped rider (``model.rider == "lumped"``) [kg]. The model file
  is rewritten with every link's mass and inertia scaled by ``m / m_file`` (same radii of
  gyration, same centre of mass) into a cache folder, ``<system temp>/scooter_drake/riders``,
  under a name carrying the content's SHA-256 (written atomically; an existing file is reused),
  and ``model.lumped_rider_sdf`` points at it. The anatomical rider has no single mass parameter
  (14 segments at one density) and is refused.

Without ``path`` the name is looked up in :data:`ALIASES` (``braking_level``,
``front_brake_torque_Nm``, ``rear_brake_torque_Nm``, ``brake_split``, ``rider_mass_kg``,
``road_friction`` = ``effects.road_friction.level``, ``initial_speed_kmh`` =
``powertrain.cutoff_speed_kmh``, ``time_step_s``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from scooter_drake import yaml_io
from scooter_drake.config import SimulationConfig, check_config, results_key
from scooter_drake.sweep.plan import build_config, plan_runs

__all__ = [
    "ALIASES",
    "DEFAULT_PLOT_METRICS",
    "DESIGNS",
    "DISTRIBUTIONS",
    "METRIC_NAMES",
    "POST_ONSET_PATHS",
    "SweepParameter",
    "SweepSpec",
    "load_spec",
]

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
DESIGNS = ("grid", "random")
DISTRIBUTIONS = ("uniform", "normal")
DEFAULT_PLOT_METRICS = ("stopping_distance_m", "mfdd_mps2", "peak_decel_mps2")
_FLAG_METRICS = ("brakes", "stopped", "passes_min_decel")  # not numbers: never plotted by default
_SPEC_KEYS = {"base", "design", "samples", "seed", "parameters", "metrics", "plots", "name"}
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
_BOUNDS = ("lower", "upper", "mean", "std")
MAX_RUNS = 100_000  # runs of one sweep (a bigger plan is refused: split it)


def _metric_names() -> tuple[str, ...]:
    """Keys of :func:`braking_metrics` (from a tiny synthetic run: 5 m/s to rest in 1 s)."""
    from scooter_drake.evaluation.metrics import braking_metrics

    t = np.linspace(0.0, 2.0, 21)
    frame = pd.DataFrame({"time_s": t, "speed_mps": np.maximum(5.0 - 5.0 * t, 0.0)})
    return tuple(braking_metrics(frame, 0.0))


METRIC_NAMES = _metric_names()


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
                "base": results_key(self.base),
                "parameters": [dataclasses.asdict(p) for p in self.parameters],
                "design": self.design,
                "samples": self.samples,
                "seed": self.seed,
                "metrics": list(self.metrics),
            },
            sort_keys=True,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------------------------
# Fields
# --------------------------------------------------------------------------------------------


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{where} = {value!r}: expected a number")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{where} = {value!r}: must be finite")
    return value


def _load_base(base: Any, folder: Path, where: str) -> SimulationConfig:
    """The base config: defaults (None), a config YAML path (relative to ``folder``) or a
    mapping (validated, its effects checked)."""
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
        config = yaml_io.load_typed(
            SimulationConfig,
            text=yaml.safe_dump(dict(base)),
            source=f"{where}: base",
            defaults=SimulationConfig(),
        )
    except yaml_io.YamlError:
        raise
    except (RuntimeError, ValueError, TypeError, AssertionError) as err:
        raise ValueError(f"{where}: invalid base config: {err}") from None
    check_config(config, f"{where}: base")
    try:
        active_effects(config)
    except ValueError as err:
        raise ValueError(f"{where}: invalid base config: {err}") from None
    return config


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


def _parse_values(entry: Mapping, label: str) -> tuple[float, ...]:
    """The parameter's ``values`` or ``linspace`` (12 significant digits), distinct; () if none."""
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
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_RUNS:
            raise ValueError(
                f"{label}: linspace count must be an integer in [1, {MAX_RUNS}], got {count!r}"
            )
        # 12 significant digits: 0.6, not linspace's 0.6000000000000001
        values = tuple(float(f"{v:.12g}") for v in np.linspace(start, stop, count))
    if len(set(values)) != len(values):
        raise ValueError(f"{label}: repeated values {list(values)}")
    return values


def _check_random_parameter(
    values: tuple[float, ...], distribution: str, fields: Mapping[str, float], label: str
) -> None:
    """A random-design parameter draws from ``values`` or from a well-posed distribution."""
    if values and distribution:
        raise ValueError(f"{label}: give values (choices) or a distribution, not both")
    if values:
        return
    if distribution not in DISTRIBUTIONS:
        raise ValueError(
            f"{label}: distribution = {distribution!r}: expected one of {DISTRIBUTIONS}"
            " (or values to choose from)"
        )
    if distribution == "uniform":
        if set(fields) != {"lower", "upper"}:
            raise ValueError(f"{label}: a uniform distribution needs lower and upper")
    else:
        if not {"mean", "std"} <= set(fields) or not set(fields) <= set(_BOUNDS):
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


def _parse_parameter(entry: Any, number: int, design: str, where: str) -> SweepParameter:
    """Entry ``number`` of the spec's parameters, checked against the ``design``."""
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
    values = _parse_values(entry, label)
    fields = {k: _number(f"{label} {k}", entry[k]) for k in _BOUNDS if k in entry}
    distribution = entry.get("distribution", "")
    if design == "grid":
        if not values:
            raise ValueError(f"{label}: a grid parameter needs values or linspace")
        if distribution or fields:
            raise ValueError(f"{label}: distribution and bounds belong to a random design")
    else:
        _check_random_parameter(values, distribution, fields, label)
    unit = entry.get("unit", "")
    if not isinstance(unit, str) or not isinstance(path, str) or not isinstance(distribution, str):
        raise ValueError(f"{label}: path, unit and distribution are strings")
    return SweepParameter(
        name=name,
        path=str(path),
        values=values,
        distribution=str(distribution),
        unit=str(unit),
        **fields,
    )


def _parse_parameters(raw: Any, design: str, where: str) -> tuple[SweepParameter, ...]:
    """Every parameter of the spec: distinct names and paths, compatible, no column clash."""
    if not isinstance(raw, list) or not raw:
        raise ValueError(f"{where}: parameters must be a non-empty list")
    parameters = tuple(_parse_parameter(entry, i, design, where) for i, entry in enumerate(raw))
    for attr in ("name", "path"):
        seen = [getattr(p, attr) for p in parameters]
        duplicates = sorted({s for s in seen if seen.count(s) > 1})
        if duplicates:
            raise ValueError(f"{where}: parameter {attr}(s) {duplicates} appear twice")
    if design == "grid":
        runs = math.prod(len(p.values) for p in parameters)
        if runs > MAX_RUNS:
            raise ValueError(f"{where}: the grid has {runs} runs: at most {MAX_RUNS} (split it)")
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
    return parameters


# --------------------------------------------------------------------------------------------
# Spec
# --------------------------------------------------------------------------------------------


def _read_spec(source: str | Path | Mapping) -> tuple[dict, Path, str]:
    """The spec's mapping, the folder its relative paths start from, and its name for errors."""
    if isinstance(source, Mapping):
        data, folder, where = dict(source), Path.cwd(), "sweep spec"
    else:
        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"sweep spec {str(path)!r} not found")
        data = yaml_io.load(path)  # YamlError (a ValueError) names the line and column
        folder, where = path.resolve().parent, str(path)
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: a sweep spec is a mapping (base, design, parameters, ...)")
    unknown = sorted(set(data) - _SPEC_KEYS)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; known: {sorted(_SPEC_KEYS)}")
    if not isinstance(data.get("name", ""), str):
        raise ValueError(f"{where}: name = {data['name']!r}: expected a string")
    return data, folder, where


def _parse_design(data: Mapping, where: str) -> tuple[str, int, int]:
    """``design``, ``samples`` and ``seed`` (the last two only in a random design)."""
    design = data.get("design", "grid")
    if design not in DESIGNS:
        raise ValueError(f"{where}: design = {design!r}: expected one of {DESIGNS}")
    samples, seed = data.get("samples", 0), data.get("seed", 0)
    if design == "random":
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ValueError(f"{where}: samples = {samples!r}: a random design needs samples >= 1")
        if samples > MAX_RUNS:
            raise ValueError(f"{where}: samples = {samples}: at most {MAX_RUNS} runs (split it)")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ValueError(f"{where}: seed = {seed!r}: expected an integer")
    elif "samples" in data or "seed" in data:
        raise ValueError(f"{where}: samples and seed belong to a random design")
    return design, int(samples), int(seed)


def _parse_outputs(data: Mapping, where: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The table's ``metrics`` and the plotted ones (default: two of DEFAULT_PLOT_METRICS, or
    the first numeric metric)."""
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
            m for m in metrics if m not in _FLAG_METRICS
        ][:1]
    if isinstance(plots, str):
        plots = [plots]
    bad = [m for m in plots if m not in metrics]
    if bad:
        raise ValueError(f"{where}: plots {bad} are not among the metrics {list(metrics)}")
    return tuple(metrics), tuple(plots)


def load_spec(source: str | Path | Mapping) -> SweepSpec:
    """Parse a sweep spec from a YAML file or a mapping; every error names the field."""
    data, folder, where = _read_spec(source)
    design, samples, seed = _parse_design(data, where)
    parameters = _parse_parameters(data.get("parameters"), design, where)
    metrics, plots = _parse_outputs(data, where)
    spec = SweepSpec(
        base=_load_base(data.get("base"), folder, where),
        parameters=parameters,
        design=design,
        samples=samples,
        seed=seed,
        metrics=metrics,
        plots=plots,
        source=where,
    )
    # Every parameter must apply to the base config: check one point now (in this process).
    first = plan_runs(spec)[0]
    try:
        build_config(spec.base, spec.parameters, first["values"])
    except (ValueError, FileNotFoundError) as err:
        raise ValueError(f"{where}: {err}") from None
    return spec
