"""Speed of the anatomical-rider model: full maneuver, restart from a saved cruise, time split.

Prints, at the given time step:
  * wall time and real-time factor of the full 35 s maneuver (diagram built beforehand) and the
    ratio to the 2 s target;
  * wall time of 1 s of braking restarted from a saved cruise state (diagram build included and
    separately), and the ratio to the 0.1 s target;
  * where a plant step's time goes: the Python callbacks (tyre system, rider joint controller),
    timed inside the run, and the rest (Drake's C++: SAP contact solve, multibody, sensors).

    python benchmarks/bench_rider.py [--time-step 0.005] [--static-term-period 0]

(``--static-term-period``: numerics.static_term_period_s, S held between samples; default
the config's 0.1 s, 0 computes S at every step. benchmarks/bench_anatomical_paths.py compares
the two.)
"""

import argparse
import collections
import dataclasses
import time

from callback_timing import instrumented

from scooter_drake.config import SimulationConfig
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.simulate import cruise_state, run, set_initial_state, simulate_from

TARGET_FULL_S = 2.0
TARGET_RESTART_S = 0.1


def timed_run(config: SimulationConfig, duration_s: float) -> float:
    """Wall time [s] of ``duration_s`` simulated from the initial state (the build not timed)."""
    built = MakeScooterDiagram(config)
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    start = time.perf_counter()
    run(built, context, duration_s)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--time-step", type=float, default=None)
    parser.add_argument("--static-term-period", type=float, default=None)
    args = parser.parse_args()
    config = SimulationConfig()
    config.model.rider = "anatomical"
    if args.time_step:
        config.numerics.time_step_s = args.time_step
    if args.static_term_period is not None:
        config.numerics.static_term_period_s = args.static_term_period
    step = config.numerics.time_step_s
    duration = config.maneuver.duration_s

    full = timed_run(config, duration)
    print(
        f"time step {step} s; full {duration:g} s maneuver: {full:.2f} s wall, "
        f"real-time factor {duration / full:.2f}x, {full / (duration / step) * 1e6:.0f} us/step, "
        f"ratio to the {TARGET_FULL_S:g} s target {full / TARGET_FULL_S:.1f}"
    )

    saved = cruise_state(config)
    one_second = dataclasses.replace(
        config, maneuver=dataclasses.replace(config.maneuver, braking_s=0.5)
    )
    start = time.perf_counter()
    MakeScooterDiagram(one_second)
    build = time.perf_counter() - start
    start = time.perf_counter()
    simulate_from(one_second, saved, end_time_s=saved.time_s + 1.0)
    restart = time.perf_counter() - start
    print(
        f"1 s of braking from the saved cruise state: {restart:.2f} s wall (diagram build "
        f"{build:.2f} s of it), ratio to the {TARGET_RESTART_S:g} s target "
        f"{restart / TARGET_RESTART_S:.1f}"
    )

    totals, counts = collections.Counter(), collections.Counter()
    span = 3.0
    with instrumented(totals, counts):  # before the build: the ports bind the callbacks
        wall = timed_run(config, span)
    steps = span / step
    python = sum(totals.values())
    print(
        f"time split over {span:g} s of standstill ({steps:.0f} steps, {wall / steps * 1e6:.0f} "
        "us/step, instrumented):"
    )
    for label, seconds in totals.items():
        print(f"  {label:<34} {seconds / steps * 1e6:7.0f} us/step ({counts[label]} calls)")
    print(f"  {'rest (Drake C++, loggers)':<34} {(wall - python) / steps * 1e6:7.0f} us/step")


if __name__ == "__main__":
    main()
