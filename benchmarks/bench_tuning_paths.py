"""A full GA + PS tuning on the default rig data, old path against new, in one run (issue 17).

The old path, the tuning as it was before issue 17: the rider's static term S in Python at every
plant step (``numerics.static_term_period_s = 0``), the Python tyre step applying spatial forces
(``tyre_implementation = "python_spatial"``), a new diagram at every evaluation
(``reuse_between_runs = False``) and the pattern search computing one point at a time (solver option
``ps_speculative = False``). The new one, the defaults: S held every 0.1 s with its slope in C++,
the compiled tyre step through one generalized-force output, one diagram per braking case given
each evaluation's gains, and both directions along a coordinate of the pattern search computed
at once on the two workers. Each path tunes the default parameter set (12 gains) of the default
model (anatomical rider) to the heavy runs of the default virtual campaign (``scooter-drake
rig``, written here unless ``--data`` holds it), with the default solver settings, seed and
worker count, as ``scooter-drake tune`` does. Prints each path's wall time, evaluations (GA,
pattern search, computed ahead and never asked for), the mean wall time of one evaluation in a
worker, the best cost, and the ratio old / new (target >= 2).

    python benchmarks/bench_tuning_paths.py [--data DIR] [--workers 2]
"""

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

from scooter_drake.config import dump_config
from scooter_drake.runs.rig import RigConfig, run_rig
from scooter_drake.tuning.workflow import load_model, tune

TARGET_RATIO = 2.0
PATHS = {  # name -> (numerics, solver options)
    "old (S every step, Python tyre, a build per evaluation, PS one point at a time)": (
        {
            "static_term_period_s": 0.0,
            "tyre_implementation": "python_spatial",
            "reuse_between_runs": False,
        },
        {"ps_speculative": False},
    ),
    "new (defaults)": ({}, {}),
}


def model_file(folder: Path, name: str, numerics: dict) -> Path:
    config = load_model(None)
    config.numerics = dataclasses.replace(config.numerics, **numerics)
    path = folder / f"model_{name.split()[0]}.yaml"
    path.write_text(dump_config(config))
    return path


def report(name: str, wall: float, result) -> None:
    details = result.details
    computed = result.history.loc[~result.history["cached"], "wall_time_s"]
    print(
        f"{name}: {wall:.1f} s, {result.n_evaluations} evaluations (GA "
        f"{details.get('ga_evaluations')}, PS {details.get('ps_evaluations')}, computed ahead "
        f"and not asked for {details.get('ps_speculative_evaluations', 0)}), "
        f"{computed.mean():.3f} s per evaluation in a worker, best cost {result.cost:.5f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=None, help="rig campaign (default: new)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        data = args.data or folder / "data"
        if not (data / "heavy_1.yaml").exists():
            start = time.perf_counter()
            run_rig(RigConfig(), data, workers=args.workers, progress=False)
            print(f"rig (default campaign): {time.perf_counter() - start:.0f} s")
        walls = {}
        for name, (numerics, options) in PATHS.items():
            model = model_file(folder, name, numerics)
            start = time.perf_counter()
            outcome = tune(
                data, folder / f"tuned_{name.split()[0]}.yaml", model=model,
                workers=args.workers, progress=False, report=False, options=options,
            )  # fmt: skip
            walls[name] = time.perf_counter() - start
            report(name, walls[name], outcome.result)
    old, new = walls.values()
    print(f"old / new: {old / new:.2f} (target >= {TARGET_RATIO:g})")


if __name__ == "__main__":
    main()
