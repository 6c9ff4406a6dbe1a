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
from scooter_drake.evaluation.evaluator import Case, ModelEvaluator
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


@dataclasses.dataclass
class EpsScore:
    """The paper's cost of simulated frames (by level) against the measured runs: the mean over
    the runs of the sum over signals of Eq. 5 (each term saturated at 1)."""

    runs: tuple
    signals: tuple
    window_s: float
    t_b_sim: float  # the model's braking onset [s]

    @property
    def diverged(self) -> float:
        """Every term saturated: the cost of a simulation that diverged (3 per signal)."""
        return 3.0 * len(self.signals)

    def breakdown(self, frames: dict) -> pd.DataFrame:
        """Per run and signal: eps_u, eps_v, eps_tau, eps (Eq. 5)."""
        tables = []
        for run in self.runs:
            frame = frames[level_key(run.braking_level)]
            table = cost(frame, run.data, self.t_b_sim, run.t_brake_s, self.signals, self.window_s)
            table = table.table.reset_index()
            table.insert(0, "run_id", run.run_id)
            tables.append(table)
        return pd.concat(tables, ignore_index=True)

    def __call__(self, frames: dict) -> float:
        return float(self.breakdown(frames).groupby("run_id")["eps"].sum().mean())


def level_key(level: float) -> str:
    """The case key of a braking level (every run of a level shares one simulation)."""
    return f"S_b={level!r}"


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
        levels = dict.fromkeys(run.braking_level for run in self.runs)
        self.score = EpsScore(
            self.runs, self.signals, self.window_s, self.base_config.maneuver.t_brake_s
        )
        self.evaluator = ModelEvaluator(
            self.base_config,
            self.parameters,
            cases=[Case(level_key(level), level) for level in levels],
            score=self.score,
            window_s=self.window_s + 0.02,
            lead_s=self.lead_s,
            cruise_from_base=self.cruise_neutral,
            extra_systems=tuple(self.extra_systems),
        )

    def precompute(self) -> "BrakingObjective":
        """Compute the base cruise state here, so that worker processes receive it pickled
        instead of each simulating the 24.5 s of standstill and acceleration again."""
        self.evaluator.prepare()
        return self

    @property
    def cruise_neutral(self) -> bool:
        """True when no parameter changes the cruise (one cruise state serves every x)."""
        return all(path.startswith(CRUISE_NEUTRAL_PATHS) for path in self.parameters.paths)

    def simulate(self, x, level: float) -> pd.DataFrame:
        """The braking run of the model at ``x`` and level ``level``, up to the window's end."""
        case = Case(level_key(level), level)
        return self.evaluator.simulate(x, [case])[case.key]

    def breakdown(self, x) -> pd.DataFrame:
        """Per run and signal: eps_u, eps_v, eps_tau, eps (Eq. 5) at ``x``."""
        return self.score.breakdown(self.evaluator.simulate(np.asarray(x, dtype=float)))

    @property
    def worst_cost(self) -> float:
        """Every term saturated: the cost of a simulation that diverged (3 per signal)."""
        return self.score.diverged

    def __call__(self, x) -> float:
        return self.evaluator(x)
