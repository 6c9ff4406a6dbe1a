"""Wall time of ``scooter-drake diagnose`` on the default rig data set (target <= 15 min), and
the same diagnosis on the old path, in one run (issue 17: target >= 2x).

Writes the default virtual campaign (``scooter-drake rig``: anatomical truth, 3 levels x 3
repetitions, default sensors with their biases and the default run-to-run variation) unless the
folder already holds it, then runs ``scooter-drake diagnose`` on it with its defaults (every
candidate of the library, two forward-selection steps, 2 workers) as a user would, and prints
the wall times, the ratio to the 15 min target and what the diagnosis reported.

``--old-path`` runs the same diagnosis first on this code's old path (``numerics``: the rider's
static term S in Python at every plant step, the Python tyre step with spatial forces, no work
shared between runs), ``--old-code DIR`` on an older checkout of the code with that switch (e.g.
``git worktree add DIR f236ef2``, the code before session 17's shared simulations); each path
then gets the default model as a ``--model`` file (the anatomical rider the data's body signals
choose, with the path's numerics), each runs in its own process, and the script prints old / new
and whether the paths' ``verdict.json`` are equal.

Usage::

    python benchmarks/bench_diagnose.py [--data DIR] [--out DIR] [--workers 2]
        [--old-path] [--old-code DIR]
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from old_path import OLD_NUMERICS, model_file  # benchmarks/old_path.py

TARGET_S = 15 * 60.0
TARGET_RATIO = 2.0
HERE = Path(__file__).resolve().parents[1]  # this checkout


def diagnose(code: Path, data: Path, out: Path, workers: int, model: Path | None) -> float:
    """Wall time [s] of ``diagnose`` run with ``code`` first on the path (its workers too)."""
    env = {**os.environ, "PYTHONPATH": str(code)}
    command = [sys.executable, "-m", "scooter_drake.cli", "diagnose", str(data), "--out",
               str(out), "--workers", str(workers), "--overwrite"]  # fmt: skip
    start = time.perf_counter()
    subprocess.run(command + (["--model", str(model)] if model else []), check=True, env=env)
    return time.perf_counter() - start


def verdict_line(out: Path) -> str:
    report = (out / "report.md").read_text()
    chosen = [line for line in report.splitlines() if line.startswith("**")]
    return chosen[-1] if chosen else "(no verdict line)"


def sibling(out: Path, suffix: str) -> Path:
    return out.with_name(f"{out.name}_{suffix}")


def paths(args) -> dict:
    """name -> (code, output folder, model file or None)."""
    if not (args.old_path or args.old_code):
        return {"new": (HERE, args.out, None)}
    found, old_model = {}, model_file(args.out.parent / "model_old.yaml", OLD_NUMERICS)
    if args.old_code:
        found["old code"] = (args.old_code.resolve(), sibling(args.out, "old_code"), old_model)
    if args.old_path:
        found["old path"] = (HERE, sibling(args.out, "old_path"), old_model)
    found["new"] = (HERE, args.out, model_file(args.out.parent / "model_new.yaml", {}))
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=Path("bench_diagnose/data"))
    parser.add_argument("--out", type=Path, default=Path("bench_diagnose/report"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--old-path", action="store_true", help="also this code's old path")
    parser.add_argument("--old-code", type=Path, default=None, help="also an older checkout")
    args = parser.parse_args()
    cli = [sys.executable, "-m", "scooter_drake.cli"]
    if not (args.data / "heavy_1.yaml").exists():
        start = time.perf_counter()
        subprocess.run(
            [*cli, "rig", "--out", str(args.data), "--workers", str(args.workers)], check=True
        )
        print(f"rig (default campaign, 9 runs): {time.perf_counter() - start:.0f} s")
    walls, outs = {}, {}
    for name, (code, out, model) in paths(args).items():
        walls[name], outs[name] = diagnose(code, args.data, out, args.workers, model), out
        print(f"diagnose, {name} (all candidates, default settings): {walls[name]:.0f} s = "
              f"{walls[name] / 60:.1f} min; report: {verdict_line(out)}", flush=True)  # fmt: skip
    print(f"ratio of the new path to the 15 min target: {walls['new'] / TARGET_S:.2f}")
    new = json.loads((outs["new"] / "verdict.json").read_text())
    for name in [n for n in walls if n != "new"]:
        old = json.loads((outs[name] / "verdict.json").read_text())
        differ = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        same = "equal" if not differ else "differs in " + ", ".join(differ)
        ratio = walls[name] / walls["new"]
        print(f"{name} / new: {ratio:.2f} (target >= {TARGET_RATIO:g}); verdict.json {same}")


if __name__ == "__main__":
    main()
