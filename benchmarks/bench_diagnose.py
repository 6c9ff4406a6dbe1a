"""Wall time of ``scooter-drake diagnose`` on the default rig data set (target <= 15 min).

Writes the default virtual campaign (``scooter-drake rig``: anatomical truth, 3 levels x 3
repetitions, default sensors with their biases and the default run-to-run variation) unless the
folder already holds it, then runs ``scooter-drake diagnose`` on it with its defaults (every
candidate of the library, two forward-selection steps, 2 workers) as a user would, and prints
the wall times, the ratio to the 15 min target and what the diagnosis reported.

Usage::

    python benchmarks/bench_diagnose.py [--data DIR] [--out DIR] [--workers 2]
"""

import argparse
import subprocess
import sys
import time
from pathlib import Path

TARGET_S = 15 * 60.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=Path("bench_diagnose/data"))
    parser.add_argument("--out", type=Path, default=Path("bench_diagnose/report"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    cli = [sys.executable, "-m", "scooter_drake.cli"]
    rig_s = 0.0
    if not (args.data / "heavy_1.yaml").exists():
        start = time.perf_counter()
        subprocess.run(
            [*cli, "rig", "--out", str(args.data), "--workers", str(args.workers)], check=True
        )
        rig_s = time.perf_counter() - start
    start = time.perf_counter()
    subprocess.run(
        [*cli, "diagnose", str(args.data), "--out", str(args.out), "--workers",
         str(args.workers), "--overwrite"],
        check=True,
    )  # fmt: skip
    wall = time.perf_counter() - start
    if rig_s:
        print(f"rig (default campaign, 9 runs): {rig_s:.0f} s")
    print(f"diagnose (all candidates, default settings): {wall:.0f} s = {wall / 60:.1f} min")
    print(f"ratio to the 15 min target: {wall / TARGET_S:.2f}")
    report = (args.out / "report.md").read_text()
    chosen = [line for line in report.splitlines() if line.startswith("**")]
    print("report:", chosen[-1] if chosen else "(no verdict line)")


if __name__ == "__main__":
    main()
