"""Wall time and real-time factor of the full default maneuver (lumped rider).

The maneuver: standstill 10 s + acceleration 15 s + braking 10 s = 35 s simulated, heavy braking.
Prints, for each time step, the wall time of the simulation alone (diagram built beforehand), the
real-time factor, the time per plant step and the ratio to the 50x target. Run:

    python benchmarks/bench_simulate.py [--time-steps 0.002 0.005] [--repeats 3]
"""

import argparse
import time

from scooter_drake.config import SimulationConfig
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.simulate import run, set_initial_state, to_dataframe

TARGET_REAL_TIME_FACTOR = 50.0


def time_one(time_step_s: float) -> tuple[float, float]:
    """(build time, simulation wall time) [s] of one default maneuver at ``time_step_s``."""
    config = SimulationConfig()
    config.numerics.time_step_s = time_step_s
    start = time.perf_counter()
    built = MakeScooterDiagram(config)
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    built_at = time.perf_counter()
    run(built, context, config.maneuver.duration_s)
    to_dataframe(built, context)
    return built_at - start, time.perf_counter() - built_at


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--time-steps", type=float, nargs="+", default=[0.002, 0.005])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    duration = SimulationConfig().maneuver.duration_s
    print(f"maneuver: {duration:g} s simulated (lumped rider, heavy braking)")
    print(
        f"{'time step [s]':>14} {'build [s]':>10} {'wall [s]':>9} {'RTF [x]':>8} "
        f"{'us/step':>8} {'RTF/target':>10}"
    )
    for time_step in args.time_steps:
        results = [time_one(time_step) for _ in range(args.repeats)]
        build = min(r[0] for r in results)
        wall = min(r[1] for r in results)
        rtf = duration / wall
        per_step = wall / (duration / time_step) * 1e6
        print(
            f"{time_step:>14g} {build:>10.3f} {wall:>9.3f} {rtf:>8.1f} {per_step:>8.1f} "
            f"{rtf / TARGET_REAL_TIME_FACTOR:>10.2f}"
        )


if __name__ == "__main__":
    main()
