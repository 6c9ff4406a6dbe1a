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

Effects register themselves with :func:`register`; the effects live one per file in this package
and are found by importing its modules (:func:`registry`). Adding an
effect is adding a file there: the builder (``diagram.py``) and ``simulate.py`` call the hooks
of whatever ``config.effects`` names and need no edit.
"""

import importlib
import pkgutil

from scooter_drake.config import load_config
from scooter_drake.effects.base import _REGISTRY, Effect, EffectParameter, register

__all__ = [
    "Effect",
    "EffectParameter",
    "active_effects",
    "default_candidates",
    "load_checked_config",
    "register",
    "registry",
]


def _discover() -> None:
    """Import every effect module of this package once (each registers its effect)."""
    for module in pkgutil.iter_modules(__path__):
        if not module.name.startswith("_") and module.name != "base":
            importlib.import_module(f"{__name__}.{module.name}")


def registry() -> dict[str, type[Effect]]:
    """All registered effects (importing the candidate package first)."""
    _discover()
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


def load_checked_config(path):
    """:func:`scooter_drake.config.load_config` of ``path``, with its effects checked: an
    unknown effect or an out-of-range effect parameter raises ValueError naming the file."""
    config = load_config(path)
    try:
        active_effects(config)
    except ValueError as err:
        raise ValueError(f"{path}: invalid simulation config: {err}") from None
    return config
