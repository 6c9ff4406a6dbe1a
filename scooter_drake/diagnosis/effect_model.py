"""A candidate model: the (tuned) model with one or more effects of the library, simulated at
given effect parameter values on the measured runs, and the sensor noise it is judged against.

Two ways to simulate a candidate, by where its effect acts:

* **window** (effects that act only after the braking onset: brake actuation, friction, sensors,
  tyre relaxation, ...; and the base model itself): each evaluation restarts from the model's
  cruise state just before the residual window ``[t_b - pre_s, t_b + post_s]``; before the
  onset such a candidate is the base model, so the window holds all its evidence.
* **record** (effects that act before the onset too: drag, rolling resistance, grade, ...): each
  evaluation simulates every fitting run's record up to its braking onset, standstill,
  acceleration and cruise, on the run's own onset time
  (:func:`~scooter_drake.diagnosis.verdict.simulate_records`), and is scored on all of it. A
  grade shows at standstill and in the cruise, drag and rolling resistance in the
  acceleration. There no brake, tyre-saturation or lock effect acts: the phases before the
  onset are the residuals insensitive to them (Gertler's structured residuals), so such an
  effect is sized where nothing else the model gets wrong in the braking can bias it. (Fitted
  on the braking window, another tyre law than the model's biased a drag area by +20 %, and
  the whole record including the braking by +21 %, docs/results/diagnosis-proofs.md.) The
  braking then tests it: the whole-record evidence (:mod:`~scooter_drake.diagnosis.evidence`)
  refutes an effect that makes any phase worse. Effects of both kinds fitted together (a drag
  and a brake lag, in a joint refit or a deletion test) are fitted on the record through the
  braking window (``through_braking``): cut at the onset, the record could not tell that the
  brake lag is needed; so is an effect that changes the launch and the braking alike
  (``Effect.fitted_through_braking``: road friction, tyre relaxation). ``wheel_slopes`` (off
  by default) compares the wheel speeds there by their slopes instead of their levels
  (:data:`~scooter_drake.diagnosis.likelihood.SLOPE_SIGNALS`; why it is off: the module
  docstring there).

The likelihood (:mod:`~scooter_drake.diagnosis.likelihood`) is the same in both; its cells are
the base model's phases of the window or of the record.
"""

import copy
import dataclasses
import math

import numpy as np

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.likelihood import (
    ResidualScore,
    cell_labels,
    score,
)
from scooter_drake.effects import active_effects, registry
from scooter_drake.evaluation.evaluator import Case, ModelEvaluator, case_config
from scooter_drake.parameters import ParameterSet
from scooter_drake.schema import DECK_SIGNALS, WHEEL_SIGNALS

DEFAULT_SIGNALS = (
    "ax_deck_mps2",
    "omega_front_radps",
    "omega_rear_radps",
    "gyro_trunk_y_radps",
    "gyro_thigh_z_radps",
    "gyro_shank_z_radps",
)

#: Not scored in a record fit cut at the onset when the deck accelerometer is there (module
#: docstring).
RECORD_CUT_EXCLUDED = WHEEL_SIGNALS


@dataclasses.dataclass(frozen=True)
class NoiseFloor:
    """Sensor noise standard deviation per run and signal, estimated from the run itself.

    Estimator: the standard deviation of the sample-to-sample differences over the record before
    braking, divided by sqrt(2), with the 1 % largest differences left out. For white noise of sd
    s on a signal that changes little between two 5 ms samples (true here before the onset), the
    differences have sd s * sqrt(2); trimming ignores the few samples where the signal moves.
    (A median-based estimate fails on quantised channels, whose differences are mostly 0.)
    """

    sd: dict  # (run_id, signal) -> sd

    @classmethod
    def from_runs(cls, runs, signals, floor: float = 1e-5) -> "NoiseFloor":
        sd = {}
        for run in runs:
            data = run.data
            before = data[data.time_s < run.t_brake_s - 0.5]
            for signal in signals:
                if signal not in before or len(before) < 20:
                    continue
                d = np.diff(before[signal].to_numpy())
                d = d[np.abs(d) <= np.quantile(np.abs(d), 0.99)]
                sd[(run.run_id, signal)] = max(float(np.std(d)) / math.sqrt(2.0), floor)
        return cls(sd)


@dataclasses.dataclass
class FitScore:
    """The fit objective of :class:`EffectModel`: J / N on ``runs`` (0 when every cell's
    residual is its sensor noise, :mod:`~scooter_drake.diagnosis.likelihood`); a diverged
    model scores 1e6."""

    model: "EffectModel"
    runs: tuple
    diverged: float = 1e6

    def __call__(self, frames: dict) -> float:
        return self.model.score_frames(frames, self.runs).objective


@dataclasses.dataclass
class EffectModel:
    """Simulates the (tuned) model with one or more effects at given parameter values."""

    base: SimulationConfig
    effect_names: tuple  # effects switched on (their parameters are ``parameters``)
    parameters: ParameterSet | None  # paths effects.<name>.<param>; None: the base model
    runs: tuple  # PreparedRun
    noise: NoiseFloor
    signals: tuple = DEFAULT_SIGNALS
    pre_s: float = 0.5
    post_s: float = 2.0
    settle_s: float = 3.0
    record: bool | None = None  # whole-record fit; None: when an effect acts before the onset
    wheel_slopes: bool = False  # record fits: wheel speeds by their slopes (likelihood docs)
    # record fits: the record through the braking window, not only up to the onset; None:
    # when the effects mix both kinds (a drag and a brake lag fitted together: the brake
    # acts only after the onset, and a record cut there could not tell it is needed), or
    # when an effect declares it (Effect.fitted_through_braking: road friction)
    through_braking: bool | None = None
    tails_nu: float | None = None  # Student-t cells of nu degrees of freedom (likelihood.t_cell_j)

    def __post_init__(self):
        self.speed_factor: dict = {}  # run_id -> measured / model cruise wheel speed (match_speeds)
        self.cells: dict = {}  # run_id -> likelihood.cell_labels of the base model (no effects)
        self.plain_frames: dict = {}  # run_id -> the base model's window (measured_only)
        if self.record is None:
            self.record = bool(self.effect_names) and not self.after_onset
        if self.through_braking is None:
            known = registry()
            kinds = {known[name].acts_before_onset for name in self.effect_names}
            through = any(known[name].fitted_through_braking for name in self.effect_names)
            self.through_braking = bool(self.record) and (len(kinds) > 1 or through)
        # after-onset effects restart just before the residual window (the restarted run's
        # first logged sample is not a settled measurement, and the window must be simulated);
        # the others from the base cruise settle_s before the onset, to re-settle with the effect
        window, settle = self.pre_s + 0.05, max(self.settle_s, self.pre_s + 0.05)
        lead = window if self.after_onset else settle
        self.evaluator = ModelEvaluator(
            self._effect_base(),
            self.parameters,
            cases=(),
            window_s=self.post_s + 0.05,
            lead_s=lead,
            cruise_from_base=True,
            cruise_base=self.base,
            also_lead_s=tuple({window, settle} - {lead}),  # the other kind's, on the way
        )

    @property
    def measured_only(self) -> bool:
        """Whether every effect changes only what the sensors report
        (``Effect.measurement_only``) and acts after the onset: the model then simulates as the
        base model, whose window is simulated once per run (:meth:`simulate`)."""
        known, on_base = registry(), self.base.effects or {}
        return (
            bool(self.effect_names)
            and not self.record
            and self.after_onset
            and all(known[n].measurement_only() and n not in on_base for n in self.effect_names)
        )

    @property
    def after_onset(self) -> bool:
        known = registry()  # effects declare it (Effect.acts_before_onset)
        return all(not known[name].acts_before_onset for name in self.effect_names)

    def _effect_base(self) -> SimulationConfig:
        config = copy.deepcopy(self.base)
        # Residuals are taken on the measured time base: log at every plant step so the
        # interpolation of the sharp onset transient adds no error.
        config.numerics.log_period_s = config.numerics.time_step_s
        known = registry()
        for name in self.effect_names:
            config.effects.setdefault(name, known[name].defaults())
        return config

    def config_at(self, x) -> SimulationConfig:
        return self.evaluator.config_at(x)

    def cases(self, runs) -> tuple:
        """One case per run: its level and the cut-off factor that matches its cruise speed.

        The runs' cruise speeds differ (about +/-1 km/h) and the model's is set by the cut-off
        (the motor fades to zero torque at it); matching it per run keeps a speed difference,
        which is not a missing effect, out of the residual.
        """
        return tuple(
            Case(run.run_id, run.braking_level, self.speed_factor.get(run.run_id, 1.0))
            for run in runs
        )

    def match_speeds(self, runs) -> None:
        """Measure each run's cruise wheel speed and set the model's cut-off to match it."""
        from scooter_drake.diagnosis.verdict import speed_wheel
        from scooter_drake.simulate import cruise_state, simulate_from

        base = cruise_state(self.base, lead_s=1.0)
        frame = simulate_from(
            self.base, base, end_time_s=self.base.maneuver.t_brake_s, strict=False
        )
        for run in runs:
            wheel = speed_wheel(run.data)  # the free-rolling rear wheel (see speed_wheel)
            if wheel is None or wheel not in frame:
                continue
            model_speed = frame[wheel].iloc[-100:].mean()
            before = run.data[run.data.time_s < run.t_brake_s - 0.05]
            measured = before[wheel].iloc[-100:].mean()
            self.speed_factor[run.run_id] = float(measured / model_speed)

    def share_cruise_states(self, other: "EffectModel") -> "EffectModel":
        """Use ``other``'s cruise states (they depend on the run's cruise and the lead only)."""
        self.evaluator.cruise_states = other.evaluator.cruise_states
        return self

    def prepare(self, runs, executor=None) -> "EffectModel":
        """Compute the cruise states of ``runs`` here or on ``executor`` (they travel pickled to
        the workers; a whole-record model needs none)."""
        if not self.record:
            self.evaluator.prepare(self.cases(runs), executor)
        return self

    def plain_as(self, record: bool, through_braking: bool = False) -> "EffectModel":
        """The model this one stands on (``base``, no candidate), scored the ``record`` way
        (through the braking or not)."""
        out = EffectModel(self.base, (), None, self.runs, self.noise, self.signals,
                          self.pre_s, self.post_s, self.settle_s, record,
                          self.wheel_slopes, through_braking, self.tails_nu)  # fmt: skip
        out.speed_factor = dict(self.speed_factor)
        return out

    def simulate(self, x, runs=None, executor=None) -> dict:
        """Simulated frames by run id (of ``runs``, default the fitting runs) at ``x``.

        With matched cruise speeds (:meth:`match_speeds`) and an effect that changes the cruise
        (drag, rolling resistance, grade), the cut-off matched on the base model no longer
        gives the run's speed: each run is simulated again with its cut-off rescaled by the
        measured over the simulated speed before the onset, so the cruise speed stays a
        per-run nuisance and the effect is judged by what it does to the braking.

        On ``executor`` the runs are simulated in parallel, a record as a whole
        (:func:`~scooter_drake.diagnosis.verdict.simulate_records`), a window with its rematched
        run as one task (the cruise states made first: :meth:`prepare`).
        """
        runs = self.runs if runs is None else runs
        if self.record:  # the runs on ``executor`` when given (verdict.simulate_records)
            return self._simulate_records(x, runs, executor)
        if self.measured_only:
            return self._measured(x, runs, executor)
        if executor is not None and len(runs) > 1:  # one task per run (_window_job)
            if not self.evaluator.knows_cruises(self.cases(runs)):
                self.prepare(runs, executor)  # else each task would make its own
            slim = self._slim()
            jobs = [(slim, np.asarray(x, dtype=float), run) for run in runs]
            if self.rematches:  # each run's window starts once its speed is measured
                made = executor.map_chained(_speed_job, _rematched_job, jobs)
            else:
                made = executor.map(_window_job, jobs)
            return {k: f for frames in made for k, f in frames.items()}
        if self.rematches:
            return self.evaluator.simulate(x, self._speed_matched(x, runs))
        return self.evaluator.simulate(x, self.cases(runs))

    @property
    def rematches(self) -> bool:
        """Whether a window is simulated twice: with matched cruise speeds and an effect that
        changes the cruise (:meth:`simulate`)."""
        return bool(self.speed_factor) and not self.after_onset

    def _speed_matched(self, x, runs) -> tuple:
        """The cases of ``runs`` rematched at ``x``, from a first run that ends at the onset:
        the speed is measured before it (:func:`~scooter_drake.diagnosis.verdict.speed_ratio`),
        and the window after it would be thrown away (2 of the law loop's 5 s a run)."""
        return self._rematched(self.evaluator.simulate(x, self.cases(runs), window_s=0.0), runs)

    def _measured(self, x, runs, executor=None) -> dict:
        """The base model's windows (simulated once per run and kept) as the sensors of the
        effects at ``x`` report them: the same frames as a simulation with the effects on, which
        add no system (tests/test_shared_simulations.py)."""
        missing = tuple(run for run in runs if run.run_id not in self.plain_frames)
        if missing:
            plain = self.plain_as(record=False).share_cruise_states(self)
            self.plain_frames.update(plain.simulate(np.zeros(0), missing, executor))
        config = self.config_at(x)
        frames = {}
        for case in self.cases(runs):
            frame, measuring = self.plain_frames[case.key].copy(), case_config(config, case)
            for effect, values in active_effects(measuring):  # the base's are measured
                if effect.name in self.effect_names:
                    frame = effect.measure(frame, values, measuring)
            frames[case.key] = frame
        return frames

    def _slim(self) -> "EffectModel":
        """A copy that simulates as this one and travels light: without the fitting runs and
        the cells (a window task gets its run with it)."""
        slim = copy.copy(self)
        slim.runs, slim.cells, slim.plain_frames = (), {}, {}
        return slim

    def _simulate_records(self, x, runs, executor=None) -> dict:
        """Whole-record frames (cruise speeds rematched with the effect on, as above)."""
        from scooter_drake.diagnosis.verdict import simulate_records
        from scooter_drake.simulate import SimulationDivergedError

        config = self.config_at(x) if self.parameters is not None else self._effect_base()
        frames = simulate_records(
            config, runs, self.speed_factor or None, executor, not self.through_braking
        )
        diverged = [run_id for run_id, frame in frames.items() if frame is None]
        if diverged:
            raise SimulationDivergedError(f"whole-record simulation of {diverged} diverged")
        return frames

    def _rematched(self, frames: dict, runs) -> tuple:
        """Cases whose cut-off brings each run's simulated cruise speed to the measured one."""
        from scooter_drake.diagnosis.verdict import speed_ratio

        t_b_sim = self.base.maneuver.t_brake_s
        cases = []
        for case, run in zip(self.cases(runs), runs, strict=True):
            ratio = speed_ratio(frames[run.run_id], t_b_sim, run)
            cases.append(
                dataclasses.replace(
                    case, speed_factor=case.speed_factor * ratio, cruise_factor=case.speed_factor
                )
            )
        return tuple(cases)

    def label_cells(self, runs, frames: dict | None = None) -> "EffectModel":
        """The likelihood's cells of ``runs`` from the base model (``self.base``, no candidate
        on): from ``frames`` when this model has no effects, else simulated once."""
        runs = [r for r in runs if r.run_id not in self.cells]
        if not runs:
            return self
        if frames is None or self.effect_names:
            plain = EffectModel(self.base, (), None, tuple(runs), self.noise, self.signals,
                                self.pre_s, self.post_s, self.settle_s, self.record,
                                through_braking=self.through_braking)  # fmt: skip
            plain.speed_factor = dict(self.speed_factor)
            frames = plain.simulate(np.zeros(0), runs)
        for r in runs:
            t_b = float(r.t_brake_s) if self.record else self.base.maneuver.t_brake_s
            self.cells[r.run_id] = cell_labels(frames[r.run_id], t_b, record=self.record)
        return self

    def share_cells(self, other: "EffectModel") -> "EffectModel":
        self.cells = other.cells
        return self

    @property
    def scored_signals(self) -> tuple:
        """The signals a fit is scored on: :attr:`signals`, without
        :data:`RECORD_CUT_EXCLUDED` in a record cut at the onset that has the deck
        accelerometer (module docstring)."""
        if self.record and not self.through_braking and set(DECK_SIGNALS) & set(self.signals):
            return tuple(s for s in self.signals if s not in RECORD_CUT_EXCLUDED)
        return tuple(self.signals)

    def score_frames(self, frames: dict, runs) -> ResidualScore:
        self.label_cells(runs, frames)
        if self.record:  # each run's record before its own onset (or through the braking)
            post_s = self.post_s if self.through_braking else 0.0
            return score(frames, runs, self.noise, None, self.scored_signals, math.inf, post_s,
                         self.cells, slopes=self.wheel_slopes,
                         tails_nu=self.tails_nu)  # fmt: skip
        return score(
            frames, runs, self.noise, self.base.maneuver.t_brake_s, self.signals,
            self.pre_s, self.post_s, self.cells, tails_nu=self.tails_nu,
        )  # fmt: skip

    def score_at(self, x, runs=None, executor=None) -> ResidualScore:
        runs = self.runs if runs is None else runs
        return self.score_frames(self.simulate(x, runs, executor), runs)

    def __call__(self, x) -> float:
        """The fit objective :attr:`ResidualScore.objective` (0: every cell at the noise)."""
        return self.objective_and_frames(x)[0]

    def objective_and_frames(self, x, executor=None) -> tuple:
        """(the fit objective, the fitting runs' frames; None if the model diverged) at ``x``
        (the runs on ``executor`` when given)."""
        from scooter_drake.simulate import SimulationDivergedError

        score = FitScore(self, self.runs)
        try:
            frames = self.simulate(np.asarray(x, dtype=float), None, executor)
        except SimulationDivergedError:
            return score.diverged, None
        return score(frames), frames


def _window_job(job) -> dict:
    """The frame of one run's window at x, on a worker (a rematched one: :func:`_speed_job`)."""
    model, x, run = job
    return model.simulate(x, (run,))


def _speed_job(job) -> tuple:
    """One run's case rematched at x (the first of its two simulations), on a worker."""
    model, x, run = job
    return model._speed_matched(x, (run,))


def _rematched_job(job, cases) -> dict:
    """One run's window at x with its rematched ``cases`` (the second), on a worker."""
    model, x, _ = job
    return model.evaluator.simulate(x, cases)
