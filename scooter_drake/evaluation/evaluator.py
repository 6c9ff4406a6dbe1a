"""One model evaluator: the model at parameter vector ``x``, simulated on braking cases that
restart from shared cruise states, and scored by a pluggable score.

Tuning (:class:`scooter_drake.tuning.objective.BrakingObjective`, the paper's cost), diagnosis
(:class:`scooter_drake.diagnosis.attribution.EffectModel`, the noise-weighted residual) and the
peak study (``experiments/paper_peaks.py``, the paper's summary targets) all evaluate "a model
at x, scored on runs, with a shared cruise state"; this is that evaluator once.

Cases. A :class:`Case` is one simulated braking run: a key (the measured run's id, or a level
name when every run of a level shares one simulation), its lever command S_b, and a factor on
the motor cut-off speed that sets the cruise speed (the diagnosis matches each run's measured
cruise speed; 1 elsewhere).

Cruise states. Each evaluation simulates only ``lead_s`` before the braking onset and the
window after it, restarting from a saved cruise state (:func:`scooter_drake.simulate.cruise_state`)
of the case's configuration. With ``cruise_from_base`` the cruise is that of the *base* model
(``cruise_base``, default ``base``), shared by every x: right when the parameters do not change
the cruise (joint gains, brake torques), and for effects that change it when ``lead_s`` is long
enough for the cruise to re-settle with the effect on. Without it, each x gets the cruise of its
own configuration. States are cached by :func:`scooter_drake.simulate.cruise_key` and lead, and
travel pickled with the evaluator (:meth:`ModelEvaluator.prepare` fills the cache once, so
worker processes need not simulate the 24.5 s of standstill and acceleration again).

Score. A score is a callable ``frames -> float`` (``frames``: simulated DataFrames by case key)
with an attribute ``diverged``: the value of a model whose simulation diverged (a rider that
falls over is as wrong as the score can say). Calling the evaluator, ``evaluator(x)``, is the
objective of a solver.
"""

from __future__ import annotations

import collections
import dataclasses
import threading
from typing import Protocol

import numpy as np
import pandas as pd

from scooter_drake.config import SimulationConfig, results_key
from scooter_drake.diagram import (
    MakeScooterDiagram,
    ScooterDiagram,
    is_rider_gain_path,
    with_rider_gains,
)
from scooter_drake.evaluation.prepared import with_braking_level
from scooter_drake.parameters import ParameterSet
from scooter_drake.simulate import (
    SavedState,
    SimulationDivergedError,
    cruise_key,
    cruise_states,
    simulate_from,
)


class Score(Protocol):
    """What the evaluator scores with: ``score(frames)``, lower is better."""

    diverged: float  # the score of a model whose simulation diverged

    def __call__(self, frames: dict[str, pd.DataFrame]) -> float: ...


@dataclasses.dataclass(frozen=True)
class Case:
    """One simulated braking run."""

    key: str  # run id, or level name
    braking_level: float  # S_b [-]
    speed_factor: float | None = None  # motor cut-off speed x this; None: unchanged
    # The cut-off factor of the cruise state the case restarts from, when it differs from the
    # run's own (a cruise speed matched on the model with an effect: the restart re-settles).
    cruise_factor: float | None = None

    def for_cruise(self) -> Case:
        """The case whose cruise state this one restarts from."""
        if self.cruise_factor is None:
            return self
        return dataclasses.replace(self, speed_factor=self.cruise_factor, cruise_factor=None)


def case_config(config: SimulationConfig, case: Case) -> SimulationConfig:
    """``config`` at the case's braking level (and cruise speed factor)."""
    if case.speed_factor is not None:
        powertrain = dataclasses.replace(
            config.powertrain,
            cutoff_speed_kmh=config.powertrain.cutoff_speed_kmh * case.speed_factor,
        )
        config = dataclasses.replace(config, powertrain=powertrain)
    return with_braking_level(config, case.braking_level)


# Built diagrams shared by the copies of an evaluator in one process (a worker process unpickles
# a new copy of the objective with every task): (the base config's YAML, case) -> ScooterDiagram,
# the last SHARED_DIAGRAMS_KEPT used kept, one cache per thread (a diagram's systems keep
# scratch buffers: two threads must not simulate on one). Only for ModelEvaluator.reuses_diagrams.
_THREAD = threading.local()
SHARED_DIAGRAMS_KEPT = 4


def _cruise_job(job) -> dict:
    """{lead: cruise state} of one (config, leads [s], builder hooks), on a worker."""
    config, leads_s, extra_systems = job
    return cruise_states(config, leads_s, extra_systems=extra_systems)


def _shared_diagrams() -> collections.OrderedDict:
    cache = getattr(_THREAD, "diagrams", None)
    if cache is None:
        cache = _THREAD.diagrams = collections.OrderedDict()
    return cache


@dataclasses.dataclass
class ModelEvaluator:
    """The model ``parameters.apply(base, x)`` simulated on ``cases`` and scored by ``score``.

    Parameters
    ----------
    base : the model the parameters are applied to.
    parameters : the named, bounded decision variables; None evaluates ``base`` itself.
    cases : the braking runs simulated at each evaluation.
    score : see the module docstring (None: :meth:`simulate` only).
    window_s : simulated after the onset t_b [s].
    lead_s : cruise simulated before the onset in each evaluation [s].
    cruise_from_base : share the base model's cruise states across x (module docstring).
    cruise_base : the config the shared cruise states are of (default ``base``).
    extra_systems : builder hooks (``MakeScooterDiagram(extra_systems=...)``).
    """

    base: SimulationConfig
    parameters: ParameterSet | None
    cases: tuple
    score: Score | None = None
    window_s: float = 0.5
    lead_s: float = 0.1
    cruise_from_base: bool = True
    cruise_base: SimulationConfig | None = None
    extra_systems: tuple = ()
    # other leads [s] whose cruise states the same simulation saves on its way (another model
    # of the same data restarts there: the diagnosis' law loop, settle_s before the onset)
    also_lead_s: tuple = ()

    def __post_init__(self):
        self.cases = tuple(self.cases)
        # (cruise key, lead) -> SavedState; picklable, travels along; evaluators of one data set
        # may share it (the key says which model and lead a state is of).
        self.cruise_states: dict = {}
        self._base_keys: dict = {}  # case -> its key in cruise_states (cruise_from_base)
        self._fingerprint: str | None = None  # the base config's YAML (reuses_diagrams)

    @property
    def reuses_diagrams(self) -> bool:
        """Whether every x is simulated on one built diagram per case: when the parameters are
        rider gains only (``diagram.RIDER_GAIN_PATHS``), no builder hook is given and the base
        model allows it (``numerics.reuse_between_runs``, False: a new diagram at every x, the path
        before issue 17)."""
        return (
            self.parameters is not None
            and not self.extra_systems
            and self.base.numerics.reuse_between_runs
            and all(is_rider_gain_path(path) for path in self.parameters.paths)
        )

    def _diagram(self, config: SimulationConfig, case: Case) -> ScooterDiagram | None:
        """The built diagram to simulate ``case`` of ``config`` on (None: build a new one)."""
        if not self.reuses_diagrams:
            return None
        cache, key = _shared_diagrams(), (self._base_fingerprint(), case)
        built = cache.get(key)
        built = MakeScooterDiagram(config) if built is None else with_rider_gains(built, config)
        if built is not None:
            cache[key] = built
            cache.move_to_end(key)
            while len(cache) > SHARED_DIAGRAMS_KEPT:
                cache.popitem(last=False)
        return built

    def _base_fingerprint(self) -> str:
        if self._fingerprint is None:
            self._fingerprint = results_key(self.base)
        return self._fingerprint

    def shared_diagram(self, case: Case) -> ScooterDiagram | None:
        """The built diagram this process (thread) keeps for ``case`` (:attr:`reuses_diagrams`)."""
        return _shared_diagrams().get((self._base_fingerprint(), case))

    def config_at(self, x) -> SimulationConfig:
        """The model at ``x`` (a deep copy; the base is never modified)."""
        if self.parameters is None:
            return self.base
        return self.parameters.apply(self.base, x)

    def _cruise_source(self, config: SimulationConfig, case: Case) -> tuple:
        """(the config ``case``'s cruise is simulated with, its key in :attr:`cruise_states`)."""
        source = (self.cruise_base or self.base) if self.cruise_from_base else config
        source = case_config(source, case)
        key = (cruise_key(source), self.lead_s)
        if self.cruise_from_base:
            self._base_keys[case] = key
        return source, key

    def cruise(self, config: SimulationConfig, case: Case) -> SavedState:
        """The cruise state ``case`` restarts from, for the model ``config``."""
        case = case.for_cruise()
        known = self._base_keys.get(case) if self.cruise_from_base else None
        if known in self.cruise_states:  # the hot path: no YAML dump of the config
            return self.cruise_states[known]
        source, key = self._cruise_source(config, case)
        if key not in self.cruise_states:
            self._keep(key, cruise_states(source, self._leads(), extra_systems=self.extra_systems))
        return self.cruise_states[key]

    def _leads(self) -> tuple:
        return (self.lead_s, *self.also_lead_s)

    def _keep(self, key: tuple, states: dict) -> None:
        """Store the cruise ``states`` {lead: state} of the cruise of ``key`` (each lead's key)."""
        for lead, state in states.items():
            self.cruise_states.setdefault((key[0], lead), state)

    def use_cruise(self, saved: SavedState, cases=None) -> None:
        """Restart ``cases`` (default all) from ``saved`` (e.g. a state computed elsewhere)."""
        for case in self.cases if cases is None else cases:
            source = case_config(self.cruise_base or self.base, case)
            key = (cruise_key(source), self.lead_s)
            self.cruise_states[key] = saved
            self._base_keys[case] = key

    def knows_cruises(self, cases) -> bool:
        """Whether the shared cruise states of ``cases`` are made (:meth:`prepare`)."""
        return self.cruise_from_base and all(
            self._base_keys.get(case.for_cruise()) in self.cruise_states for case in cases
        )

    def prepare(self, cases=None, executor=None) -> ModelEvaluator:
        """Compute the shared cruise states of ``cases`` (default all) once, here or on
        ``executor`` (one state per run in parallel: a cruise is a simulation from rest to
        the onset), and the key of the shared diagrams, so that it travels pickled."""
        if self.reuses_diagrams:
            self._base_fingerprint()
        if not self.cruise_from_base:
            return self
        cases = tuple(self.cases if cases is None else cases)
        if executor is not None:
            missing = {}
            for case in cases:
                source, key = self._cruise_source(self.base, case.for_cruise())
                if key not in self.cruise_states:
                    missing.setdefault(key, source)
            jobs = [(source, self._leads(), self.extra_systems) for source in missing.values()]
            for key, states in zip(missing, executor.map(_cruise_job, jobs), strict=True):
                self._keep(key, states)
        for case in cases:
            self.cruise(self.base, case)
        return self

    def simulate(self, x, cases=None, window_s: float | None = None) -> dict[str, pd.DataFrame]:
        """Simulated frames by case key at ``x``, each to ``window_s`` (default the
        evaluator's) after the onset."""
        config = self.config_at(x)
        end = config.maneuver.t_brake_s + (self.window_s if window_s is None else window_s)
        frames = {}
        for case in self.cases if cases is None else cases:
            config_of_case = case_config(config, case)
            frames[case.key] = simulate_from(
                config_of_case,
                self.cruise(config, case),
                end_time_s=end,
                extra_systems=self.extra_systems,
                strict=False,
                built=self._diagram(config_of_case, case),
            )
        return frames

    def evaluate(self, x, score: Score, cases=None) -> float:
        """``score`` of the model at ``x`` on ``cases`` (default all); ``score.diverged`` where
        the simulation diverges."""
        try:
            frames = self.simulate(np.asarray(x, dtype=float), cases)
        except SimulationDivergedError:
            return score.diverged
        return score(frames)

    def __call__(self, x) -> float:
        """The objective of a solver: :meth:`evaluate` with the evaluator's own score."""
        return self.evaluate(x, self.score)
