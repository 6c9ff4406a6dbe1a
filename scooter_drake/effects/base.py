"""The base class of a physical effect, its bounded parameters and the registration decorator.

Nothing here imports an effect: the effect files import this module, and the package's
``__init__`` discovers them (see :mod:`scooter_drake.effects`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar


@dataclasses.dataclass
class BuildContext:
    """What an effect's build hooks see: the builder and the finalized plant, the one
    :class:`~scooter_drake.layout.PlantLayout`, the config being built (after every effect's
    :meth:`Effect.configure`) and the systems added so far, by name (``driver``,
    ``powertrain``, ``tyres``, ``rider``, ...; a hook may add its own under its effect name)."""

    builder: object  # pydrake DiagramBuilder
    plant: object  # pydrake MultibodyPlant, finalized
    layout: object  # scooter_drake.layout.PlantLayout
    config: object  # scooter_drake.config.SimulationConfig
    systems: dict

    def tyre_forces_output_port(self):
        """The base tyre system's ``tyre_forces`` output (TYRE_FORCE_FIELDS per wheel)."""
        return self.systems["tyres"].get_tyre_forces_output_port()


@dataclasses.dataclass(frozen=True)
class EffectParameter:
    """One bounded parameter of an effect. ``neutral`` is the value at which it does nothing.

    ``lower``/``upper`` bound the search; ``plausible`` is the range a physical value of this
    kind has in the field (an e-scooter and a standing rider), with ``source`` saying where it
    comes from. A fit outside it is reported as implausible and is not chosen by the diagnosis;
    without a stated range, the search bounds are the plausible range.
    """

    name: str
    unit: str
    lower: float
    upper: float
    neutral: float = 0.0
    description: str = ""
    plausible: tuple[float, float] | None = None
    source: str = ""

    def __post_init__(self):
        if not (
            math.isfinite(self.lower) and math.isfinite(self.upper) and self.lower < self.upper
        ):
            raise ValueError(f"effect parameter {self.name}: bounds [{self.lower}, {self.upper}]")
        if self.plausible is not None:
            low, high = self.plausible
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(f"effect parameter {self.name}: plausible range {self.plausible}")

    @property
    def plausible_range(self) -> tuple[float, float]:
        return self.plausible if self.plausible is not None else (self.lower, self.upper)

    def is_plausible(self, value: float) -> bool:
        """True when ``value`` lies in the plausible range (a neutral value always does)."""
        low, high = self.plausible_range
        tolerance = 1e-9 * max(1.0, abs(high - low))
        return value == self.neutral or low - tolerance <= value <= high + tolerance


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
    # True for an effect that acts before the onset and as much in the braking (road friction:
    # the launch and the braking): its whole-record fit runs through the braking window, not
    # only up to the onset as a drag's or a grade's does.
    fitted_through_braking: ClassVar[bool] = False
    # The terms (of diagnosis.laws.FORCE_LAW_TERMS) of the longitudinal force the effect adds,
    # as the deck accelerometer reads it in the braking phase ("v^2" for drag): the diagnosis
    # rejects the effect when the residual's force law has another form (Evidence.check).
    # Empty: no such form (sensor, brake and rider effects; a grade, which the accelerometer
    # does not read: it measures specific force).
    force_law_terms: ClassVar[tuple[str, ...]] = ()
    # False for effects the diagnosis offers only when named (``candidates``): rider-model
    # changes whose every evaluation re-settles its own cruise (see lumbar_compliance).
    offered_by_default: ClassVar[bool] = True
    # True for an effect that builds the rider's PD gains into a system of its own (the delayed
    # reflex): a built diagram then cannot take new gains (diagram.with_rider_gains).
    reads_rider_gains: ClassVar[bool] = False

    @classmethod
    def force_law_coefficients(cls, values: dict) -> dict[str, float]:
        """The coefficients of :attr:`force_law_terms` at the parameter ``values`` [N per term
        unit] (the force the effect adds, as the residual force law counts it); empty: the
        effect's size is not tested against the law (only its form)."""
        return {}

    def configure(self, config, values: dict):
        return config

    def command_filter(self, build: BuildContext, commands_port, values: dict):
        """An output port carrying the filtered [S_a, S_b] (``commands_port`` if unchanged)."""
        return commands_port

    def spatial_forces(self, build: BuildContext, values: dict) -> list:
        """Output ports of ExternallyAppliedSpatialForce lists that act on the plant."""
        return []

    def rider_torques(self, build: BuildContext, values: dict) -> list:
        """Output ports of torques added to the rider's actuated joints (actuator order)."""
        return []

    def measure(self, frame, values: dict, config):
        return frame

    @classmethod
    def measurement_only(cls) -> bool:
        """True when the effect changes only what the sensors report (:meth:`measure`): it
        overrides none of the hooks that build the model, so the model simulates as without it
        (a gyro bias, a time offset, a misaligned IMU; the diagnosis simulates such a candidate
        once, ``EffectModel``)."""
        hooks = ("configure", "command_filter", "spatial_forces", "rider_torques")
        return not cls.reads_rider_gains and all(
            getattr(cls, hook) is getattr(Effect, hook) for hook in hooks
        )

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
