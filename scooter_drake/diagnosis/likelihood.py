"""The likelihood a candidate is fitted and judged with: noise-weighted residuals, and a model
discrepancy per (run, signal, phase) cell.

The residual of signal k in run r (measured - simulated, aligned at the run's braking onset)
over the window ``[t_b - pre_s, t_b + post_s]`` is divided by the run's sensor noise sigma_{k,r}
(:class:`~scooter_drake.diagnosis.attribution.NoiseFloor`): z = r / sigma. Its square sum RSS_w
over the N samples is a chi-square when the model is right, so RSS_w / N near 1 says the
residual is the sensor noise; it is reported, and it sets the error drop of the candidate table.

The fit and the significance do not use RSS_w, though. A real model is never exactly right:
beside the effect a candidate stands for, the residual holds a *model discrepancy* that no
candidate explains (another tyre law, a rider that moves otherwise), and a parameter fitted by
least squares without it is biased, pulled to absorb the discrepancy where it is largest
(Kennedy & O'Hagan, J R Stat Soc B 63 (2001) 425-464; Brynjarsdottir & O'Hagan, Inverse
Problems 30 (2014) 114007). Here the discrepancy is white with its own variance delta_c^2 in
each cell c = (run, signal, phase of the base model: pre-onset, braking onset, braking, lock,
stop), and the measurement z_c ~ N(0, 1 + delta_c^2). Profiling delta_c out (its maximum
likelihood value: the cell's mean square minus the noise) leaves, up to a constant,

    -2 ln L = J = sum_c n_c ln(max(mean_c z^2, 1))

(Box & Draper, Biometrika 52 (1965) 355-365, for responses of unknown variance). Each cell
counts by how much of its own residual a candidate removes, not by its absolute size: a phase
the model gets badly wrong for a reason no candidate stands for (a locking wheel under another
tyre law) still moves the fit, but no longer decides it. A cell at the noise (mean z^2 <= 1)
contributes 0: the data there cannot tell models apart.

Sensor bias: the accelerometer's offset of each run (:data:`OFFSET_SIGNALS`) is a nuisance,
profiled out by subtracting the run's mean residual over its steady reference (the standstill
of a record, else the cruise before the onset). Otherwise a fixed 0.02 m/s^2 bias reads as a
0.2 % grade at standstill and, with the standstill's many white samples, makes a grade of
0.005 % "significant" on data with none. An effect that only offsets the accelerometer (a
grade at standstill) is then seen by what it does to the motion (the wheel speeds).

Wheel speeds by their slopes (``score(..., slopes=True)``, :data:`SLOPE_SIGNALS`; an option of
whole-record fits, ``EffectModel.wheel_slopes``, **off by default**): the least-squares slope of
the residual over consecutive blocks of :data:`SLOPE_BLOCK_S` within one phase, in units of
its noise if the noise were white (sigma / sqrt(sum (i - i_mean)^2)); standstill keeps the
levels. A wheel speed is the time integral of the force balance, so its level carries every
earlier force error for the rest of the acceleration: under another tyre law than the
model's, the traction-limited launch leaves the model's speed ahead for seconds, and a drag
area fitted on the levels absorbed that lag (0.756 m^2 for 0.6 injected); by the slopes, the
force balance at each moment (the derivative prefilter of output-error identification,
Ljung, System Identification, 1999, section 14.4), 0.660 m^2. It is off because on it a brake
lag on a wet road (controlled rig) is not found as the pair it is: in session 8 a drag area
of 0.51 m^2 was chosen; in session 9, with road friction fitted on the record through the
braking (it changes the traction-limited launch: its launch residual, left by a fit on the
braking window alone, had gone to drag), drag still ranked first, road friction fitted by
the slopes was refuted, and the brake lag alone was sized 40 + 68 ms ("partly explained",
224 -> 162 x floor in the front wheel's acceleration). (Session 8 guessed the wheel speeds'
quantisation as the cause; the launch residual of road friction was the part found.)
docs/results/diagnosis-proofs.md.
Since session 18 a record cut at the onset is scored without the wheel speeds when the deck
accelerometer is there (:attr:`~scooter_drake.diagnosis.effect_model.EffectModel.scored_signals`:
0.6605 m^2 on the same truth), so the slopes matter only to fits through the braking and to
data without the accelerometer.

``BIC = (N_eff / N) J + k ln(N_eff)`` with k fitted parameters and ``N_eff = N (1 - rho) /
(1 + rho)`` for residuals of lag-1 autocorrelation rho (Bartlett), from the candidate's own
residual (under the hypothesis that the candidate is right, it is the noise); with one cell it
is the familiar ``N_eff ln(RSS_w / N) + k ln N_eff`` (up to a constant). (Counting each cell
with the effective samples of the *base* model's residual there was tried and dropped: the
base residual's autocorrelation is that of the very effect a candidate explains, so its own
cells lost their weight and a brake lag was no longer found, docs/results/diagnosis-proofs.md.)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from scooter_drake.diagnosis.phases import phase_labels
from scooter_drake.schema import (
    LOCK_MIN_SPEED_MPS,
    LOCK_OMEGA_RADPS,
    SPEED_SIGNALS,
    TIME,
    WHEEL_SIGNALS,
)

#: Phases of the residual window (labels of :func:`phase_labels`); the rest is "pre-onset".
WINDOW_PHASES = ("braking onset", "braking", "lock", "stop")
MIN_CELL_SAMPLES = 20  # a smaller phase of a run pools with its "braking" cell
#: Signals of a sensor with a bias (the AHRS accelerometer: 0.02 m/s^2 is typical of its data
#: sheet, the size of a 0.2 % grade at standstill); its offset per run is a nuisance.
#: The gyroscopes' biases are not: the library's gyro_bias effect is their model.
OFFSET_SIGNALS = ("ax_deck_mps2",)
#: Signals compared by their slopes before the onset in whole-record fits (module docstring).
SLOPE_SIGNALS = WHEEL_SIGNALS
#: Block of a slope [s]: 40 samples at 5 ms, a slope noise of sigma / 73 per sample step (a
#: wheel-speed noise of 0.02 rad/s reads 0.055 rad/s^2), short against a 1-2 s launch.
SLOPE_BLOCK_S = 0.2


@dataclasses.dataclass
class ResidualScore:
    """Weighted residual statistics of one model on a set of runs."""

    rss_w: float  # sum of squared noise-normalised residuals
    n: int  # number of residual samples
    rho: float  # lag-1 autocorrelation of the normalised residual
    per_signal: pd.DataFrame  # run_id, signal, rms, rms_over_noise
    j: float = math.nan  # -2 ln L with the discrepancy per cell profiled out (module docstring)

    @property
    def n_eff(self) -> float:
        """Effective samples from the pooled lag-1 autocorrelation (Bartlett)."""
        rho = min(max(self.rho, 0.0), 0.999)
        return max(self.n * (1.0 - rho) / (1.0 + rho), 1.0)

    @property
    def objective(self) -> float:
        """J / N: 0 when every cell is at its sensor noise (RSS_w / N without cells)."""
        return self.j / self.n if math.isfinite(self.j) else self.rss_w / self.n

    def bic(self, k: int, n_eff: float | None = None) -> float:
        """``(N_eff / N) J + k ln N_eff``; without cells ``N_eff ln(RSS_w / N) + k ln N_eff``."""
        n_eff = self.n_eff if n_eff is None else n_eff
        if math.isfinite(self.j):
            return n_eff * self.j / self.n + k * math.log(n_eff)
        return n_eff * math.log(self.rss_w / self.n) + k * math.log(n_eff)


def cell_labels(frame: pd.DataFrame, t_b_sim: float, record: bool = False) -> tuple:
    """(time from the onset [s], cell label, speed [m/s]) of every sample of a base-model
    ``frame``; the labels are the phases after the onset and "pre-onset" before it, or, for a
    whole ``record``, every phase of :func:`phase_labels`."""
    labels = phase_labels(frame, t_b_sim).astype(str).to_numpy()
    if not record:
        labels = np.where(np.isin(labels, WINDOW_PHASES), labels, "pre-onset")
    speed = frame[SPEED_SIGNALS[0]].to_numpy()
    return frame[TIME].to_numpy() - t_b_sim, labels.astype(object), speed


def _window_cells(cells, t: np.ndarray, measured: pd.DataFrame) -> np.ndarray | None:
    """Cell label of each window sample at times ``t`` from the onset (None: one cell).

    A sample where a *measured* wheel is locked (the base model's speed above the lock
    threshold) is a "lock" sample too: a wheel that locks in the data but not in the model is
    where a tyre or brake law unlike the model's shows, and it is its own cell.
    """
    if cells is None:
        return None
    t_cells, labels, speed = cells
    index = np.clip(np.searchsorted(t_cells, t), 0, len(labels) - 1)
    out = labels[index]
    moving = (speed[index] > LOCK_MIN_SPEED_MPS) & (t > 0.0)
    for wheel in WHEEL_SIGNALS:
        if wheel in measured:
            locked = np.abs(measured[wheel].to_numpy()) < LOCK_OMEGA_RADPS
            out = np.where(locked & moving, "lock", out)
    for label in set(out):
        if label != "braking" and np.count_nonzero(out == label) < MIN_CELL_SAMPLES:
            out = np.where(out == label, "braking", out)
    return out


def _residuals(frame, run, t_b_sim, signals, pre_s, post_s):
    """(window times from the onset, {signal: measured - simulated}, window mask)."""
    t = run.data[TIME].to_numpy() - run.t_brake_s
    t_sim = frame[TIME].to_numpy() - (run.t_brake_s if t_b_sim is None else t_b_sim)
    # the window, within the simulated span (a record's cut standstill is not compared)
    window = (t >= max(-pre_s, t_sim[0])) & (t <= min(post_s, t_sim[-1]))
    out = {}
    for signal in signals:
        if signal not in run.data or signal not in frame:
            continue
        sim = np.interp(t[window], t_sim, frame[signal].to_numpy())
        out[signal] = run.data[signal].to_numpy()[window] - sim
    return t[window], out, window


def _without_offset(r: np.ndarray, labels: np.ndarray | None) -> np.ndarray:
    """``r`` less its mean over the run's steady reference samples (standstill in a record,
    the cruise before the onset in a window): the sensor's bias, profiled out per run."""
    if labels is None:
        return r
    steady = (labels == "standstill") if np.any(labels == "standstill") else (labels == "pre-onset")
    if np.count_nonzero(steady) < MIN_CELL_SAMPLES:
        return r
    return r - float(np.mean(r[steady]))


def block_slopes(z: np.ndarray, labels: np.ndarray, t: np.ndarray) -> tuple:
    """(slopes, labels) of ``z`` (noise units) over blocks of :data:`SLOPE_BLOCK_S` within each
    run of equal labels, each slope in units of its own noise sd; "standstill" samples are
    kept as they are, and a segment's last partial block is dropped."""
    if len(t) < 2:
        return z, labels
    n = max(int(round(SLOPE_BLOCK_S / float(np.median(np.diff(t))))), 3)
    i = np.arange(n) - (n - 1) / 2.0
    norm = math.sqrt(float(i @ i))
    values, names = [], []
    edges = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    for start, stop in zip(np.r_[0, edges], np.r_[edges, len(z)], strict=True):
        label, segment = labels[start], z[start:stop]
        if label == "standstill":
            values.append(segment)
            names.append(np.full(len(segment), label, dtype=object))
            continue
        k = len(segment) // n
        if k:
            values.append(segment[: k * n].reshape(k, n) @ i / norm)
            names.append(np.full(k, label, dtype=object))
    if not values:
        return z[:0], labels[:0]
    return np.concatenate(values), np.concatenate(names)


def t_cell_j(z: np.ndarray, nu: float) -> float:
    """-2 ln L (up to a constant) of one cell whose discrepancy has Student-t tails.

    z = s t_nu, the scale s >= 1 (the sensor noise) profiled by the EM fixed point of Lange,
    Little & Taylor (J Am Stat Assoc 84 (1989) 881-896): weights w = (nu + 1) / (nu + z^2 / s^2),
    s^2 = mean(w z^2) (``scipy.stats.t.fit`` fits the scale too, but cannot hold it at or
    above the noise). J = sum (nu + 1) ln(1 + z^2 / (nu s^2)) + n ln s^2. One sample's share is
    bounded by (nu + 1) ln(1 + z^2 / nu), where the Gaussian cell's n ln(mean z^2) lets one
    sample of z = -42 in a lock cell of 363 samples at the noise add 617 to J (the model's rear
    wheel still turning at 1.3 rad/s 10 ms after it locked in the data), so that a fit's
    objective is rough and BOBYQA stops in a pocket of it (``docs/results/diagnosis-proofs.md``,
    session 13). An option (``EffectModel.tails_nu``), not the default: in that study
    (``experiments/likelihood_tails.py``) it smoothed the lumbar fit but moved its split no
    closer (57 + 74 ms for 40 + 80), and on the controlled rig with nu = 4 it gave 48.6 +
    61.1 ms, discounting the sharp samples that carry the timing when the model is right.
    """
    z2 = np.asarray(z, dtype=float) ** 2
    s2 = max(float(np.mean(z2)), 1.0)
    for _ in range(200):
        new = max(float(np.mean((nu + 1.0) / (nu + z2 / s2) * z2)), 1.0)
        if abs(new - s2) <= 1e-12 * s2:
            break
        s2 = new
    return float(np.sum((nu + 1.0) * np.log1p(z2 / (nu * s2)))) + len(z2) * math.log(s2)


def _cell_j(z: np.ndarray, labels: np.ndarray | None, nu: float | None = None) -> float:
    """J of one run's signal: its cells' n ln(max(mean z^2, 1)) summed (Gaussian discrepancy),
    or their :func:`t_cell_j` with ``nu`` degrees of freedom."""

    def one(cell):
        if nu is not None:
            return t_cell_j(cell, nu)
        return len(cell) * math.log(max(float(np.mean(cell**2)), 1.0))

    if labels is None:
        return one(z)
    # summed in a fixed order: a set's order changes with the hash seed, and so did the bits
    return sum(one(z[labels == label]) for label in sorted(set(labels)))


def score(
    frames: dict, runs, noise, t_b_sim, signals, pre_s, post_s, cells=None, slopes=False,
    tails_nu: float | None = None,
):  # fmt: skip
    """:class:`ResidualScore` of simulated ``frames`` (by run id) against ``runs``; ``cells``:
    run id -> :func:`cell_labels` of the base model (None: one cell per run and signal).
    ``t_b_sim``: the simulations' onset time [s], or None when each run's simulation has its
    onset at the run's own (a whole-record simulation). ``slopes``: the
    :data:`SLOPE_SIGNALS` by their block slopes (needs ``cells``; module docstring).
    ``tails_nu``: the cells' discrepancy Student-t with these degrees of freedom
    (:func:`t_cell_j`), else Gaussian."""
    rss, n, lagged, squares, j = 0.0, 0, 0.0, 0.0, 0.0
    rows = []
    for run in runs:
        t, residuals, window = _residuals(frames[run.run_id], run, t_b_sim, signals, pre_s,
                                          post_s)  # fmt: skip
        labels = _window_cells((cells or {}).get(run.run_id), t, run.data[window])
        for signal, r in residuals.items():
            if signal in OFFSET_SIGNALS:
                r = _without_offset(r, labels)
            z = r / noise.sd[(run.run_id, signal)]
            z_labels = labels
            if slopes and labels is not None and signal in SLOPE_SIGNALS:
                z, z_labels = block_slopes(z, labels, t)
            rss += float(z @ z)
            n += len(z)
            lagged += float(z[1:] @ z[:-1])
            squares += float(z[:-1] @ z[:-1])
            j += _cell_j(z, z_labels, tails_nu)
            rows.append(
                {
                    "run_id": run.run_id,
                    "signal": signal,
                    "rms": float(np.sqrt(np.mean(r**2))),
                    "rms_over_noise": float(np.sqrt(np.mean(z**2))),
                }
            )
    rho = lagged / squares if squares > 0 else 0.0
    return ResidualScore(rss, n, rho, pd.DataFrame(rows), j)
