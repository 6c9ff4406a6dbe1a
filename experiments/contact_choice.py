"""Foot-deck contact: point contact (4 sole spheres per foot) against hydroelastic foot boxes.

Simulates the standstill and the start of the acceleration with each contact model and prints
the wall time per simulated second, the feet's slip on the deck and the hand-loop error, so the
choice of the default (``model.rider_contact``) rests on a measurement.

    python experiments/contact_choice.py [--seconds 4]
"""

import argparse
import time

import numpy as np

from scooter_drake import rider
from scooter_drake.config import SimulationConfig
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.simulate import run, set_initial_state


def measure(contact: str, seconds: float) -> dict:
    config = SimulationConfig()
    config.model.rider = "anatomical"
    config.model.rider_contact = contact
    config.maneuver.standstill_s = 1.0
    built = MakeScooterDiagram(config)
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    plant = built.plant
    info = built.systems["rider"]
    plant_context = plant.GetMyContextFromRoot(context)
    deck = plant.GetBodyByName("deck")

    def feet_in_deck():
        X_DW = deck.EvalPoseInWorld(plant_context).inverse()
        return [
            X_DW.multiply(
                plant.GetFrameByName(f"{s}_sole").CalcPoseInWorld(plant_context)
            ).translation()
            for s in rider.SIDES
        ]

    start_feet = feet_in_deck()
    start = time.perf_counter()
    run(built, context, seconds)
    wall = time.perf_counter() - start
    slip = max(np.linalg.norm((a - b)[:2]) for a, b in zip(feet_in_deck(), start_feet, strict=True))
    hands = max(rider.hand_errors(plant, plant_context, info).values())
    return {"wall_per_s": wall / seconds, "foot_slip_mm": 1e3 * slip, "hand_error_mm": 1e3 * hands}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=4.0)
    args = parser.parse_args()
    for contact in ("point", "hydroelastic"):
        result = measure(contact, args.seconds)
        print(
            f"{contact:>12}: {result['wall_per_s']:.2f} s wall per simulated s, foot slip "
            f"{result['foot_slip_mm']:.3f} mm, hand loop error {result['hand_error_mm']:.4f} mm"
        )


if __name__ == "__main__":
    main()
