"""Meshcat: a simulation with a visualizer records a self-contained HTML replay."""

import pytest
from pydrake.geometry import StartMeshcat

from scooter_drake.config import SimulationConfig
from scooter_drake.simulate import simulate


@pytest.fixture(scope="module")
def meshcat():
    return StartMeshcat()


def test_simulation_records_a_replay(meshcat):
    config = SimulationConfig()
    config.maneuver.standstill_s = 0.2
    config.maneuver.throttle_ramp_s = 0.5
    config.maneuver.acceleration_s = 1.0
    config.maneuver.braking_s = 0.5
    frame = simulate(config, meshcat=meshcat)
    empty = StartMeshcat().StaticHtml()  # the same page with no scene and no recording
    html = meshcat.StaticHtml()
    assert len(frame) > 10
    assert html.lstrip().lower().startswith("<!doctype html")
    # The scene (scooter, rider, road meshes) and the recorded animation are embedded.
    assert len(html) > len(empty) + 50_000
    assert "animation" in html.lower()
