"""The plan of a sweep and the config of each of its points.

:func:`plan_runs` lists every run (grid combinations or seeded random draws) with its run id;
:func:`build_config` writes a point's values into the base
:class:`~scooter_drake.config.SimulationConfig`: config paths, ``effects.<effect>.<parameter>``
and the :data:`DERIVED` quantities (``brake_split`` [-], ``rider_mass_kg`` [kg], the latter
through the mass-scaled rider model of :func:`scaled_rider_sdf`).
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from scooter_drake.config import SimulationConfig, resolve_model_path, validate
from scooter_drake.io import content_addressed_file

if TYPE_CHECKING:
    from scooter_drake.sweep.spec import SweepParameter, SweepSpec

__all__ = [
    "DERIVED",
    "RIDER_CACHE_SUBDIR",
    "build_config",
    "plan_runs",
    "scaled_rider_sdf",
]

DERIVED = ("brake_split", "rider_mass_kg")  # parameter paths computed, not written as they are
RIDER_CACHE_SUBDIR = ("scooter_drake", "riders")  # under the system temporary folder


# --------------------------------------------------------------------------------------------
# Plan
# --------------------------------------------------------------------------------------------


def _draw(parameter: SweepParameter, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` random values of ``parameter``: its choices, uniform, or truncated normal."""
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
    """``<system temp>/scooter_drake/riders``: the folder of the mass-scaled rider models."""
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
    """A copy of ``config`` with ``effects.<effect>.<parameter>`` = ``value`` (registered effect,
    within its bounds)."""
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


def _set_derived(config: SimulationConfig, parameter: SweepParameter, value: float) -> None:
    """Write the derived ``parameter`` (``brake_split`` [-] or ``rider_mass_kg`` [kg]) into
    ``config``, in place."""
    if parameter.path == "brake_split":
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"parameter {parameter.name!r}: brake_split = {value} outside [0, 1]")
        train = config.powertrain
        total = train.front_brake_torque_Nm + train.rear_brake_torque_Nm
        config.powertrain = dataclasses.replace(
            train, front_brake_torque_Nm=value * total, rear_brake_torque_Nm=(1 - value) * total
        )
    elif parameter.path == "rider_mass_kg":
        if config.model.rider != "lumped":
            raise ValueError(
                f"parameter {parameter.name!r}: rider_mass_kg needs model.rider = lumped (the "
                f"anatomical rider's mass is spread over 14 segments), got "
                f"{config.model.rider!r}"
            )
        source = resolve_model_path(config.model.lumped_rider_sdf)
        config.model = dataclasses.replace(
            config.model, lumped_rider_sdf=str(scaled_rider_sdf(source, value))
        )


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
        _set_derived(config, p, value)
    validate(config)
    active_effects(config)
    return config
