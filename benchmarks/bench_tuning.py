"""Speed of the tuning: one evaluation, evaluations per second with 1 and 2 workers.

The objective is the real one (anatomical rider, 12 gains, the paper's cost on heavy runs of a
virtual data set made here, restart from the saved cruise state). Prints one evaluation's wall
time against the 0.1 s target, evaluations per second with 1 and 2 worker processes and the
parallel efficiency against the 80 % target. The wall time of a full GA + PS tuning is printed
by experiments/tuning_recovery.py (target 5 min).

    python benchmarks/bench_tuning.py [--evaluations 16]
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from scooter_drake.executors import make_executor
from scooter_drake.runs.rig import RigConfig, run_rig
from scooter_drake.tuning.objective import BrakingObjective
from scooter_drake.tuning.workflow import load_model, load_parameters, prepared_runs

TARGET_EVALUATION_S = 0.1
TARGET_EFFICIENCY = 0.8


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--evaluations", type=int, default=16)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        data = Path(folder) / "data"
        run_rig(RigConfig(levels=("heavy",), repetitions=2), data, workers=2, progress=False)
        runs = tuple(prepared_runs(data))
    parameters = load_parameters(None)
    objective = BrakingObjective(load_model(None), parameters, runs).precompute()
    rng = np.random.default_rng(0)
    xs = [
        parameters.from_unit(rng.uniform(0.02, 0.5, len(parameters)))
        for _ in range(args.evaluations)
    ]
    objective(xs[0])  # warm up
    start = time.perf_counter()
    for x in xs[:4]:
        objective(x)
    one = (time.perf_counter() - start) / 4
    print(
        f"one evaluation: {one:.3f} s (target {TARGET_EVALUATION_S} s, "
        f"ratio {one / TARGET_EVALUATION_S:.1f})"
    )
    rates = {}
    for workers in (1, 2):
        with make_executor(workers=workers) as executor:
            executor.map(objective, xs[:workers])  # start the workers, load the model
            start = time.perf_counter()
            executor.map(objective, xs)
            rates[workers] = len(xs) / (time.perf_counter() - start)
        print(f"{workers} worker(s): {rates[workers]:.2f} evaluations/s")
    efficiency = rates[2] / (2 * rates[1])
    print(
        f"parallel efficiency with 2 workers: {100 * efficiency:.0f} % "
        f"(target {100 * TARGET_EFFICIENCY:.0f} %)"
    )


if __name__ == "__main__":
    main()
