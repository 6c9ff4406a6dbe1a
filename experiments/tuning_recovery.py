"""Recovery test of the tuning (issue acceptance): known gains in, tuned gains out.

1. A virtual campaign (3 levels x 3 repetitions, noise on) is generated with truth gains that
   differ from the defaults (TRUTH_FACTORS times Table 6).
2. The 12 gains are tuned on the heavy runs from the default bounds (GA + PS, Tables 7-8).
3. The tuned cost is compared with the cost of the true gains on the same data, the gains with
   the truth, and a one-at-a-time sensitivity (cost change for +/-20 % of each gain at the
   optimum) says which gains the cost can identify: those whose change lifts the cost by more
   than the repetitions' scatter of the cost at the truth.
4. The validation report of the tuned model is written.

    python experiments/tuning_recovery.py --out recovery [--workers 2] [--seed 0]
"""

import argparse
import copy
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from scooter_drake.config import dump_config
from scooter_drake.runs.rig import RigConfig, anatomical_truth, run_rig
from scooter_drake.tuning.workflow import load_parameters, prepared_runs, tune

# Truth = Table 6 times these factors (ankle, knee, hip, shoulder flex., abd., rot.; p then d).
TRUTH_FACTORS = {
    "ankle_flexion": (2.0, 1.5),
    "knee_flexion": (0.6, 2.0),
    "hip_flexion": (3.0, 1.5),
    "shoulder_flexion": (2.0, 0.5),
    "shoulder_abduction": (0.5, 1.5),
    "shoulder_rotation": (1.5, 2.0),
}


# Posture truth: leg and arm extra stiffness [N m/rad] and damping time [s] (defaults 200, 250,
# 0.015).
POSTURE_TRUTH = (260.0, 190.0, 0.02)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("recovery"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solver", default="ga-ps")
    parser.add_argument(
        "--set",
        choices=("gains", "posture"),
        default="gains",
        help="gains: the 12 Table 6 gains (sdf/tuning_parameters.yaml); posture: the 3 "
        "posture-stiffness parameters (sdf/tuning_posture_parameters.yaml)",
    )
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    truth = anatomical_truth()
    if args.set == "gains":
        parameters_file = None
        for dof, (fp, fd) in TRUTH_FACTORS.items():
            kp, kd = truth.model.rider_gains[dof]
            truth.model.rider_gains[dof] = [kp * fp, kd * fd]
    else:
        from scooter_drake.config import model_directory

        parameters_file = model_directory() / "tuning_posture_parameters.yaml"
        truth.model.rider_extra_stiffness_Nm_per_rad = POSTURE_TRUTH[0]
        truth.model.rider_arm_extra_stiffness_Nm_per_rad = POSTURE_TRUTH[1]
        truth.model.rider_extra_damping_s = POSTURE_TRUTH[2]
    data = args.out / "data"
    start = time.perf_counter()
    if not (data / "heavy_1.csv").exists():
        run_rig(RigConfig(truth=truth, seed=args.seed + 100), data, workers=args.workers)
    print(f"data set: {time.perf_counter() - start:.0f} s")
    (args.out / "truth.yaml").write_text(dump_config(truth))

    outcome = tune(
        data,
        args.out / "tuned.yaml",
        solver=args.solver,
        seed=args.seed,
        workers=args.workers,
        parameters=parameters_file,
    )
    objective = outcome.objective
    parameters = load_parameters(parameters_file)
    x_true = parameters.values_in(truth)
    x_tuned = np.asarray(outcome.result.x)
    x_default = parameters.values_in(copy.deepcopy(objective.base_config))
    cost_true = objective(x_true)
    cost_default = objective(x_default)
    runs = [r for r in prepared_runs(data) if r.braking_level == 1.0]
    per_run = objective.breakdown(x_true).groupby("run_id")["eps"].sum()
    scatter = float(per_run.std(ddof=1)) if len(per_run) > 1 else 0.0
    rows = []
    for i, name in enumerate(parameters.names):
        changes = []
        for factor in (0.8, 1.2):
            x = x_tuned.copy()
            x[i] = np.clip(x[i] * factor, parameters.lower[i], parameters.upper[i])
            changes.append(objective(x) - outcome.result.cost)
        sensitivity = max(changes)
        rows.append(
            {
                "parameter": name,
                "truth": x_true[i],
                "tuned": x_tuned[i],
                "default": x_default[i],
                "error [%]": 100 * (x_tuned[i] - x_true[i]) / x_true[i],
                "cost rise at +/-20 % [-]": sensitivity,
                "identifiable": sensitivity > max(scatter, 0.01),
            }
        )
    table = pd.DataFrame(rows)
    summary = {
        "runs tuned on": len(runs),
        "cost at default gains": cost_default,
        "cost at true gains": cost_true,
        "cost at tuned gains": outcome.result.cost,
        "tuned <= true": bool(outcome.result.cost <= cost_true + 1e-9),
        "scatter of the cost over repetitions at the truth": scatter,
        "evaluations": outcome.result.n_evaluations,
        "tuning wall time [s]": outcome.wall_time_s,
        "identifiable gains within 10 %": bool(
            (table[table.identifiable]["error [%]"].abs() <= 10).all()
        ),
    }
    table.to_csv(args.out / "recovery.csv", index=False)
    (args.out / "recovery.json").write_text(json.dumps(summary, indent=2))
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(table.round(4).to_string(index=False))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
