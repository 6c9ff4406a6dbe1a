"""Tune to the paper's measured peak values, evaluate on held-out levels (issue: real targets).

The only public on-road measurements of this system are the 18 peak angular velocities the
paper reports (section 4): positive and negative peaks of trunk w_y, thigh w_z and shank w_z at
heavy, medium and light braking (`scooter_drake/data/paper_peaks.yaml`). Protocol as the paper:

1. score the paper's own model against the measured peaks (Eq. 5's u and v terms): 4.57;
2. score this project's default model (anatomical rider);
3. tune on the heavy level only (6 targets) and evaluate on medium and light (12 held-out);
   the 12 Table 6 gains are fixed (the braking response is insensitive to them in this rider,
   see experiments/tuning_recovery.py), the 3 posture-stiffness parameters are tuned (BOBYQA
   from three starts; the spread over the starts is printed);
4. try candidate effects of the diagnosis library on top of the tuned model (each fitted on
   heavy, evaluated on medium + light) and keep one only if it lowers the held-out error.

Prints the table: for each level and target the measured value, the paper's model, the tuned
model and the augmented model, and the summed eps_u + eps_v for fitting and held-out levels.

    python experiments/paper_peaks.py [--evaluations 40]
"""

import argparse
import copy
import dataclasses
import time

import numpy as np
import pandas as pd

from scooter_drake.config import SimulationConfig, model_directory
from scooter_drake.effects import registry
from scooter_drake.simulate import SimulationDivergedError, cruise_state, simulate_from
from scooter_drake.targets import features_from_simulation, load_targets, score_targets
from scooter_drake.tuning.objective import with_braking_level
from scooter_drake.tuning.parameters import Parameter, ParameterSet
from scooter_drake.tuning.problem import TuningProblem
from scooter_drake.tuning.solvers import solve

LEVELS = {"heavy": 1.0, "medium": 0.5, "light": 0.2}
WINDOW_S = 1.0  # peaks in the first second of braking (targets.features_from_simulation)
EFFECTS = ("neuromuscular_delay", "brake_actuation", "tyre_relaxation")


@dataclasses.dataclass
class PeakModel:
    """Simulates the braking levels of a config and scores the peaks against targets."""

    base: SimulationConfig
    parameters: ParameterSet | None
    targets: object  # TargetSet
    levels: tuple

    def __post_init__(self):
        self._cruise = cruise_state(self.base, lead_s=0.1)

    def config_at(self, x):
        config = copy.deepcopy(self.base)
        return self.parameters.apply(config, x) if self.parameters is not None else config

    def features(self, x) -> pd.DataFrame:
        config = self.config_at(x)
        t_b = config.maneuver.t_brake_s
        frames = []
        for level in self.levels:
            frame = simulate_from(
                with_braking_level(config, LEVELS[level]),
                self._cruise,
                end_time_s=t_b + WINDOW_S + 0.05,
                strict=False,
            )
            frames.append(features_from_simulation(frame, t_b, WINDOW_S, level=level))
        return pd.concat(frames, ignore_index=True)

    def score(self, x, levels=None):
        targets = self.targets
        features = self.features(x) if levels is None else dataclasses.replace(
            self, levels=tuple(levels)
        ).features(x)  # fmt: skip
        wanted = self.levels if levels is None else tuple(levels)
        subset = [t for t in targets.targets if t.level in wanted]
        return score_targets(features, dataclasses.replace(targets, targets=tuple(subset)))

    def __call__(self, x) -> float:
        try:
            return self.score(np.asarray(x, dtype=float)).total
        except SimulationDivergedError:
            return 2.0 * len(self.targets.targets)


def posture_parameters() -> ParameterSet:
    return ParameterSet.from_yaml(model_directory() / "tuning_posture_parameters.yaml")


def effect_set(name: str) -> ParameterSet:
    cls = registry()[name]
    return ParameterSet(
        [
            Parameter(
                name=f"{name}.{p.name}",
                path=f"effects.{name}.{p.name}",
                lower=p.lower,
                upper=p.upper,
                initial=p.neutral,
                unit=p.unit,
            )  # fmt: skip
            for p in cls.parameters
        ]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--evaluations", type=int, default=40)
    args = parser.parse_args()
    start = time.perf_counter()
    measured = load_targets("measured")
    paper = load_targets("paper_model")
    paper_score = score_targets(paper, measured)
    print(f"paper's model vs measured: total {paper_score.total:.3f}")
    print(paper_score.by_level[["eps_u", "eps_v", "eps"]].round(3).to_string())

    base = SimulationConfig()
    base.model.rider = "anatomical"
    heavy_targets = dataclasses.replace(
        measured, targets=tuple(t for t in measured.targets if t.level == "heavy")
    )
    default_model = PeakModel(base, None, measured, tuple(LEVELS))
    default_score = default_model.score(np.zeros(0))
    print(f"default model vs measured: total {default_score.total:.3f}")

    params = posture_parameters()
    fit_model = PeakModel(base, params, heavy_targets, ("heavy",))
    starts = [params.values_in(base), params.from_unit([0.2] * 3), params.from_unit([0.8] * 3)]
    runs = []
    for number, x0 in enumerate(starts):
        start_set = ParameterSet(
            [dataclasses.replace(p, initial=float(v)) for p, v in zip(params, x0, strict=True)]
        )
        result = solve(
            TuningProblem(start_set, fit_model),
            method="bobyqa",
            seed=number,
            progress=False,
            options={"max_evaluations": args.evaluations},
        )
        runs.append(result)
        print(f"start {number}: heavy eps {result.cost:.3f} at {np.round(result.x, 4)}")
    best = min(runs, key=lambda r: r.cost)
    spread = np.std([r.x for r in runs], axis=0) / (params.upper - params.lower)
    print(f"spread of the optimum over starts (fraction of the bound width): {np.round(spread, 3)}")
    tuned = params.apply(base, best.x)
    tuned_model = PeakModel(tuned, None, measured, tuple(LEVELS))
    tuned_score = tuned_model.score(np.zeros(0))

    augmented, augmented_score, chosen = tuned, tuned_score, None
    held = ("medium", "light")
    held_tuned = tuned_score.by_level.loc[list(held), "eps"].sum()
    for name in EFFECTS:
        eparams = effect_set(name)
        with_effect = copy.deepcopy(tuned)
        with_effect.effects[name] = registry()[name].defaults()
        model = PeakModel(with_effect, eparams, heavy_targets, ("heavy",))
        result = solve(
            TuningProblem(eparams, model),
            method="bobyqa",
            seed=0,
            progress=False,
            options={"max_evaluations": 20},
        )
        candidate = eparams.apply(copy.deepcopy(with_effect), result.x)
        score = PeakModel(candidate, None, measured, tuple(LEVELS)).score(np.zeros(0))
        held_eps = score.by_level.loc[list(held), "eps"].sum()
        print(
            f"effect {name}: {np.round(result.x, 4)} heavy {score.by_level.loc['heavy', 'eps']:.3f}"
            f" held-out {held_eps:.3f} (tuned {held_tuned:.3f})"
        )
        if held_eps < augmented_score.by_level.loc[list(held), "eps"].sum() - 0.05:
            augmented, augmented_score, chosen = candidate, score, name

    def values(frame, column):
        return frame.set_index(["level", "signal", "statistic"])[column]

    table = pd.DataFrame(
        {
            "measured": values(measured.to_frame(), "value"),
            "paper model": values(paper.to_frame(), "value"),
            "default": values(default_score.table, "predicted"),
            "tuned": values(tuned_score.table, "predicted"),
            f"augmented ({chosen or 'none'})": values(augmented_score.table, "predicted"),
        }
    )
    print(table.round(3).to_string())
    summary = pd.DataFrame(
        {
            "paper model": paper_score.by_level["eps"],
            "default": default_score.by_level["eps"],
            "tuned (heavy only)": tuned_score.by_level["eps"],
            "augmented": augmented_score.by_level["eps"],
        }
    )
    summary.loc["held-out (medium + light)"] = summary.loc[list(held)].sum()
    summary.loc["all 18"] = summary.loc[list(LEVELS)].sum()
    print(summary.round(3).to_string())
    print(f"augmented model effects: {augmented.effects}")
    print(f"wall {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
