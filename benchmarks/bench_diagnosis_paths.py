"""One evaluation of each kind the diagnosis makes, old path against new, in one run (issue 17).

The default diagnosis (``scooter-drake diagnose``, anatomical model on the default rig data)
spends its time in two kinds of candidate evaluation
(``scooter_drake/diagnosis/effect_model.py``), each on the fitting runs (the first repetition of
every level):

* **record**: an effect that acts before the onset (drag here, 0.6 m^2): every run's record
  from its (shortened) standstill to just after the onset, twice, the second time with the
  motor cut-off rematched to the run's cruise speed (``diagnosis.verdict.simulate_records``);
* **window**: an effect that acts after the onset (a brake lag here, 40 + 80 ms): every run
  restarted from its cruise state 0.55 s before the onset and simulated to 2.05 s after it.

Old path: the rider's static term S in Python at every plant step, the Python tyre step with
spatial forces, both record runs from rest (``numerics.static_term_period_s = 0``,
``tyre_implementation = "python_spatial"``, ``reuse_between_runs = False``). New: the
defaults (S held every 0.1 s with its slope, the compiled tyre step, the rematched run restarted
from the first one's checkpoint). Prints each evaluation's wall time (best of ``--repeats``, the
paths interleaved), the ratio old / new, and the largest difference between the paths' record
frames relative to each column's largest value (the held S changes the solve at about 1e-4).
The cruise states of the window evaluations are computed first and not timed (the diagnosis
computes them once).

    taskset -c 0 python benchmarks/bench_diagnosis_paths.py [--data DIR] [--repeats 2]
"""

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
from old_path import OLD_NUMERICS  # benchmarks/old_path.py

from scooter_drake.diagnosis.verdict import simulate_records
from scooter_drake.evaluation.evaluator import Case, ModelEvaluator
from scooter_drake.runs.rig import RigConfig, run_rig
from scooter_drake.tuning.workflow import DEFAULT_SIGNALS, load_model, prepared_runs

PATHS = {"old": OLD_NUMERICS, "new": {}}
RECORD_EFFECT = {"aero_drag": {"cda_m2": 0.6}}
WINDOW_EFFECT = {"brake_actuation": {"dead_time_s": 0.04, "time_constant_s": 0.08}}


def model(numerics: dict, effects: dict):
    config = load_model(None)
    config.numerics = dataclasses.replace(config.numerics, **numerics)
    config.effects = effects
    return config


def timed(fn) -> tuple[float, object]:
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def largest_difference(old: dict, new: dict) -> tuple[float, str]:
    worst, where = 0.0, ""
    for run_id, frame in old.items():
        for column in frame.columns:
            scale = max(float(np.max(np.abs(frame[column]))), 0.1)
            n = min(len(frame), len(new[run_id]))
            diff = np.max(np.abs(new[run_id][column].to_numpy()[:n] - frame[column].to_numpy()[:n]))
            if diff / scale > worst:
                worst, where = diff / scale, f"{column} of {run_id}"
    return worst, where


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=None, help="rig campaign (default: new)")
    parser.add_argument("--repeats", type=int, default=2, help="best of this many")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or Path(tmp) / "data"
        if not (data / "heavy_1.yaml").exists():
            run_rig(RigConfig(), data, workers=2, progress=False)
        runs = [r for r in prepared_runs(data, DEFAULT_SIGNALS) if r.run_id.endswith("_1")]
    factors = {run.run_id: 1.0 for run in runs}
    windows = {}
    for name, numerics in PATHS.items():
        cases = [Case(run.run_id, run.braking_level) for run in runs]
        evaluator = ModelEvaluator(
            model(numerics, WINDOW_EFFECT), None, cases, window_s=2.05, lead_s=0.55
        )
        windows[name] = evaluator.prepare()
    best = {(kind, name): np.inf for kind in ("record", "window") for name in PATHS}
    frames = {}
    for _ in range(args.repeats):
        for name, numerics in PATHS.items():
            config = model(numerics, RECORD_EFFECT)
            wall, frames[name] = timed(lambda c=config: simulate_records(c, runs, factors))
            best["record", name] = min(best["record", name], wall)
            wall, _ = timed(lambda e=windows[name]: e.simulate(None))
            best["window", name] = min(best["window", name], wall)
    print(f"fitting runs: {[run.run_id for run in runs]}; best of {args.repeats}")
    for kind in ("record", "window"):
        old, new = best[kind, "old"], best[kind, "new"]
        print(f"{kind} evaluation: old {old:.2f} s, new {new:.2f} s, old / new {old / new:.2f}")
    worst, where = largest_difference(frames["old"], frames["new"])
    print(f"record frames, largest difference new - old: {worst:.2e} of the column ({where})")


if __name__ == "__main__":
    main()
