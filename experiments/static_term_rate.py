"""Does holding the rider's static term S change the paper's results? (issue 17, item 2)

``numerics.static_term_period_s`` = P > 0 evaluates S (Python inverse dynamics,
scooter_drake/systems/joint_control.py) only every P seconds (scooter_drake/rider.py): a Drake
ZeroOrderHold holds S(q_s) - K q_s from the last sample q_s and a C++ MatrixGain adds K q at
every step, K = dS/dq at the reference posture, so that T = S(q_s) + K (q - q_s) between samples
("held + slope"); ``--plain-hold`` also runs the hold alone ("held", T = S(q_s),
``rider.STATIC_TERM_CORRECTION = False``). For each P this runs the anatomical model's braking
at the three levels, restarted from its own cruise state (so the cruise, too, ran with the held
S), as the validation does (:func:`scooter_drake.evaluation.validation.simulate_levels`), and
compares with P = 0 (S at every step):

* the peaks (max and min over the first second of braking, the window of the paper's reported
  peaks) of the paper's signals: deck a_x, trunk w_y, thigh w_z, shank w_z; relative change
  |p - p_ref| / |p_ref| (and, after the slash, relative to the signal's largest |value| m, the
  normaliser of Eq. 5);
* the Eq. 4-9 totals of the validation (``validation.compare``) on a measured data set, per
  level (mean over its repetitions);
* the Eq. 5 score against the paper's 18 measured peaks (data/paper_peaks.yaml).

Criterion (issue 17): every peak within 1 %, every Eq. 4-9 total within 0.01. Prints a table row
per variant and P and the largest P that passes with the builder's variant (held + slope).

    python experiments/static_term_rate.py [--dataset rig_data] [--periods 0.01 0.02]
                                           [--plain-hold] [--model model.yaml]

Without ``--dataset`` the default virtual-rig campaign (``scooter-drake rig``) is written to a
temporary folder first (about 3 min). ``--model``: a model YAML (e.g. with the lumbar joint and
the lever rate of docs/results/paper-peaks.md) instead of the default anatomical model.
"""

import argparse
import pathlib
import tempfile
import time

import numpy as np
import pandas as pd

from scooter_drake import rider
from scooter_drake.config import SimulationConfig
from scooter_drake.effects import load_checked_config
from scooter_drake.evaluation.cost import DEFAULT_SIGNALS
from scooter_drake.evaluation.targets import features_from_simulation, load_targets, score_targets
from scooter_drake.evaluation.validation import compare, simulate_levels
from scooter_drake.schema import level_name
from scooter_drake.tuning.workflow import prepared_runs

PEAK_TOLERANCE = 0.01  # relative
TOTAL_TOLERANCE = 0.01  # absolute, Eq. 4-9 total
PEAK_WINDOW_S = 1.0  # first second of braking
DEFAULT_PERIODS = (0.002, 0.004, 0.01, 0.02, 0.04, 0.1)


BASE = {"model": None}  # --model: YAML of the model to study (None: the default anatomical)


def anatomical(period: float) -> SimulationConfig:
    if BASE["model"] is None:
        config = SimulationConfig()
        config.model.rider = "anatomical"
    else:
        config = load_checked_config(BASE["model"])
    config.numerics.static_term_period_s = period
    return config


def peaks(frames: dict, t_b: float) -> dict:
    """{(level, signal, 'max'|'min'): (value, m)} over the first second of braking."""
    out = {}
    for level, frame in frames.items():
        window = frame[(frame["time_s"] >= t_b - 1e-9) & (frame["time_s"] <= t_b + PEAK_WINDOW_S)]
        for signal in DEFAULT_SIGNALS:
            values = window[signal].to_numpy()
            m = float(np.max(np.abs(values)))
            out[(level_name(level), signal, "max")] = (float(values.max()), m)
            out[(level_name(level), signal, "min")] = (float(values.min()), m)
    return out


def paper_score(frames: dict, t_b: float) -> float:
    features = [
        features_from_simulation(frame, t_b, PEAK_WINDOW_S, level=level_name(level))
        for level, frame in frames.items()
    ]
    return float(score_targets(pd.concat(features), load_targets("measured")).total)


def evaluate(period: float, runs, correction: bool = True) -> dict:
    """Simulated levels, peaks, validation totals and paper score of one period."""
    rider.STATIC_TERM_CORRECTION = correction
    config = anatomical(period)
    start = time.perf_counter()
    frames = simulate_levels(config, [r.braking_level for r in runs])
    wall = time.perf_counter() - start
    tables = compare(config, runs, simulated=frames)
    totals = dict(zip(tables["totals"]["level"], tables["totals"]["total_eps"], strict=True))
    t_b = config.maneuver.t_brake_s
    return {
        "wall_s": wall,
        "peaks": peaks(frames, t_b),
        "totals": totals,
        "paper": paper_score(frames, t_b),
    }


def differences(result: dict, reference: dict) -> dict:
    """Worst relative peak change (and where), worst |change| of a total, of the paper score."""
    worst = (0.0, 0.0, None)
    for key, (value, _m) in result["peaks"].items():
        ref, ref_m = reference["peaks"][key]
        rel = abs(value - ref) / max(abs(ref), 1e-12)
        if rel >= worst[0]:
            worst = (rel, abs(value - ref) / max(ref_m, 1e-12), key)
    total = max(abs(result["totals"][k] - reference["totals"][k]) for k in reference["totals"])
    return {
        "peak_rel": worst[0],
        "peak_rel_m": worst[1],
        "peak_where": worst[2],
        "total_abs": total,
        "paper_abs": abs(result["paper"] - reference["paper"]),
    }


def default_dataset() -> pathlib.Path:
    from scooter_drake.runs.rig import RigConfig, run_rig

    folder = pathlib.Path(tempfile.mkdtemp(prefix="static_term_rate_")) / "rig"
    print(f"writing the default virtual-rig campaign to {folder} ...", flush=True)
    run_rig(RigConfig(), folder, workers=1, progress=False)
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", type=pathlib.Path, default=None)
    parser.add_argument("--periods", type=float, nargs="+", default=list(DEFAULT_PERIODS))
    parser.add_argument(
        "--plain-hold", action="store_true", help="also the hold without the slope correction"
    )
    parser.add_argument("--model", type=pathlib.Path, default=None, help="model YAML")
    args = parser.parse_args()
    BASE["model"] = args.model
    runs = prepared_runs(args.dataset or default_dataset())
    reference = evaluate(0.0, runs)
    print(
        f"P = 0 (every step): {reference['wall_s']:.1f} s wall for cruise + 3 levels; "
        "validation totals "
        + ", ".join(f"{k} {v:.4f}" for k, v in reference["totals"].items())
        + f"; paper-peaks score {reference['paper']:.4f}"
    )
    print(
        "| S between samples | P [ms] | wall [s] | worst peak change (rel. to peak / to m) | "
        "where | worst Eq. 4-9 total change | paper-peaks score change | passes |"
    )
    print("|---|---|---|---|---|---|---|---|")
    passing = 0.0
    variants = [("held + slope", True)] + ([("held", False)] if args.plain_hold else [])
    for label, correction in variants:
        for period in args.periods:
            result = evaluate(period, runs, correction)
            diff = differences(result, reference)
            ok = diff["peak_rel"] <= PEAK_TOLERANCE and diff["total_abs"] <= TOTAL_TOLERANCE
            if ok and correction:
                passing = max(passing, period)
            level, signal, stat = diff["peak_where"]
            print(
                f"| {label} | {period * 1e3:g} | {result['wall_s']:.1f} | "
                f"{diff['peak_rel'] * 100:.3f} % / {diff['peak_rel_m'] * 100:.3f} % | {level} "
                f"{signal} {stat} | {diff['total_abs']:.4f} | {diff['paper_abs']:.4f} | "
                f"{'yes' if ok else 'no'} |",
                flush=True,
            )
    print(f"largest period that passes (held + slope, the builder's): {passing * 1e3:g} ms")


if __name__ == "__main__":
    main()
