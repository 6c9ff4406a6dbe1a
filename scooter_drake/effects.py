"""Extension point for physical effects the base model lacks (the diagnosis' candidates).

An effect is a small, self-contained addition to the model with one to three bounded
parameters. Its parameters live in the simulation config, ``config.effects[name][param]``, so an
augmented model is an ordinary config (loadable by ``simulate``, ``tune``, ``validate``), and the
effect's parameters are tuned like any other (paths ``effects.<name>.<param>``).

An effect acts through any of five hooks, each a no-op by default:

* :meth:`Effect.configure` - change the config before the diagram is built (e.g. road grade
  tilts gravity, a tyre scaling factor);
* :meth:`Effect.command_filter` - insert systems between the rider's commands [S_a, S_b] and the
  powertrain (e.g. brake dead time and lag);
* :meth:`Effect.spatial_forces` - add systems whose ExternallyAppliedSpatialForce outputs act on
  the plant (e.g. aerodynamic drag);
* :meth:`Effect.rider_torques` - add systems whose outputs are added to the rider's joint
  torques (e.g. a neuromuscular delay of the reflex part of the joint control);
* :meth:`Effect.measure` - transform the simulated DataFrame as a sensor would (gyro bias, IMU
  misalignment, time offset between acquisition systems).

Effects register themselves with :func:`register`; the candidates of the diagnosis live one per
file in :mod:`scooter_drake.diagnosis.effects` and are found by importing that package. Adding an
effect is adding a file there: the builder (``diagram.py``) and ``simulate.py`` call the hooks
of whatever ``config.effects`` names and need no edit.
"""

import dataclasses
import importlib
import math
from typing import ClassVar

EFFECTS_PACKAGE = "scooter_drake.diagnosis.effects"


@dataclasses.dataclass(frozen=True)
class EffectParameter:
    """One bounded parameter of an effect. ``neutral`` is the value at which it does nothing."""

    name: str
    unit: str
    lower: float
    upper: float
    neutral: float = 0.0
    description: str = ""

    def __post_init__(self):
        if not (
            math.isfinite(self.lower) and math.isfinite(self.upper) and self.lower < self.upper
        ):
            raise ValueError(f"effect parameter {self.name}: bounds [{self.lower}, {self.upper}]")


class Effect:
    """Base class of a physical effect; subclasses set the class attributes and hooks."""

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""  # one line: the physical meaning
    parameters: ClassVar[tuple[EffectParameter, ...]] = ()
    # Signals the effect is expected to show in (documentation and the diagnosis' hints).
    signals: ClassVar[tuple[str, ...]] = ()
    # False when the effect changes nothing before the braking onset (brake dynamics, sensors,
    # ...): the diagnosis then restarts every evaluation from one shared cruise state. True (the
    # safe default) re-settles the cruise with the effect on before each braking run.
    acts_before_onset: ClassVar[bool] = True
    # False for effects the diagnosis offers only when named (``candidates``): rider-model
    # changes whose every evaluation re-settles its own cruise (see lumbar_compliance).
    offered_by_default: ClassVar[bool] = True

    def configure(self, config, values: dict):
        return config

    def command_filter(self, builder, commands_port, values: dict, config):
        return commands_port

    def spatial_forces(self, builder, plant, systems: dict, values: dict, config) -> list:
        return []

    def rider_torques(self, builder, plant, systems: dict, values: dict, config) -> list:
        return []

    def measure(self, frame, values: dict, config):
        return frame

    # -- helpers ---------------------------------------------------------------------------
    @classmethod
    def defaults(cls) -> dict[str, float]:
        return {p.name: p.neutral for p in cls.parameters}

    @classmethod
    def validate(cls, values: dict) -> dict[str, float]:
        """``values`` completed with neutral defaults; unknown names or values out of bounds
        raise ValueError naming the effect, parameter and value."""
        known = {p.name: p for p in cls.parameters}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(
                f"effect {cls.name!r}: unknown parameter(s) {unknown}; known: {sorted(known)}"
            )
        out = cls.defaults()
        for key, value in values.items():
            p = known[key]
            value = float(value)
            if not (math.isfinite(value) and p.lower <= value <= p.upper):
                raise ValueError(
                    f"effect {cls.name!r}: {key} = {value!r} {p.unit} outside "
                    f"[{p.lower}, {p.upper}]"
                )
            out[key] = value
        return out


_REGISTRY: dict[str, type[Effect]] = {}


def register(cls: type[Effect]) -> type[Effect]:
    """Class decorator: make ``cls`` available under ``cls.name``."""
    if not cls.name or cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise ValueError(f"effect name {cls.name!r} missing or already registered")
    _REGISTRY[cls.name] = cls
    return cls


def registry() -> dict[str, type[Effect]]:
    """All registered effects (importing the candidate package first)."""
    importlib.import_module(EFFECTS_PACKAGE)
    return dict(_REGISTRY)


def default_candidates() -> list[str]:
    """Names of the effects the diagnosis offers when no candidates are named, sorted."""
    return sorted(name for name, cls in registry().items() if cls.offered_by_default)


def active_effects(config) -> list[tuple[Effect, dict[str, float]]]:
    """The effects ``config.effects`` names, instantiated, with validated parameter values."""
    if not getattr(config, "effects", None):
        return []
    known = registry()
    active = []
    for name, values in config.effects.items():
        if name not in known:
            raise ValueError(f"config effects: unknown effect {name!r}; known: {sorted(known)}")
        cls = known[name]
        active.append((cls(), cls.validate(values or {})))
    return active
