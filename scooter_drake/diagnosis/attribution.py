"""Which physical effect is the model missing? Fit each candidate, score it, rank them.

For every candidate effect of the library (:mod:`scooter_drake.effects`) the effect is
added to the (tuned) model, its one to three parameters are fitted with the rider gains held at
their tuned values, and the candidate is scored on the fitting runs and on held-out runs.

The error measure is a noise-weighted residual sum of squares: for each signal k and run r, the
residual (measured - simulated, aligned at each run's braking onset) over the window
``[t_b - pre_s, t_b + post_s]`` is divided by that run's sensor noise level sigma_{k,r}, measured
on its own standstill (the rider stands still, the truth is constant: the sample standard
deviation there is the sensor's noise). Summed over the samples, RSS_w is a chi-square when the
model is right and the noise white, so RSS_w / N near 1 says the residual is the sensor noise.

Score: the drop in RSS_w, and the Bayesian information criterion
``BIC = N_eff ln(RSS_w / N) + k ln(N_eff)`` with k the number of fitted parameters and
``N_eff = N (1 - rho) / (1 + rho)`` the effective number of samples for residuals with lag-1
autocorrelation rho (Bartlett; the residual of a model error is far from white, and counting
every 5 ms sample as independent would make any tiny improvement "significant"). A candidate is
significant when its BIC is lower than the base model's by more than ``BIC_THRESHOLD`` (10:
"very strong" evidence, Kass & Raftery, J Am Stat Assoc 90 (1995) 773-795) *and*, with its
parameters frozen at the values fitted on the fitting runs, it lowers the held-out error by a
likelihood ratio ``N_eff,held ln(RSS_held / RSS_held,base) < -HELD_OUT_THRESHOLD`` (2: "positive"
evidence on data the fit never saw, nothing fitted there so no penalty). An effect that only soaks
up the fitting runs' noise passes the first test by chance at most and the second not at all.

Onsets. The runs are aligned at their braking onset. When every run's metadata gives the lever
onset (``t_brake_s``, e.g. from a brake-lever switch) it is used as measured; otherwise the onset
is detected from the signals and then refined by a shift of at most +/-15 ms that best aligns
the base model (:func:`refine_onsets`). A brake dead time is then indistinguishable from the
onset and is absorbed in the alignment: it is observable only with a measured lever onset.

Cost of an evaluation. An effect that acts only after the onset (brake actuation, sensors,
reflex delay, tyre relaxation, friction) restarts each evaluation from the model's cruise state
just before the onset. One that changes the cruise (drag, rolling resistance, grade) restarts
from the base cruise ``settle_s`` before the onset with the effect switched on, which lets the
cruise re-settle (the motor's speed control settles in about 1 s) instead of re-simulating the
standstill and acceleration.
"""

import copy
import dataclasses
import math
import time
from collections.abc import Sequence

import numpy as np
import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.effects import default_candidates, registry
from scooter_drake.evaluation.evaluator import Case, ModelEvaluator
from scooter_drake.evaluation.prepared import PreparedRun
from scooter_drake.parameters import Parameter, ParameterSet

BIC_THRESHOLD = 10.0
HELD_OUT_THRESHOLD = 2.0
ENTRY_DROP_PERCENT = 50.0
DEFAULT_SIGNALS = (
    "ax_deck_mps2",
    "omega_front_radps",
    "omega_rear_radps",
    "gyro_trunk_y_radps",
    "gyro_thigh_z_radps",
    "gyro_shank_z_radps",
)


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
class ResidualScore:
    """Weighted residual statistics of one model on a set of runs."""

    rss_w: float  # sum of squared noise-normalised residuals
    n: int  # number of residual samples
    rho: float  # lag-1 autocorrelation of the normalised residual
    per_signal: pd.DataFrame  # run_id, signal, rms, rms_over_noise

    @property
    def n_eff(self) -> float:
        rho = min(max(self.rho, 0.0), 0.999)
        return max(self.n * (1.0 - rho) / (1.0 + rho), 1.0)

    def bic(self, k: int, n_eff: float | None = None) -> float:
        n_eff = self.n_eff if n_eff is None else n_eff
        return n_eff * math.log(self.rss_w / self.n) + k * math.log(n_eff)


def _residuals(frame, run: PreparedRun, t_b_sim, signals, pre_s, post_s):
    t = run.data.time_s.to_numpy() - run.t_brake_s
    window = (t >= -pre_s) & (t <= post_s)
    t_sim = frame.time_s.to_numpy() - t_b_sim
    out = {}
    for signal in signals:
        if signal not in run.data or signal not in frame:
            continue
        sim = np.interp(t[window], t_sim, frame[signal].to_numpy())
        out[signal] = run.data[signal].to_numpy()[window] - sim
    return out


def score(frames: dict, runs, noise: NoiseFloor, t_b_sim, signals, pre_s, post_s):
    """:class:`ResidualScore` of simulated ``frames`` (by run id) against ``runs``."""
    rss, n, lagged, squares = 0.0, 0, 0.0, 0.0
    rows = []
    for run in runs:
        residuals = _residuals(frames[run.run_id], run, t_b_sim, signals, pre_s, post_s)
        for signal, r in residuals.items():
            z = r / noise.sd[(run.run_id, signal)]
            rss += float(z @ z)
            n += len(z)
            lagged += float(z[1:] @ z[:-1])
            squares += float(z[:-1] @ z[:-1])
            rows.append(
                {
                    "run_id": run.run_id,
                    "signal": signal,
                    "rms": float(np.sqrt(np.mean(r**2))),
                    "rms_over_noise": float(np.sqrt(np.mean(z**2))),
                }
            )
    rho = lagged / squares if squares > 0 else 0.0
    return ResidualScore(rss, n, rho, pd.DataFrame(rows))


@dataclasses.dataclass
class FitScore:
    """The fit objective of :class:`EffectModel`: RSS_w / N on ``runs`` (1 when the residual is
    the sensor noise); a diverged model scores 1e6."""

    model: "EffectModel"
    runs: tuple
    diverged: float = 1e6

    def __call__(self, frames: dict) -> float:
        s = self.model.score_frames(frames, self.runs)
        return s.rss_w / s.n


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

    def __post_init__(self):
        self.speed_factor: dict = {}  # run_id -> measured / model cruise wheel speed (match_speeds)
        # after-onset effects restart just before the residual window (the restarted run's
        # first logged sample is not a settled measurement, and the window must be simulated);
        # the others from the base cruise settle_s before the onset, to re-settle with the effect
        lead = self.pre_s + 0.05 if self.after_onset else max(self.settle_s, self.pre_s + 0.05)
        self.evaluator = ModelEvaluator(
            self._effect_base(),
            self.parameters,
            cases=(),
            window_s=self.post_s + 0.05,
            lead_s=lead,
            cruise_from_base=True,
            cruise_base=self.base,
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
        from scooter_drake.simulate import cruise_state, simulate_from

        base = cruise_state(self.base, lead_s=1.0)
        frame = simulate_from(
            self.base, base, end_time_s=self.base.maneuver.t_brake_s, strict=False
        )
        model_speed = frame["omega_front_radps"].iloc[-100:].mean()
        for run in runs:
            before = run.data[run.data.time_s < run.t_brake_s - 0.05]
            measured = before["omega_front_radps"].iloc[-100:].mean()
            self.speed_factor[run.run_id] = float(measured / model_speed)

    def share_cruise_states(self, other: "EffectModel") -> "EffectModel":
        """Use ``other``'s cruise states (they depend on the run's cruise and the lead only)."""
        self.evaluator.cruise_states = other.evaluator.cruise_states
        return self

    def prepare(self, runs) -> "EffectModel":
        """Compute the cruise states of ``runs`` here (they travel pickled to the workers)."""
        self.evaluator.prepare(self.cases(runs))
        return self

    def simulate(self, x, runs=None) -> dict:
        """Simulated frames by run id (of ``runs``, default the fitting runs) at ``x``.

        With matched cruise speeds (:meth:`match_speeds`) and an effect that changes the cruise
        (drag, rolling resistance, grade), the cut-off matched on the base model no longer
        gives the run's speed: each run is simulated again with its cut-off rescaled by the
        measured over the simulated speed before the onset, so the cruise speed stays a
        per-run nuisance and the effect is judged by what it does to the braking.
        """
        runs = self.runs if runs is None else runs
        frames = self.evaluator.simulate(x, self.cases(runs))
        if self.speed_factor and not self.after_onset:
            frames = self.evaluator.simulate(x, self._rematched(frames, runs))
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

    def score_frames(self, frames: dict, runs) -> ResidualScore:
        return score(
            frames, runs, self.noise, self.base.maneuver.t_brake_s, self.signals,
            self.pre_s, self.post_s,
        )  # fmt: skip

    def score_at(self, x, runs=None) -> ResidualScore:
        runs = self.runs if runs is None else runs
        return self.score_frames(self.simulate(x, runs), runs)

    def __call__(self, x) -> float:
        """The fit objective: RSS_w / N (1 when the residual is the sensor noise)."""
        from scooter_drake.simulate import SimulationDivergedError

        score = FitScore(self, self.runs)
        try:
            frames = self.simulate(np.asarray(x, dtype=float))
        except SimulationDivergedError:
            return score.diverged
        return score(frames)


def effect_parameters(names: Sequence[str]) -> ParameterSet:
    """The bounded parameters of the named effects, as tuning parameters."""
    known = registry()
    params = []
    for name in names:
        for p in known[name].parameters:
            start = p.neutral if p.lower <= p.neutral <= p.upper else 0.5 * (p.lower + p.upper)
            params.append(
                Parameter(
                    name=f"{name}.{p.name}",
                    path=f"effects.{name}.{p.name}",
                    lower=p.lower,
                    upper=p.upper,
                    initial=start,
                    unit=p.unit,
                    description=p.description,
                )
            )
    return ParameterSet(params)


@dataclasses.dataclass
class CandidateResult:
    name: str
    x: np.ndarray
    names: list
    units: list
    fit: ResidualScore
    held_out: ResidualScore | None
    evaluations: int
    wall_time_s: float
    uncertainty: np.ndarray  # 1-sigma from the curvature of the fit objective (nan if unknown)


def _uncertainty(model: EffectModel, x, base_value, n_eff) -> np.ndarray:
    """1-sigma of each parameter from a finite-difference curvature of RSS_w/N.

    Near the optimum RSS_w(x) ~ RSS_min + (x - x*)^2 / var * (RSS_min / N_eff); the second
    difference gives the variance (profile-free, one parameter at a time).
    """
    sigma = np.full(len(x), np.nan)
    for i, p in enumerate(model.parameters):
        h = 0.05 * (p.upper - p.lower)
        lo, hi = max(p.lower, x[i] - h), min(p.upper, x[i] + h)
        if hi - lo < 1e-12:
            continue
        xl, xh = x.copy(), x.copy()
        xl[i], xh[i] = lo, hi
        f0, fl, fh = base_value, model(xl), model(xh)
        curvature = (fl - 2 * f0 + fh) / (0.5 * (hi - lo)) ** 2
        if curvature > 0:
            # f = RSS/N; chi2 rises by 1 (N_eff units) at 1 sigma: var = 2 f0 / (N_eff * curv)
            sigma[i] = math.sqrt(2.0 * f0 / (n_eff * curvature))
    return sigma


def fit_candidate(model: EffectModel, held_out_runs=(), *, max_evaluations: int = 40):
    """Fit ``model``'s effect parameters (BOBYQA) and score it on fitting and held-out runs."""
    from scooter_drake.tuning.problem import TuningProblem
    from scooter_drake.tuning.solvers import solve

    start = time.perf_counter()
    problem = TuningProblem(model.parameters, model)
    result = solve(
        problem,
        method="bobyqa",
        seed=0,
        progress=False,
        options={"max_evaluations": max_evaluations},
    )
    x = np.asarray(result.x, dtype=float)
    fit = model.score_at(x)
    held = model.score_at(x, held_out_runs) if held_out_runs else None
    sigma = _uncertainty(model, x, fit.rss_w / fit.n, fit.n_eff)
    return CandidateResult(
        name="+".join(model.effect_names),
        x=x,
        names=model.parameters.names,
        units=[p.unit for p in model.parameters],
        fit=fit,
        held_out=held,
        evaluations=result.n_evaluations,
        wall_time_s=time.perf_counter() - start,
        uncertainty=sigma,
    )


def _fit_one(args):
    model, held_out, max_evaluations = args
    return fit_candidate(model, held_out, max_evaluations=max_evaluations)


def refine_onsets(model: "EffectModel", runs, *, span_s: float = 0.015, step_s: float = 0.0005):
    """Runs with their braking onset moved by the shift (within +/- ``span_s``) that best aligns
    them with ``model``: the onset detector's +/-5 ms scatter would otherwise dominate the
    residual of the sharp deck a_x transient and of a locking wheel at the onset.
    """
    frames = model.simulate(np.zeros(0), runs)
    t_b_sim = model.base.maneuver.t_brake_s
    refined = []
    for run in runs:
        best, best_shift = math.inf, 0.0
        for shift in np.arange(-span_s, span_s + 1e-12, step_s):
            trial = dataclasses.replace(run, t_brake_s=run.t_brake_s + shift)
            s = score({run.run_id: frames[run.run_id]}, [trial], model.noise,
                      t_b_sim, model.signals, model.pre_s, model.post_s)  # fmt: skip
            if s.rss_w < best:
                best, best_shift = s.rss_w, shift
        refined.append(dataclasses.replace(run, t_brake_s=run.t_brake_s + best_shift))
    return tuple(refined)


def rank_candidates(
    base: SimulationConfig,
    fit_runs,
    held_out_runs=(),
    *,
    candidates: Sequence[str] | None = None,
    signals: Sequence[str] = DEFAULT_SIGNALS,
    noise: NoiseFloor | None = None,
    workers: int = 1,
    max_evaluations: int = 40,
    progress: bool = True,
    match_speeds: bool = False,
    refine: bool = True,
    speed_factor: dict | None = None,
):
    """Fit every candidate; returns (ranked table, base scores, candidate results).

    ``match_speeds`` scales the model's motor cut-off per run so that its cruise speed is the
    run's (for campaigns whose cruise speed scatters). It also hides a cruise-speed change that
    an effect causes (drag lowers the cruise speed), so it is off by default. ``refine`` aligns
    detected onsets on the base model (:func:`refine_onsets`); off when the onsets are measured.
    """
    from tqdm import tqdm

    from scooter_drake.executors import make_executor

    fit_runs, held_out_runs = tuple(fit_runs), tuple(held_out_runs)
    all_runs = fit_runs + held_out_runs
    signals = tuple(s for s in signals if all(s in r.data for r in all_runs))
    noise = noise or NoiseFloor.from_runs(all_runs, signals)
    candidates = list(candidates or default_candidates())
    base_model = EffectModel(base, (), None, fit_runs, noise, signals)
    if speed_factor is not None:  # measured once by the caller (EffectModel.match_speeds)
        base_model.speed_factor = dict(speed_factor)
    elif match_speeds:
        base_model.match_speeds(all_runs)
    if refine:  # detected onsets: align them on the base model (see the module docstring)
        fit_runs = refine_onsets(base_model, fit_runs)
        if held_out_runs:
            held_out_runs = refine_onsets(base_model, held_out_runs)
    base_model.runs = fit_runs
    base_fit = base_model.score_at(np.zeros(0))
    base_held = base_model.score_at(np.zeros(0), held_out_runs) if held_out_runs else None
    models = []
    for name in candidates:
        model = EffectModel(base, (name,), effect_parameters([name]), fit_runs, noise, signals)
        model.speed_factor = dict(base_model.speed_factor)
        models.append(model.share_cruise_states(base_model).prepare(all_runs))
    if progress:
        print(f"cruise states ready for {len(models)} candidates", flush=True)
    jobs = [(m, held_out_runs, max_evaluations) for m in models]
    results = []
    with make_executor(workers=workers) as executor:
        bar = tqdm(total=len(jobs), desc="candidates", unit="effect", disable=not progress)
        for _, result in executor.map_as_completed(_fit_one, jobs):
            results.append(result)
            bar.update()
        bar.close()
    table = candidate_table(results, base_fit, base_held)
    return table, (base_fit, base_held), {r.name: r for r in results}


def candidate_table(results, base_fit: ResidualScore, base_held: ResidualScore | None):
    """Ranked table: error drop, BIC difference, held-out change, significance.

    Each comparison (base vs candidate) counts the effective samples of the candidate's own
    residual: under the hypothesis that the candidate is the true model its residual is the
    noise, whose autocorrelation sets N_eff. (The base residual's autocorrelation is that of the
    very structure the effect explains, and would make every effect look insignificant.)
    """
    rows = []
    for r in results:
        k = len(r.x)
        n_eff = r.fit.n_eff
        bic_base = base_fit.bic(0, n_eff)
        bic = r.fit.bic(k, n_eff)
        row = {
            "effect": r.name,
            "parameters": ", ".join(
                f"{n.split('.', 1)[1]} = {v:.4g} +/- {s:.2g} {u}"
                for n, v, s, u in zip(r.names, r.x, r.uncertainty, r.units, strict=True)
            ),
            "fit RSS_w/N": r.fit.rss_w / r.fit.n,
            "fit error drop [%]": 100 * (1 - r.fit.rss_w / base_fit.rss_w),
            "delta BIC": bic - bic_base,
            "evaluations": r.evaluations,
        }
        if base_held is not None and r.held_out is not None:
            row["held-out RSS_w/N"] = r.held_out.rss_w / r.held_out.n
            row["held-out error drop [%]"] = 100 * (1 - r.held_out.rss_w / base_held.rss_w)
        held_ok = True
        if base_held is not None and r.held_out is not None:
            # nothing is fitted on the held-out runs: the log-likelihood ratio, no penalty
            row["held-out delta"] = r.held_out.n_eff * math.log(r.held_out.rss_w / base_held.rss_w)
            held_ok = row["held-out delta"] < -HELD_OUT_THRESHOLD
        row["significant"] = bool(row["delta BIC"] < -BIC_THRESHOLD and held_ok)
        # forward selection lets a candidate in that explains most of the residual even when
        # another missing effect's structure in its residual weakens its evidence; whether it
        # stays is decided by the deletion test of the final model (:func:`deletion_tests`)
        row["enters"] = bool(
            row["significant"]
            or (row["delta BIC"] < 0.0 and row["fit error drop [%]"] >= ENTRY_DROP_PERCENT)
        )
        rows.append(row)
    table = pd.DataFrame(rows).sort_values("delta BIC").reset_index(drop=True)
    table.index = table.index + 1
    table.index.name = "rank"
    return table


def deletion_tests(
    base: SimulationConfig, joint: CandidateResult, fit_runs, held_out_runs, noise, signals,
    base_scores, speed_factor: dict | None = None,
) -> pd.DataFrame:  # fmt: skip
    """Does each effect of a fitted multi-effect model earn its place? One row per effect.

    The final model (every chosen effect at its jointly fitted values) is compared with the
    same model without that effect (its parameters at their neutral values, the others
    frozen): ``delta BIC`` with the final model's effective sample count, and the held-out
    log-likelihood ratio. An effect stays when both pass the thresholds of
    :func:`candidate_table` (``significant``).
    """
    names = joint.name.split("+")
    fit_runs, held_out_runs = tuple(fit_runs), tuple(held_out_runs)
    n_eff = joint.fit.n_eff
    k_all = len(joint.x)
    rows = []
    for name in names:
        others = [n for n in names if n != name]
        if others:
            keep = [i for i, p in enumerate(joint.names) if not p.startswith(name + ".")]
            model = EffectModel(base, tuple(others), effect_parameters(others), fit_runs,
                                noise, tuple(signals))  # fmt: skip
            model.speed_factor = dict(speed_factor or {})
            x = joint.x[keep]
            without_fit = model.score_at(x)
            without_held = model.score_at(x, held_out_runs) if held_out_runs else None
            k = len(keep)
        else:
            without_fit, without_held = base_scores
            k = 0
        row = {
            "effect": name,
            "delta BIC": joint.fit.bic(k_all, n_eff) - without_fit.bic(k, n_eff),
            "fit error drop [%]": 100 * (1 - joint.fit.rss_w / without_fit.rss_w),
        }
        held_ok = True
        if without_held is not None and joint.held_out is not None:
            row["held-out delta"] = joint.held_out.n_eff * math.log(
                joint.held_out.rss_w / without_held.rss_w
            )
            held_ok = row["held-out delta"] < -HELD_OUT_THRESHOLD
        row["significant"] = bool(row["delta BIC"] < -BIC_THRESHOLD and held_ok)
        rows.append(row)
    return pd.DataFrame(rows)
