"""Old and new tyre paths side by side: wall time, per-step split and output differences.

The old path is the Python tyre step applying spatial forces and axle torques
(``numerics.tyre_implementation = "python_spatial"``, two Python outputs a step); the new one,
the default, is the same model's step compiled (systems/tyre_kernel.py, Numba) acting through
one generalized-force output (``"python"``); the third is the model built from Drake C++
systems (``"symbolic"``, systems/tyre_symbolic.py). In one run this prints, for the full default
lumped maneuver at 2 ms (``SimulationConfig()``):

* wall time of the simulation (diagram built beforehand) and per plant step, best of N, the
  paths run interleaved (the ratio is what compares on a shared machine);
* where a step's time goes: the same diagram with the tyres replaced by constant outputs (the
  plant, driver, powertrain, sensors and loggers alone), and the tyres' share by difference;
* 1 s of braking restarted from a saved cruise (``simulate.cruise_state`` / ``simulate_from``,
  diagram build included);
* the largest difference of every output column of each new path against the old one,
  absolute and relative to the column's largest magnitude, over the heavy, medium and light
  maneuvers (schema.BRAKING_LEVELS);
* optionally (``--profile``) the top of a cProfile of one run of the default path.

Run pinned to one core on a shared machine:

    taskset -c 0 python benchmarks/bench_paths.py [--repeats 3] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import math
import pstats
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import ConstantVectorSource

import scooter_drake.diagram as diagram_module
from scooter_drake.config import SimulationConfig
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.schema import BRAKING_LEVELS
from scooter_drake.simulate import (
    cruise_state,
    run,
    set_initial_state,
    simulate_from,
    to_dataframe,
)

PATHS = ("python_spatial", "python", "symbolic")  # the old path first
OLD = PATHS[0]
TARGET_WALL_S = 1.0  # issue 17: lumped full maneuver at 2 ms


def config_for(path: str, level: float = 1.0, time_step_s: float = 0.002) -> SimulationConfig:
    config = SimulationConfig()
    config.numerics = dataclasses.replace(
        config.numerics, tyre_implementation=path, time_step_s=time_step_s
    )
    config.maneuver = dataclasses.replace(config.maneuver, braking_level=level)
    return config


def time_maneuver(config: SimulationConfig):
    """(simulation wall time [s], DataFrame) of the full maneuver, diagram built beforehand."""
    built = MakeScooterDiagram(config)
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    start = time.perf_counter()
    run(built, context, config.maneuver.duration_s)
    wall = time.perf_counter() - start
    return wall, to_dataframe(built, context)


class _ConstantTyres:
    """Stands in for the tyre system: constant outputs of the right sizes (timing only)."""

    def __init__(self, build):
        builder, plant, layout = build.builder, build.plant, build.layout
        n = len(layout.wheels)
        weight = plant.CalcTotalMass(plant.CreateDefaultContext()) * build.config.gravity_mps2
        tau = np.zeros(plant.num_velocities())
        tau[layout.deck.z] = weight  # carries the scooter, so the plant does a normal step
        self.forces = builder.AddSystem(ConstantVectorSource(np.zeros(5 * n)))
        self.forces.set_name("tyres")
        axle = builder.AddSystem(ConstantVectorSource(np.zeros(n)))
        generalized = builder.AddSystem(ConstantVectorSource(tau))
        scooter = plant.GetModelInstanceByName("scooter")
        builder.Connect(axle.get_output_port(), plant.get_actuation_input_port(scooter))
        build.systems["generalized_forces"].append(generalized.get_output_port())
        build.systems["tyres"] = self

    def get_tyre_forces_output_port(self):
        return self.forces.get_output_port()


def time_without_tyres(config: SimulationConfig) -> float:
    """Wall time [s] of the maneuver's steps with the tyres replaced by constants (the deck then
    tips over freely: the divergence check is off, the plant's step costs the same)."""
    original = diagram_module._add_tyres
    diagram_module._add_tyres = _ConstantTyres
    try:
        built = MakeScooterDiagram(config)
    finally:
        diagram_module._add_tyres = original
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    simulator = Simulator(built.diagram, context)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(config.maneuver.duration_s)
    return time.perf_counter() - start


def time_restart(path: str, repeats: int) -> float:
    """Best wall time [s] of 1 s of braking from a saved cruise, diagram build included."""
    config = config_for(path)
    saved = cruise_state(config)  # 0.5 s before the onset
    end = config.maneuver.t_brake_s + 0.5
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate_from(config, saved, end_time_s=end)
        walls.append(time.perf_counter() - start)
    return min(walls)


def differences(old, new) -> dict[str, tuple[float, float]]:
    """Per column: (largest |old - new|, that over the column's largest |old|)."""
    out = {}
    for column in old.columns:
        a, b = old[column].to_numpy(), new[column].to_numpy()
        n = min(len(a), len(b))
        diff = float(np.max(np.abs(a[:n] - b[:n]))) if n else 0.0
        scale = float(np.max(np.abs(a[:n]))) if n else 0.0
        out[column] = (diff, diff / scale if scale > 0 else 0.0)
    return out


def print_timing(repeats: int) -> dict:
    steps = SimulationConfig().maneuver.duration_s / 0.002
    print(f"full default maneuver (lumped, heavy, 2 ms, {steps:.0f} steps), best of {repeats}")
    print(f"{'':28s} " + " ".join(f"{path:>15s}" for path in PATHS))
    # Interleaved (each path, then the floor, then again): on a shared machine the load
    # changes between runs, and the ratio of interleaved bests is what compares.
    walls, frames = {path: math.inf for path in PATHS}, {}
    floor = math.inf
    for _ in range(repeats):
        for path in PATHS:
            wall, frame = time_maneuver(config_for(path))
            walls[path] = min(walls[path], wall)
            frames.setdefault(path, frame)
        floor = min(floor, time_without_tyres(config_for("symbolic")))
    rows = [
        ("wall time [s]", {p: walls[p] for p in PATHS}, "{:15.3f}"),
        ("per step [us]", {p: walls[p] / steps * 1e6 for p in PATHS}, "{:15.1f}"),
        ("  tyres [us]", {p: (walls[p] - floor) / steps * 1e6 for p in PATHS}, "{:15.1f}"),
        ("  rest, tyres constant [us]", {p: floor / steps * 1e6 for p in PATHS}, "{:15.1f}"),
        ("wall / old path", {p: walls[p] / walls[OLD] for p in PATHS}, "{:15.3f}"),
        ("wall / target", {p: walls[p] / TARGET_WALL_S for p in PATHS}, "{:15.2f}"),
    ]
    for label, values, fmt in rows:
        print(f"{label:28s} " + " ".join(fmt.format(values[p]) for p in PATHS))
    print(f"target: <= {TARGET_WALL_S} s")
    restart = {p: math.inf for p in PATHS}
    for _ in range(repeats):
        for path in PATHS:
            restart[path] = min(restart[path], time_restart(path, 1))
    print(
        f"{'1 s braking from cruise [s]':28s} "
        + " ".join(f"{restart[p]:15.3f}" for p in PATHS)
        + "  (lumped, diagram build included)"
    )
    return frames


def print_differences(heavy_frames: dict) -> None:
    for new_path in PATHS[1:]:
        print(
            f"\nlargest difference {OLD} - {new_path} per column: absolute (relative to max |old|)"
        )
        table = {}
        for name, level in BRAKING_LEVELS.items():
            if level == 1.0:
                old, new = heavy_frames[OLD], heavy_frames[new_path]
            else:
                old = time_maneuver(config_for(OLD, level))[1]
                new = time_maneuver(config_for(new_path, level))[1]
            table[name] = differences(old, new)
        levels = list(BRAKING_LEVELS)
        print(f"{'column':20s} " + " ".join(f"{name:>21s}" for name in levels))
        worst = 0.0
        for column in table[levels[0]]:
            cells = []
            for name in levels:
                diff, rel = table[name][column]
                worst = max(worst, rel)
                cells.append(f"{diff:9.2e} ({rel:8.2e})")
            print(f"{column:20s} " + " ".join(f"{c:>21s}" for c in cells))
        print(f"{new_path}: largest relative difference {worst:.2e} (criterion 1e-6)")


def print_profile() -> None:
    config = config_for("python")
    built = MakeScooterDiagram(config)
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    profile = cProfile.Profile()
    profile.enable()
    run(built, context, config.maneuver.duration_s)
    profile.disable()
    print("\ncProfile of the default path (top 12 by own time):")
    pstats.Stats(profile).sort_stats("tottime").print_stats(12)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--profile", action="store_true", help="cProfile one default-path run")
    args = parser.parse_args()
    frames = print_timing(args.repeats)
    print_differences(frames)
    if args.profile:
        print_profile()


if __name__ == "__main__":
    main()
