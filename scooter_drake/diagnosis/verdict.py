"""The diagnosis' verdict: does the final model explain the whole record, or not?

The candidates are fitted on the braking window, but the record holds more evidence: a road
grade reads g sin(grade) on the deck accelerometer at standstill, drag and rolling resistance
set the acceleration and the cruise speed, a gyro bias shows at standstill. Here every model is
simulated over each run's whole record (standstill, acceleration, cruise, braking, stop), on
the run's own onset time and lever level, and its residual is compared per signal and phase
with two floors:

* the sensor noise of the run (:class:`~scooter_drake.diagnosis.attribution.NoiseFloor`,
  estimated on the run's own record);
* the scatter between repetitions: at each time from the onset, the standard deviation of the
  measured signal across the runs of one level, pooled over the phase. Run-to-run variation
  (lever level, cruise speed, sensor biases) is what no single model can follow; this is the
  empirical floor of what any model can explain (it contains the noise).

The floor of a (run, signal, phase) is the larger of the two. The residual's level is
``RMS(residual) / floor`` pooled over the runs (1: at the floor).

* A **refutation** (model-based fault isolation: the candidate's signature must match the
  residual's in every phase it moves, Gertler 1998, Isermann 2006): a candidate is refuted when
  adding it raises, by more than one floor variance, the mean-square residual of a (signal,
  phase) that is at its floor without it; the report names the phase and the signal.
* The **adequacy test** (Ljung 1999: a model is not falsified when its residual is at the noise
  and white): the final model is adequate when every (signal, phase) with enough samples is
  within :data:`ADEQUATE_RATIO` of its floor.

Verdicts: ``explained`` (effects chosen, the final model adequate), ``partly_explained``
(effects chosen, but a residual above the floor remains: an effect outside the library, with
where and in which signals it shows), ``nothing_found`` (no library effect chosen; when the
model is not adequate either, the report says that something outside the library is missing).
"""

from __future__ import annotations

import collections
import contextlib
import copy
import dataclasses
import math

import numpy as np
import pandas as pd

from scooter_drake.config import SimulationConfig, results_key
from scooter_drake.diagnosis.phases import phase_labels
from scooter_drake.schema import LOCK_OMEGA_RADPS, TIME

# Phases of the whole record, and the labels of phase_labels each one pools.
RECORD_PHASES = {
    "standstill": ("standstill",),
    "acceleration": ("acceleration",),
    "cruise": ("cruise",),
    "braking": ("braking onset", "braking", "lock"),
    "stop": ("stop",),
}
ADEQUATE_RATIO = 2.0  # residual RMS within twice its floor: at the floor
REFUTE_FLOOR_VARIANCES = 1.0  # a candidate may not add more mean-square residual than this
#: A candidate must remove at least this fraction of the excess mean-square residual (above
#: the floor) of one (signal, phase) above its floor: a 0.017 % grade was "significant" by
#: its BIC on a tyre-law truth and removed 4 % of the excess of the cell it moved most
MIN_EXPLAINED_FRACTION = 0.25
MIN_SAMPLES = 40  # (signal, phase) cells with fewer samples over all runs are not judged
VERDICTS = ("explained", "partly_explained", "nothing_found")
ONSET_TAIL_S = 0.05  # a record "until the onset" ends this long after it [s]
RECORD_STANDSTILL_S = 2.0  # standstill simulated before the throttle [s]
RECORD_AFTER_STOP_S = 2.0  # braking simulated past the run's measured stop [s]


def _braking_span(config: SimulationConfig, run) -> float:
    """The braking simulated for ``run``: to its measured stop plus RECORD_AFTER_STOP_S (the
    stop: the last sample where a wheel spins faster than the lock threshold), at most the
    model's."""
    t = run.data[TIME].to_numpy() - float(run.t_brake_s)
    wheels = [w for w in ("omega_front_radps", "omega_rear_radps") if w in run.data]
    if not wheels:
        return config.maneuver.braking_s
    spinning = np.any([np.abs(run.data[w].to_numpy()) > LOCK_OMEGA_RADPS for w in wheels], axis=0)
    after = np.flatnonzero(spinning & (t > 0.0))
    stop = t[after[-1]] if len(after) else 0.0
    return float(min(config.maneuver.braking_s, stop + RECORD_AFTER_STOP_S))


def record_config(
    config: SimulationConfig, run, speed_factor: float | None = None, until_onset: bool = False
):
    """``config`` over the whole record of ``run``: its onset time, lever level, cruise speed
    (``until_onset``: the record up to just after the braking onset).

    The onset moves by lengthening the acceleration phase (the motor's speed control holds the
    cruise speed after it), as the virtual rig does for the truth. Nothing moves at standstill
    or once stopped, so neither is simulated longer than it tells: the standstill is cut to
    :data:`RECORD_STANDSTILL_S` (:func:`_record_frame` moves the frame's time to the run's),
    the braking ends :data:`RECORD_AFTER_STOP_S` after the run's measured stop; the samples
    outside the simulated span are not compared.
    """
    out = copy.deepcopy(config)
    out.maneuver.braking_s = ONSET_TAIL_S if until_onset else _braking_span(config, run)
    out.numerics.log_period_s = out.numerics.time_step_s
    shift = float(run.t_brake_s) - out.maneuver.t_brake_s
    out.maneuver.standstill_s = min(out.maneuver.standstill_s, RECORD_STANDSTILL_S)
    if out.maneuver.acceleration_s + shift <= out.maneuver.throttle_ramp_s:
        raise ValueError(
            f"run {run.run_id}: braking onset t_b = {run.t_brake_s:.3f} s is earlier than the "
            f"model's acceleration allows ({config.maneuver.t_brake_s:.3f} s - "
            f"{out.maneuver.acceleration_s - out.maneuver.throttle_ramp_s:.3f} s)"
        )
    out.maneuver.acceleration_s += shift
    out.maneuver.braking_level = float(run.braking_level)
    if speed_factor is not None:
        out.powertrain.cutoff_speed_kmh *= float(speed_factor)
    return out


def simulate_records(
    config: SimulationConfig,
    runs,
    speed_factor: dict | None = None,
    executor=None,
    until_onset: bool = False,
) -> dict:
    """The whole-record simulation of ``config`` for each run, by run id (never raises on a
    diverging model: a diverged run's frame is None); the runs in parallel on ``executor``
    (:func:`scooter_drake.executors.make_executor`) when given.

    With ``speed_factor`` (matched cruise speeds), each run's cut-off is rescaled once more by
    the measured over the simulated speed just before the onset, so that the model, whatever
    effects it carries, cruises at the run's speed: the cruise speed is a per-run nuisance
    (as in :meth:`~scooter_drake.diagnosis.attribution.EffectModel.simulate`).

    Effects that change only what the sensors report (``Effect.measurement_only``) are not
    simulated: the records of the model without them are, and measured with them (a gyro bias
    on the base model's records is those records, remembered, plus the bias).
    """
    dynamic, sensors = split_sensors(config)
    if sensors:
        frames = simulate_records(dynamic, runs, speed_factor, executor, until_onset)
        return {run_id: _measured(frame, sensors, config) for run_id, frame in frames.items()}
    jobs = [(config, run, (speed_factor or {}).get(run.run_id), until_onset) for run in runs]
    keys = [_memo_keys(job) for job in jobs] if _MEMO is not None else [None] * len(jobs)
    known = [_remembered(job, k) for job, k in zip(jobs, keys, strict=True)]
    todo = [job for job, frame in zip(jobs, known, strict=True) if frame is None]
    made = iter(
        executor.map(_record_frame, todo) if executor is not None else map(_record_frame, todo)
    )
    frames = {}
    for job, k, frame in zip(jobs, keys, known, strict=True):
        if frame is None:
            frame = next(made)
            if k is not None and frame is not None:
                _keep(k[0], frame)
        kept = k is not None and frame is not None  # the caller may change its copy
        frames[job[1].run_id] = frame.copy() if kept else frame
    return frames


def split_sensors(config: SimulationConfig) -> tuple:
    """(``config`` without its measurement-only effects, those effects as (effect, values)):
    (``config``, []) when there are none, or when one of them comes before an effect that
    changes the dynamics and the frame too (a grade's accelerometer term): the sensors are
    then measured in the config's order, as the diagram does."""
    from scooter_drake.effects import Effect, active_effects

    effects = active_effects(config)
    sensor = [effect.measurement_only() for effect, _ in effects]
    if not any(sensor):
        return config, []
    first = sensor.index(True)
    later = [e for (e, _), s in zip(effects[first:], sensor[first:], strict=True) if not s]
    if any(type(e).measure is not Effect.measure for e in later):
        return config, []
    dynamic = copy.deepcopy(config)
    sensors = [pair for pair, s in zip(effects, sensor, strict=True) if s]
    names = {effect.name for effect, _ in sensors}
    dynamic.effects = {k: v for k, v in config.effects.items() if k not in names}
    return dynamic, sensors


def _measured(frame: pd.DataFrame | None, sensors, config) -> pd.DataFrame | None:
    """``frame`` as the measurement-only effects ``sensors`` report it (None stays None)."""
    if frame is None:
        return None
    for effect, values in sensors:
        frame = effect.measure(frame, values, config)
    return frame


_MEMO: collections.OrderedDict | None = None  # see remembered_records
MEMO_SIZE = 40  # frames kept (about 4 MB each for the anatomical model's record)


@contextlib.contextmanager
def remembered_records():
    """Within this context, :func:`simulate_records` in this process makes a record only once.

    A diagnosis simulates the base model's records more than once: the whole-record evidence,
    then its scores through the braking and up to the onset. A simulation is deterministic, so
    the frame is kept, keyed by the model as the record simulates it (:func:`record_config`),
    the run (its id, onset, level and a digest of its data), the cut-off factor and the span; a
    record up to the onset is the first part of the same record through the braking (the same
    steps up to its end), so it is cut from it. Candidate fits on workers are not affected
    (their frames differ at every x).
    """
    global _MEMO
    outer, _MEMO = _MEMO, collections.OrderedDict()
    try:
        yield
    finally:
        _MEMO = outer


def remember_records(config: SimulationConfig, runs, speed_factor, frames: dict,
                     until_onset: bool = False) -> None:  # fmt: skip
    """Keep ``frames`` (run id -> the record of ``config`` for it, as :func:`simulate_records`
    made it, e.g. on a worker in a candidate's fit) for the records asked for next (the
    evidence check of that candidate). Nothing outside :func:`remembered_records`, nor for a
    config with measurement-only effects (its records are kept without them)."""
    if _MEMO is None or split_sensors(config)[1]:
        return
    for run in runs:
        frame = frames.get(run.run_id)
        if frame is not None:
            job = (config, run, (speed_factor or {}).get(run.run_id), until_onset)
            _keep(_memo_keys(job)[0], frame.copy())


def _keep(key, frame: pd.DataFrame) -> None:
    """Remember ``frame`` under ``key``, the oldest forgotten beyond :data:`MEMO_SIZE`."""
    _MEMO[key] = frame
    while len(_MEMO) > MEMO_SIZE:
        _MEMO.popitem(last=False)


def _memo_keys(job) -> tuple:
    """(the key of ``job``'s record, the key of the same record through the braking)."""
    from scooter_drake.diagnosis.checkpoint import run_digest

    config, run, factor, until_onset = job
    model = results_key(record_config(config, run))
    run_key = (*run_digest(run), float(run.braking_level))
    return (model, run_key, factor, until_onset), (model, run_key, factor, False)


def _remembered(job, keys) -> pd.DataFrame | None:
    if keys is None:
        return None
    frame = _MEMO.get(keys[0])
    if frame is None and job[3]:  # up to the onset: the first part of the whole record
        whole = _MEMO.get(keys[1])
        if whole is not None:
            end = float(job[1].t_brake_s) + ONSET_TAIL_S + 0.5 * job[0].numerics.time_step_s
            frame = whole[whole[TIME] <= end].copy()
            _MEMO[keys[0]] = frame
    return frame


def _record_frame(job):
    """The whole-record frame of one (config, run, cut-off factor or None, until onset), or
    None."""
    from scooter_drake.simulate import SimulationDivergedError, simulate, simulate_checkpointed

    config, run, factor, until_onset = job
    removed = config.maneuver.standstill_s - min(config.maneuver.standstill_s, RECORD_STANDSTILL_S)

    def rematched(frame) -> SimulationConfig:  # the cut-off that gives the run's cruise speed
        ratio = speed_ratio(
            frame.assign(**{TIME: frame[TIME] + removed}), float(run.t_brake_s), run
        )
        return record_config(config, run, factor * ratio, until_onset)

    try:
        first_config = record_config(config, run, factor, until_onset)
        if factor is None:
            frame = simulate(first_config)
        elif not config.numerics.reuse_between_runs:  # the old path: both runs from rest
            frame = simulate(rematched(simulate(first_config)))
        else:  # the first run only to measure its cruise speed: up to just after the onset
            first_config = record_config(config, run, factor, until_onset=True)
            first = simulate_checkpointed(first_config)
            second_config = rematched(first.frame)
            # the two runs differ in the motor cut-off only: the same until the speed nears it
            # (and the first run up to its onset is the first part of its whole record)
            frame = first.rerun(
                second_config, same_drive_until(first.raw, first_config, second_config)
            )
        frame[TIME] += removed
    except SimulationDivergedError:
        return None
    return frame


def same_drive_until(raw: pd.DataFrame, first: SimulationConfig, second: SimulationConfig) -> float:
    """The time [s] up to which the run ``raw`` of ``first`` is also that of ``second``, a config
    that differs from it in the motor cut-off speed only: the cut-off acts only above the speed
    where its torque fade starts (``systems/powertrain.py``), so the runs part when the driven
    front wheel first reaches the lower of the two fade speeds (one step earlier; never, if it
    does not). ``raw`` must be logged at every plant step (:func:`record_config` does): at a
    coarser rate the speed could cross between two samples unseen."""
    if first.numerics.log_period_s != first.numerics.time_step_s:
        raise ValueError(
            f"same_drive_until: the run is logged every {first.numerics.log_period_s} s, not at "
            f"every plant step ({first.numerics.time_step_s} s)"
        )
    threshold = min(
        first.powertrain.fade_wheel_speed_radps, second.powertrain.fade_wheel_speed_radps
    )
    above = np.flatnonzero(raw["omega_front_radps"].to_numpy() >= threshold)
    if not len(above):
        return math.inf
    return float(raw[TIME].iloc[above[0]]) - first.numerics.log_period_s


def speed_wheel(data: pd.DataFrame) -> str | None:
    """The wheel whose spin rate measures the scooter's speed before the onset: the rear one,
    free-rolling (the front hub motor drives the front wheel, whose speed carries the drive
    slip, and the drive slip depends on a tyre law the model may get wrong), else the front."""
    for wheel in ("omega_rear_radps", "omega_front_radps"):
        if wheel in data:
            return wheel
    return None


def speed_ratio(frame: pd.DataFrame, t_b_sim: float, run) -> float:
    """Measured over simulated speed (:func:`speed_wheel`) in the 0.25 s before each one's
    onset (1 if undefined): the factor on the motor cut-off that brings the model to the run's
    speed."""
    wheel = speed_wheel(run.data)
    if wheel is None or wheel not in frame:
        return 1.0
    t_sim = frame[TIME] - t_b_sim
    t_meas = run.data[TIME] - run.t_brake_s
    sim = frame[wheel][(t_sim > -0.3) & (t_sim < -0.05)].mean()
    meas = run.data[wheel][(t_meas > -0.3) & (t_meas < -0.05)].mean()
    ratio = float(meas / sim) if sim else math.nan
    return ratio if math.isfinite(ratio) and ratio > 0 else 1.0


def _measured_labels(frame: pd.DataFrame, t_b: float, times: np.ndarray) -> np.ndarray:
    """Whole-record phase of each measured sample time, from the simulated ``frame``."""
    labels = phase_labels(frame, t_b).astype(str).to_numpy()
    index = np.clip(np.searchsorted(frame[TIME].to_numpy(), times), 0, len(labels) - 1)
    grouped = np.full(len(times), "", dtype=object)
    for phase, members in RECORD_PHASES.items():
        grouped[np.isin(labels[index], members)] = phase
    return grouped


def phase_frames(base_frames: dict, runs) -> dict:
    """Per run id: the record phase of every measured sample (from the base model's run)."""
    out = {}
    for run in runs:
        frame = base_frames.get(run.run_id)
        if frame is None:
            raise ValueError(f"run {run.run_id}: the base model diverges over the whole record")
        times = run.data[TIME].to_numpy()
        out[run.run_id] = _measured_labels(frame, float(run.t_brake_s), times)
    return out


def scatter_floor(runs, signals, phases: dict, grid_step_s: float = 0.005) -> dict:
    """(level, signal, phase) -> the standard deviation across the runs of one level of the
    measured signal, at equal time from the onset, pooled (RMS) over the phase."""
    out = {}
    by_level: dict = {}
    for run in runs:
        by_level.setdefault(run.braking_level, []).append(run)
    for level, group in by_level.items():
        if len(group) < 2:
            continue
        start = max(float(r.data[TIME].iloc[0] - r.t_brake_s) for r in group)
        end = min(float(r.data[TIME].iloc[-1] - r.t_brake_s) for r in group)
        grid = np.arange(start, end, grid_step_s)
        first = group[0]
        label_of = phases[first.run_id]
        t_first = first.data[TIME].to_numpy() - first.t_brake_s
        index = np.clip(np.searchsorted(t_first, grid), 0, len(label_of) - 1)
        grid_phase = label_of[index]
        for signal in signals:
            values = np.array(
                [np.interp(grid, r.data[TIME] - r.t_brake_s, r.data[signal]) for r in group]
            )
            sd = values.std(axis=0, ddof=1)
            for phase in RECORD_PHASES:
                cell = grid_phase == phase
                if cell.sum() >= 2:
                    out[(level, signal, phase)] = float(math.sqrt(np.mean(sd[cell] ** 2)))
    return out


@dataclasses.dataclass
class Floors:
    """The floors of a campaign (see the module docstring) and its runs' record phases."""

    noise: object  # NoiseFloor
    scatter: dict  # (level, signal, phase) -> sd
    phases: dict  # run_id -> phase label per measured sample

    def of(self, run, signal: str, phase: str) -> float:
        noise = self.noise.sd.get((run.run_id, signal), 0.0)
        return max(noise, self.scatter.get((run.braking_level, signal, phase), 0.0))


def make_floors(base_frames: dict, runs, signals, noise) -> Floors:
    phases = phase_frames(base_frames, runs)
    return Floors(noise, scatter_floor(runs, signals, phases), phases)


def record_residuals(frames: dict, runs, signals, floors: Floors) -> pd.DataFrame:
    """Per signal and phase, pooled over the runs: samples ``n``, mean-square residual ``ms``,
    mean-square floor ``floor_ms`` and ``ratio`` = sqrt(ms / floor_ms). A run whose frame is None
    (diverged) scores an infinite residual."""
    cells: dict = {}
    for run in runs:
        frame = frames.get(run.run_id)
        labels = floors.phases[run.run_id]
        times = run.data[TIME].to_numpy()
        for signal in signals:
            if signal not in run.data or (frame is not None and signal not in frame):
                continue
            measured = run.data[signal].to_numpy()
            inside = np.ones(len(times), dtype=bool)
            if frame is None:
                residual = np.full(len(times), np.inf)
            else:
                residual = measured - np.interp(times, frame[TIME], frame[signal])
                inside = (times >= frame[TIME].iloc[0]) & (times <= frame[TIME].iloc[-1])
            for phase in RECORD_PHASES:
                mask = (labels == phase) & inside
                if not mask.any():
                    continue
                cell = cells.setdefault((signal, phase), [0, 0.0, 0.0])
                floor = floors.of(run, signal, phase)
                cell[0] += int(mask.sum())
                cell[1] += float(np.sum(residual[mask] ** 2))
                cell[2] += floor**2 * int(mask.sum())
    rows = [
        {
            "signal": signal,
            "phase": phase,
            "n": n,
            "ms": ss / n,
            "floor_ms": fs / n,
            "ratio": math.sqrt(ss / fs) if fs > 0 else math.inf,
        }
        for (signal, phase), (n, ss, fs) in cells.items()
    ]
    return pd.DataFrame(rows, columns=["signal", "phase", "n", "ms", "floor_ms", "ratio"])


def refutation(with_effect: pd.DataFrame, without: pd.DataFrame) -> pd.DataFrame:
    """The (signal, phase) cells that refute an effect: the model without it is at the floor
    there, and adding it raised the mean-square residual by more than
    :data:`REFUTE_FLOOR_VARIANCES` floor variances (empty: not refuted).

    Only cells at the floor can refute: there the data show no effect, so an effect that moves
    them predicts what is not there (its signature does not match). Where the residual is
    already above its floor, another missing effect is at work, and a candidate fitted
    without it may make that cell worse or better: no evidence either way."""
    joined = with_effect.merge(without, on=["signal", "phase"], suffixes=("", "_without"))
    joined = joined[(joined.n >= MIN_SAMPLES) & (joined.ratio_without <= ADEQUATE_RATIO)]
    rise = (joined.ms - joined.ms_without) / joined.floor_ms
    joined = joined.assign(rise_in_floor_variances=rise)
    worse = joined[rise > REFUTE_FLOOR_VARIANCES]
    return worse[["signal", "phase", "ratio_without", "ratio", "rise_in_floor_variances"]]


def support(with_effect: pd.DataFrame, without: pd.DataFrame) -> tuple:
    """(fraction, signal, phase, ratio without, ratio with) of the (signal, phase) above its
    floor of which adding an effect removes the largest fraction of the excess mean-square
    residual, (ms_without - ms) / (ms_without - floor_ms); (0.0, "", "", nan, nan) when no
    cell is above its floor (there is nothing left to explain).

    The significance of a fit counts every sample, so on a long record a physically
    negligible parameter can be "significant" by a fraction of a floor variance; an effect
    that is there explains most of the residual in the cells of its signature."""
    joined = with_effect.merge(without, on=["signal", "phase"], suffixes=("", "_without"))
    joined = joined[(joined.n >= MIN_SAMPLES) & (joined.ratio_without > ADEQUATE_RATIO)]
    if not len(joined):
        return 0.0, "", "", math.nan, math.nan
    fraction = (joined.ms_without - joined.ms) / (joined.ms_without - joined.floor_ms)
    best = joined.loc[fraction.idxmax()]
    return (float(fraction.max()), str(best.signal), str(best.phase),
            float(best.ratio_without), float(best.ratio))  # fmt: skip


def worst_cell(table: pd.DataFrame) -> tuple[float, str, str]:
    """(ratio, signal, phase) of the judged cell furthest above its floor."""
    judged = table[table.n >= MIN_SAMPLES]
    if not len(judged):
        return math.nan, "", ""
    row = judged.loc[judged.ratio.idxmax()]
    return float(row.ratio), str(row.signal), str(row.phase)


def implausible_values(result) -> list[str]:
    """The fitted parameters of a candidate outside their plausible range, as text."""
    from scooter_drake.effects import registry

    known = registry()
    out = []
    for name, value in zip(result.names, result.x, strict=True):
        effect, parameter = name.split(".", 1)
        (spec,) = [p for p in known[effect].parameters if p.name == parameter]
        if not spec.is_plausible(float(value)):
            low, high = spec.plausible_range
            out.append(
                f"{name} = {value:.4g} {spec.unit} outside its plausible range "
                f"[{low:g}, {high:g}] {spec.unit} ({spec.source or 'search bounds'})"
            )
    return out


def verdict_of(chosen, after: pd.DataFrame) -> tuple[str, bool, float, str, str]:
    """(verdict, adequate, remaining residual over floor, worst signal, worst phase)."""
    ratio, signal, phase = worst_cell(after)
    adequate = bool(math.isfinite(ratio) and ratio <= ADEQUATE_RATIO)
    if not chosen:
        return "nothing_found", adequate, ratio, signal, phase
    return ("explained" if adequate else "partly_explained"), adequate, ratio, signal, phase
