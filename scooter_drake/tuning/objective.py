"""The tuning objective: measured runs against simulations, the paper's cost (Eq. 3-9).

:class:`BrakingObjective` is a picklable callable ``x -> C(x)``: it applies the named parameters
``x`` to a base :class:`~scooter_drake.config.SimulationConfig`, simulates the braking of each
measured level by restarting from a saved cruise state, and returns the mean over the measured
runs of the cost of Eq. 4 (sum over signals of Eq. 5, each term saturated at 1) over the window
``[t_b, t_b + T0]``.

Restarting from a cruise state. Each evaluation simulates only ``lead_s`` of cruise before the
onset and the cost window after it. Which cruise state it restarts from depends on the
parameters: the tuned joint gains do not change the cruise (the static term S balances gravity
at the current posture, so the rider's steady state is the reference posture for any positive
gains; measured: tripling all twelve gains moves the cruise state by < 1e-3 rad or m and
< 2e-5 rad/s or m/s), so for parameters under :data:`CRUISE_NEUTRAL_PATHS` one cruise state of
the base configuration serves every evaluation. Any other parameter (a powertrain value, a
physical effect) changes the cruise, and the objective recomputes and caches the cruise state
of each distinct pre-braking configuration (:func:`scooter_drake.simulate.cruise_key`).

Measured runs are prepared as the paper does (section 3.1): the body signals are aligned to the
vehicle clock by the trigger offset and low-passed at 20 Hz (zero phase); the braking onset
``t_b`` is detected from the signals (or taken from the metadata when asked).
"""

import dataclasses

import numpy as np
import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.evaluation.cost import DEFAULT_SIGNALS, DEFAULT_WINDOW_S, cost
from scooter_drake.evaluation.prepared import with_braking_level
from scooter_drake.parameters import ParameterSet

# Parameter paths that leave the cruise state unchanged (see the module docstring): the joint
# gains, including the added posture stiffness and damping (the same argument holds for them).
# Brake torques act only once S_b > 0, i.e. after the onset.
CRUISE_NEUTRAL_PATHS = (
    "model.rider_gains",
    "model.rider_extra_stiffness_Nm_per_rad",
    "model.rider_arm_extra_stiffness_Nm_per_rad",
    "model.rider_extra_damping_s",
    "maneuver.braking_level",
    "maneuver.braking_s",
    "powertrain.front_brake_torque_Nm",
    "powertrain.rear_brake_torque_Nm",
)


class CruiseCache:
    """Cruise states by pre-braking configuration, per process (not pickled)."""

    def __init__(self, lead_s: float):
        self.lead_s = lead_s
        self._states: dict = {}

    def get(self, config: SimulationConfig, extra_systems=()):
        from scooter_drake.simulate import cruise_key, cruise_state

        key = cruise_key(config)
        if key not in self._states:
            self._states[key] = cruise_state(
                config, lead_s=self.lead_s, extra_systems=extra_systems
            )
        return self._states[key]


@dataclasses.dataclass
class BrakingObjective:
    """``C(x)``: mean over the measured runs of the paper's cost, Eq. 4-9.

    Parameters
    ----------
    base_config : the model the parameters are applied to.
    parameters : the named, bounded decision variables.
    runs : prepared measured runs (e.g. the heavy-braking repetitions, as the paper tunes).
    signals : compared columns (default: deck a_x, trunk w_y, thigh w_z, shank w_z).
    window_s : T0 of Eq. 6-8 [s].
    lead_s : cruise simulated before the onset in each evaluation [s].
    """

    base_config: SimulationConfig
    parameters: ParameterSet
    runs: tuple
    signals: tuple = DEFAULT_SIGNALS
    window_s: float = DEFAULT_WINDOW_S
    lead_s: float = 0.1
    extra_systems: tuple = ()

    def __post_init__(self):
        self.runs = tuple(self.runs)
        self.signals = tuple(self.signals)
        if not self.runs:
            raise ValueError("the objective needs at least one measured run")
        self._cruise = CruiseCache(self.lead_s)
        self._base_cruise = None

    def precompute(self) -> "BrakingObjective":
        """Compute the base cruise state here, so that worker processes receive it pickled
        instead of each simulating the 24.5 s of standstill and acceleration again."""
        if self.cruise_neutral and self._base_cruise is None:
            self._base_cruise = self._cruise.get(self.base_config, self.extra_systems)
        return self

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_cruise", None)  # the per-process cache; _base_cruise (picklable) travels
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._cruise = CruiseCache(self.lead_s)

    @property
    def cruise_neutral(self) -> bool:
        """True when no parameter changes the cruise (one cruise state serves every x)."""
        return all(path.startswith(CRUISE_NEUTRAL_PATHS) for path in self.parameters.paths)

    def simulate(self, x, level: float) -> pd.DataFrame:
        """The braking run of the model at ``x`` and level ``level``, up to the window's end."""
        from scooter_drake.simulate import simulate_from

        config = with_braking_level(self.parameters.apply(self.base_config, x), level)
        if self.cruise_neutral:
            saved = self._base_cruise or self._cruise.get(self.base_config, self.extra_systems)
        else:
            saved = self._cruise.get(config, self.extra_systems)
        end = config.maneuver.t_brake_s + self.window_s + 0.02
        return simulate_from(
            config, saved, end_time_s=end, extra_systems=self.extra_systems, strict=False
        )

    def breakdown(self, x) -> pd.DataFrame:
        """Per run and signal: eps_u, eps_v, eps_tau, eps (Eq. 5) at ``x``."""
        tables = []
        simulated = {}
        for run in self.runs:
            if run.braking_level not in simulated:
                simulated[run.braking_level] = self.simulate(x, run.braking_level)
            frame = simulated[run.braking_level]
            t_b_sim = self.base_config.maneuver.t_brake_s
            table = cost(frame, run.data, t_b_sim, run.t_brake_s, self.signals, self.window_s)
            table = table.table.reset_index()
            table.insert(0, "run_id", run.run_id)
            tables.append(table)
        return pd.concat(tables, ignore_index=True)

    @property
    def worst_cost(self) -> float:
        """Every term saturated: the cost of a simulation that diverged (3 per signal)."""
        return 3.0 * len(self.signals)

    def __call__(self, x) -> float:
        from scooter_drake.simulate import SimulationDivergedError

        try:
            table = self.breakdown(np.asarray(x, dtype=float))
        except SimulationDivergedError:
            return self.worst_cost  # a model that falls over is as wrong as it can be
        return float(table.groupby("run_id")["eps"].sum().mean())
