"""Anatomical rider: the old path against the new one, side by side.

Issue 17, items 1 and 2. In one run, for the old path (``numerics.static_term_period_s = 0``: the
rider's static term S in Python at every plant step; ``tyre_implementation = "python_spatial"``:
the Python tyre step with spatial forces) and the new one (S sampled every ``--period`` and held
by a Drake ZeroOrderHold, plus its first-order change between samples in C++,
scooter_drake/rider.py; the compiled tyre step through generalized forces,
systems/tyre_kernel.py), each restarted from its own saved cruise state (anatomical, default time
step):

* 1 s of heavy braking from the saved cruise, diagram build included, and its stepping alone
  (``simulate.run``, timed inside): the per-step time is that / steps. Best of ``--repeats``,
  the paths' runs interleaved so that a busy spell of the (shared) machine hits both alike;
* the per-step time over the whole 35 s maneuver from rest (the issue's measure);
* the per-step split, timed inside one run: the Python callbacks (S in the rider joint
  controller, the tyre system if it runs Python) and the rest (Drake C++: SAP, geometry,
  sensors, loggers);
* the largest difference of every output column between the paths over 1 s of heavy, medium
  and light braking, relative to the column's largest |value|.

``--sap-options`` adds the cost of Drake's contact solve against its options (discrete contact
approximation, sole spheres per foot, time step), new path, 1 s of heavy braking from one
cruise state, with the worst change of the paper's peaks against the default setting.

    taskset -c 0 python benchmarks/bench_anatomical_paths.py [--period 0.1] [--sap-options]
"""

import argparse
import collections
import contextlib
import dataclasses
import functools
import time
import xml.etree.ElementTree as ET

import numpy as np
from callback_timing import instrumented

from scooter_drake import rider, simulate
from scooter_drake.config import SimulationConfig
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.evaluation.cost import DEFAULT_SIGNALS
from scooter_drake.simulate import cruise_state

TARGET_STEP_US = 750.0
TARGET_RESTART_S = 0.3
LEVELS = {"heavy": 1.0, "medium": 0.5, "light": 0.2}
REST = "rest (Drake C++: SAP, geometry, sensors, loggers)"
COLUMN_FLOOR = 0.1  # SI units (rad/s, m/s^2, N, m): scale floor of a column's difference
SPHERES = {
    4: ("heel_medial", "heel_lateral", "toe_medial", "toe_lateral"),
    3: ("heel_medial", "heel_lateral", "toe_lateral"),
    2: ("heel_lateral", "toe_medial"),
}


def anatomical(period: float, **numerics) -> SimulationConfig:
    config = SimulationConfig()
    config.model.rider = "anatomical"
    config.numerics = dataclasses.replace(config.numerics, static_term_period_s=period, **numerics)
    return config


def braking(config: SimulationConfig, level: float = 1.0) -> SimulationConfig:
    return dataclasses.replace(
        config, maneuver=dataclasses.replace(config.maneuver, braking_level=level)
    )


@contextlib.contextmanager
def timed_run(walls: list):
    """Append the wall time of each ``simulate.run`` (the stepping alone) to ``walls``."""
    original = simulate.run

    def wrapped(*args, **kwargs):
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            walls.append(time.perf_counter() - start)

    simulate.run = wrapped
    try:
        yield
    finally:
        simulate.run = original


def measure(config, saved, *, split: bool = False, strict: bool = True) -> dict:
    """One restart: 1 s of braking from ``saved``, build included; its stepping alone; and,
    with ``split``, the Python callbacks' share (instrumented)."""
    walls, totals = [], collections.Counter()
    end = saved.time_s + 1.0
    with timed_run(walls), instrumented(totals) if split else contextlib.nullcontext():
        start = time.perf_counter()
        frame = simulate.simulate_from(config, saved, end_time_s=end, strict=strict)
        restart = time.perf_counter() - start
    steps = round(1.0 / config.numerics.time_step_s)
    out = {"restart_s": restart, "run_s": walls[0], "step_us": walls[0] / steps * 1e6}
    out["frame"] = frame
    if split:
        out["split"] = {label: seconds / steps * 1e6 for label, seconds in totals.items()}
        out["split"][REST] = out["step_us"] - sum(out["split"].values())
    return out


def best(cases: dict, repeats: int, **kwargs) -> dict:
    """Each case measured ``repeats`` times, the cases interleaved (so that a busy spell of the
    machine hits them alike); per case the minimum of each timing, splits from the fastest
    instrumented run."""
    results = {label: [] for label in cases}
    for _ in range(repeats):
        for label, (config, saved, setting) in cases.items():
            with setting():
                results[label].append(measure(config, saved, **kwargs))
    out = {}
    for label, runs in results.items():
        out[label] = {key: min(r[key] for r in runs) for key in ("restart_s", "run_s", "step_us")}
        out[label]["frame"] = runs[0]["frame"]
        if kwargs.get("split"):
            out[label]["split"] = min(runs, key=lambda r: r["step_us"])["split"]
    return out


def column_differences(old: dict, new: dict) -> dict:
    """{level: [(relative difference, column), ...] worst first} between two paths' frames:
    max |new - old| over the run / max(max |old|, COLUMN_FLOOR) per column (the floor keeps
    columns that are zero by symmetry, e.g. the trunk's roll rate, from dividing by ~0)."""
    out = {}
    for level in old:
        a, b = old[level], new[level]
        n = min(len(a), len(b))
        rows = []
        for column in a.columns:
            ref = a[column].to_numpy()[:n]
            scale = max(float(np.max(np.abs(ref))), COLUMN_FLOOR)
            rows.append((float(np.max(np.abs(b[column].to_numpy()[:n] - ref))) / scale, column))
        out[level] = sorted(rows, reverse=True)
    return out


def full_maneuver(configs: dict, repeats: int) -> dict:
    """Per-step time [us] over the whole maneuver from rest (build excluded), best of
    ``repeats``, the paths interleaved."""
    walls = {label: [] for label in configs}
    for _ in range(repeats):
        for label, config in configs.items():
            built = MakeScooterDiagram(config)
            context = built.diagram.CreateDefaultContext()
            simulate.set_initial_state(built, context)
            start = time.perf_counter()
            simulate.run(built, context, config.maneuver.duration_s)
            walls[label].append(time.perf_counter() - start)
    return {
        label: min(w) / (config.maneuver.duration_s / config.numerics.time_step_s) * 1e6
        for (label, w), config in zip(walls.items(), configs.values(), strict=True)
    }


def compare_paths(period: float, repeats: int, full_repeats: int) -> None:
    paths = {
        "old: S every step, Python tyre": (0.0, "python_spatial"),
        f"new: S every {period * 1e3:g} ms + slope, compiled tyre": (period, "python"),
    }
    cases, frames = {}, {}
    for label, (p, tyres) in paths.items():
        config = anatomical(p, tyre_implementation=tyres)
        saved = cruise_state(config)
        cases[label] = (config, saved, contextlib.nullcontext)
        frames[label] = {
            level: simulate.simulate_from(braking(config, v), saved, end_time_s=saved.time_s + 1)
            for level, v in LEVELS.items()
        }
    timed = best(cases, repeats)  # uninstrumented
    split = best(cases, max(2, repeats // 2), split=True)
    full = full_maneuver({label: cases[label][0] for label in paths}, full_repeats)
    names = list(paths)
    print(f"\nbest of {repeats} (interleaved), time step {anatomical(0.0).numerics.time_step_s} s")
    print(f"| quantity | {names[0]} | {names[1]} | target |")
    print("|---|---|---|---|")
    a, b = (timed[n] for n in names)
    print(
        f"| per step, 1 s of heavy braking [us] | {a['step_us']:.0f} | {b['step_us']:.0f} | "
        f"<= {TARGET_STEP_US:g} |"
    )
    duration = anatomical(0.0).maneuver.duration_s
    print(
        f"| per step, full {duration:g} s maneuver (best of {full_repeats}) [us] | "
        f"{full[names[0]]:.0f} | {full[names[1]]:.0f} | <= {TARGET_STEP_US:g} |"
    )
    sa, sb = (split[n]["split"] for n in names)
    for label in dict.fromkeys([*sa, *sb]):
        print(f"| - {label} [us] | {sa.get(label, 0.0):.0f} | {sb.get(label, 0.0):.0f} | |")
    print(
        f"| 1 s of braking from a saved cruise, build included [s] | {a['restart_s']:.3f} | "
        f"{b['restart_s']:.3f} | <= {TARGET_RESTART_S:g} |"
    )
    print(f"| - of it the stepping [s] | {a['run_s']:.3f} | {b['run_s']:.3f} | |")
    print(
        "\nlargest difference new - old over 1 s of braking, relative to the column's largest "
        f"|value| (at least {COLUMN_FLOOR:g} SI units), worst 4 columns:"
    )
    for level, rows in column_differences(frames[names[0]], frames[names[1]]).items():
        worst = ", ".join(f"{column} {rel:.2e}" for rel, column in rows[:4])
        print(f"  {level}: {worst}")


@contextlib.contextmanager
def sole_spheres(per_foot: int):
    """Build the rider with only the sole spheres of ``SPHERES[per_foot]`` on each foot."""
    original = rider.rider_sdf_text
    keep = tuple(f"_sole_{name}_sphere" for name in SPHERES[per_foot])

    def patched(sdf_path, contact):
        root = ET.fromstring(original(sdf_path, contact))
        for link in root.iter("link"):
            for collision in list(link.findall("collision")):
                if not collision.get("name").endswith(keep):
                    link.remove(collision)
        return ET.tostring(root, encoding="unicode")

    rider.rider_sdf_text = patched
    try:
        yield
    finally:
        rider.rider_sdf_text = original


def peaks(frame, t_b: float) -> np.ndarray:
    window = frame[(frame["time_s"] >= t_b - 1e-9) & (frame["time_s"] <= t_b + 1.0)]
    return np.array([f(window[s].to_numpy()) for s in DEFAULT_SIGNALS for f in (np.max, np.min)])


def sap_options(period: float, repeats: int) -> None:
    """Per-step cost and peak change of the contact solver's options (new path)."""
    base = anatomical(period)
    saved = cruise_state(base)
    options = {"sap, 4 spheres/foot, 2 ms (default)": ({}, 4)}
    for approximation in ("similar", "lagged"):
        options[f"{approximation}, 4 spheres/foot, 2 ms"] = (
            {"contact_approximation": approximation},
            4,
        )
    for per_foot in (3, 2):
        options[f"sap, {per_foot} spheres/foot, 2 ms"] = ({}, per_foot)
    for step in (0.001, 0.005):
        options[f"sap, 4 spheres/foot, {step * 1e3:g} ms"] = ({"time_step_s": step}, 4)
    cases = {
        label: (anatomical(period, **numerics), saved, functools.partial(sole_spheres, n))
        for label, (numerics, n) in options.items()
    }
    timed = best(cases, repeats, strict=False)
    print(f"\nbest of {repeats} (interleaved), 1 s of heavy braking from one cruise state")
    print("| setting | per step [us] | per simulated s [s] | worst peak change vs default |")
    print("|---|---|---|---|")
    t_b = base.maneuver.t_brake_s
    reference = peaks(timed[next(iter(options))]["frame"], t_b)
    for label, result in timed.items():
        values = peaks(result["frame"], t_b)
        change = np.max(np.abs(values - reference) / np.maximum(np.abs(reference), 1e-12))
        print(
            f"| {label} | {result['step_us']:.0f} | {result['run_s']:.3f} | {change * 100:.2f} % |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--period", type=float, default=0.1, help="new path's S period [s]")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs")
    parser.add_argument("--full-repeats", type=int, default=1, help="full maneuvers per path")
    parser.add_argument("--sap-options", action="store_true", help="also the SAP options table")
    args = parser.parse_args()
    compare_paths(args.period, args.repeats, args.full_repeats)
    if args.sap_options:
        sap_options(args.period, args.repeats)


if __name__ == "__main__":
    main()
