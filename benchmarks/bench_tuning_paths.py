"""A full GA + PS tuning on the default rig data, old path against new, in one run (issue 17).

The old path: the rider's static term S in Python at every plant step
(``numerics.static_term_period_s = 0``) and the Python tyre step applying spatial forces
(``tyre_implementation = "python_spatial"``). The new one, the default: S held every 0.1 s with
its slope in C++, and the compiled tyre step through one generalized-force output. Each path
tunes the default parameter set (12 gains) of the default model (anatomical rider) to the heavy
runs of the default virtual campaign (``scooter-drake rig``, written here unless ``--data``
holds it), with the default solver settings, seed and worker count, as ``scooter-drake tune``
does. Prints each path's wall time, evaluations, best cost, and the ratio old / new (target
>= 2).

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
PATHS = {
    "old (S every step, Python tyre)": {
        "static_term_period_s": 0.0,
        "tyre_implementation": "python_spatial",
    },
    "new (defaults)": {},
}


def model_file(folder: Path, name: str, numerics: dict) -> Path:
    config = load_model(None)
    config.numerics = dataclasses.replace(config.numerics, **numerics)
    path = folder / f"model_{name.split()[0]}.yaml"
    path.write_text(dump_config(config))
    return path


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
        for name, numerics in PATHS.items():
            model = model_file(folder, name, numerics)
            start = time.perf_counter()
            outcome = tune(
                data, folder / f"tuned_{name.split()[0]}.yaml", model=model,
                workers=args.workers, progress=False, report=False,
            )  # fmt: skip
            walls[name] = time.perf_counter() - start
            result = outcome.result
            print(
                f"{name}: {walls[name]:.1f} s, {result.n_evaluations} evaluations, "
                f"best cost {result.cost:.5f}"
            )
    old, new = walls.values()
    print(f"old / new: {old / new:.2f} (target >= {TARGET_RATIO:g})")


if __name__ == "__main__":
    main()
