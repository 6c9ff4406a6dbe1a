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

The switch keeps what issue 17 made shared with the old path: the build caches (the rider's
SDF and YAML read once per file version, a model file parsed from its text) are not behind it.
``--old-code DIR`` adds the code before issue 17 itself (a checkout, e.g. ``git worktree add
DIR 67212e7``, the parent of the issue's first commit), run with its own defaults, and gives
the ratio against it too. Every path runs in its own process (its imports and worker pool
started anew), one after the other.

    python benchmarks/bench_tuning_paths.py [--data DIR] [--workers 2] [--old-code DIR]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from old_path import OLD_NUMERICS, model_file  # benchmarks/old_path.py

TARGET_RATIO = 2.0
HERE = Path(__file__).resolve().parents[1]  # this checkout
PATHS = {  # name -> (numerics, solver options)
    "old (S every step, Python tyre, a build per evaluation, PS one point at a time)": (
        OLD_NUMERICS,
        {"ps_speculative": False},
    ),
    "new (defaults)": ({}, {}),
}
BEFORE = "before issue 17 (the code of --old-code, its defaults)"


def tune_here(data: str, out: str, model: str, options: str, workers: int) -> None:
    """One tuning in this process with the code on its path; prints its figures as JSON."""
    from scooter_drake.tuning.workflow import tune

    start = time.perf_counter()
    result = tune(
        data, out, model=model or None, workers=workers, progress=False, report=False,
        options=json.loads(options) or None,
    ).result  # fmt: skip
    wall = time.perf_counter() - start
    computed = result.history.loc[~result.history["cached"], "wall_time_s"]
    details = {k: result.details.get(k) for k in ("ga_evaluations", "ps_evaluations")}
    details["ahead"] = result.details.get("ps_speculative_evaluations", 0)
    figures = {"wall": wall, "n": result.n_evaluations, "cost": result.cost,
               "per_evaluation": float(computed.mean()), **details}  # fmt: skip
    print("FIGURES " + json.dumps(figures), flush=True)


def run_path(code: Path, data: Path, out: Path, model: Path | None, options: dict, workers):
    """:func:`tune_here` in a new process with ``code`` first on the path (its workers too)."""
    env = {**os.environ, "PYTHONPATH": str(code)}
    command = [sys.executable, __file__, "--one", str(data), str(out), str(model or ""),
               json.dumps(options), "--workers", str(workers)]  # fmt: skip
    done = subprocess.run(command, env=env, check=True, capture_output=True, text=True)
    line = [x for x in done.stdout.splitlines() if x.startswith("FIGURES ")][-1]
    return json.loads(line.removeprefix("FIGURES "))


def report(name: str, f: dict) -> None:
    print(
        f"{name}: {f['wall']:.1f} s, {f['n']} evaluations (GA {f['ga_evaluations']}, PS "
        f"{f['ps_evaluations']}, computed ahead and not asked for {f['ahead']}), "
        f"{f['per_evaluation']:.3f} s per evaluation in a worker, best cost {f['cost']:.5f}",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=None, help="rig campaign (default: new)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--old-code", type=Path, default=None, help="checkout before issue 17")
    parser.add_argument("--one", nargs=4, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        return tune_here(*args.one, args.workers)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        data = args.data or folder / "data"
        if not (data / "heavy_1.yaml").exists():
            from scooter_drake.runs.rig import RigConfig, run_rig

            start = time.perf_counter()
            run_rig(RigConfig(), data, workers=args.workers, progress=False)
            print(f"rig (default campaign): {time.perf_counter() - start:.0f} s")
        paths = {name: (HERE, model_file(folder / f"model_{i}.yaml", numerics), options)
                 for i, (name, (numerics, options)) in enumerate(PATHS.items())}  # fmt: skip
        if args.old_code:
            paths = {BEFORE: (args.old_code.resolve(), None, {}), **paths}
        walls = {}
        for name, (code, model, options) in paths.items():
            out = folder / f"tuned_{len(walls)}.yaml"
            figures = run_path(code, data, out, model, options, args.workers)
            walls[name] = figures["wall"]
            report(name, figures)
    new = walls.pop("new (defaults)")
    for name, wall in walls.items():
        print(f"{name.split(' (')[0]} / new: {wall / new:.2f} (target >= {TARGET_RATIO:g})")


if __name__ == "__main__":
    main()
