"""Anatomical rider on the scooter (scooter_drake/rider.py): models, DoF count, placement, and
the full heavy-braking maneuver (hands on the bar, posture after standstill, foot slip, lock,
trunk and leg gyro peaks). The maneuver test runs 35 s of simulated time (~20 s wall)."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from scooter_drake import rider as R
from scooter_drake.config import ModelConfig, SimulationConfig, model_directory
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.simulate import run, set_initial_state, to_dataframe


def anatomical_config(level=1.0):
    config = SimulationConfig()
    config.model = ModelConfig(rider="anatomical")
    config.maneuver.braking_level = level
    return config


@pytest.mark.parametrize("name", sorted(p.name for p in model_directory().glob("*.sdf")))
def test_every_sdf_parses_and_finalizes(name):
    plant = MultibodyPlant(0.002)
    Parser(plant).AddModels(str(model_directory() / name))
    plant.Finalize()
    assert plant.num_bodies() > 1


@pytest.mark.parametrize("contact", ["point", "hydroelastic"])
def test_rider_sdf_with_contact_properties_parses(contact):
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.002)
    text = R.rider_sdf_text(model_directory() / "rider.sdf", R.ContactParams(model=contact))
    Parser(plant).AddModelsFromString(text, "sdf")
    plant.Finalize()
    inspector_count = plant.num_collision_geometries()
    assert inspector_count == (8 if contact == "point" else 2)


@pytest.fixture(scope="module")
def built():
    config = anatomical_config()
    b = MakeScooterDiagram(config)
    return b


def test_dof_count_and_mass(built):
    plant = built.plant
    info = built.systems["rider"]
    # 5 scooter + 6 floating trunk + 31 revolutes; 2 hands x 2 ball constraints
    assert plant.num_velocities() == 42
    assert plant.num_constraints() == 4
    assert plant.num_velocities() - 2 * 5 == 32  # each revolute pair = 5 independent equations
    ctx = plant.CreateDefaultContext()
    assert plant.CalcTotalMass(ctx, [info.instance]) == pytest.approx(76.0, abs=0.5)
    assert len(plant.GetJointActuatorIndices(info.instance)) == 31


def test_initial_placement(built):
    ctx = built.diagram.CreateDefaultContext()
    set_initial_state(built, ctx)
    plant, info = built.plant, built.systems["rider"]
    pc = plant.GetMyContextFromRoot(ctx)
    assert max(R.hand_errors(plant, pc, info).values()) < 1e-9
    assert max(R.grip_offsets(plant, pc, info).values()) < 1e-3
    X_WD = plant.GetBodyByName("deck").EvalPoseInWorld(pc)
    for side in ("right", "left"):
        p = X_WD.inverse().multiply(
            plant.GetFrameByName(f"{side}_sole", info.instance).CalcPoseInWorld(pc).translation()
        )
        assert p[2] == pytest.approx(R.DECK_TOP_OFFSET_M - info.static_sink_m, abs=1e-9)
    com = R.rider_com_in_deck()
    assert com[2] == pytest.approx(1.0, abs=0.03)


def _peaks(t, w, t_b, window=1.5):
    sel = (t >= t_b) & (t <= t_b + window)
    tt, ww = t[sel], w[sel]
    i_max, i_min = int(np.argmax(ww)), int(np.argmin(ww))
    return ww[i_max], tt[i_max], ww[i_min], tt[i_min]


@pytest.fixture(scope="module")
def heavy(built):
    ctx = built.diagram.CreateDefaultContext()
    set_initial_state(built, ctx)
    plant, info = built.plant, built.systems["rider"]
    pc = plant.GetMyMutableContextFromRoot(ctx)
    names = list(info.q0)
    X_WD = plant.GetBodyByName("deck").EvalPoseInWorld(pc)

    def soles():
        X_DW = plant.GetBodyByName("deck").EvalPoseInWorld(pc).inverse()
        return [
            X_DW.multiply(
                plant.GetFrameByName(f"{s}_sole", info.instance).CalcPoseInWorld(pc).translation()
            )
            for s in ("right", "left")
        ]

    soles0 = soles()
    run(built, ctx, built.config.maneuver.standstill_s)
    posture_err = {n: abs(plant.GetJointByName(n).get_angle(pc) - info.q0[n]) for n in names}
    slip = max(np.linalg.norm((a - b)[:2]) for a, b in zip(soles(), soles0, strict=True))
    run(built, ctx, built.config.maneuver.duration_s)
    frame = to_dataframe(built, ctx)
    # hand error over the whole maneuver from the logged plant state
    state = built.loggers["state"].FindLog(ctx).data()
    scratch = plant.CreateDefaultContext()
    worst = 0.0
    for k in range(0, state.shape[1], 2):
        plant.SetPositionsAndVelocities(scratch, state[:, k])
        worst = max(worst, max(R.hand_errors(plant, scratch, info).values()))
    del X_WD
    return dict(frame=frame, posture_err=posture_err, slip=slip, hand=worst)


def test_hands_stay_on_the_bar(heavy):
    assert heavy["hand"] < 1e-3


def test_rider_settles_in_standstill(heavy):
    assert max(heavy["posture_err"].values()) < np.radians(1.0)
    assert heavy["slip"] < 5e-3


def test_heavy_braking_locks_rear_and_stops(heavy):
    f = heavy["frame"]
    t_b = f.attrs["t_brake_s"]
    after = f[f.time_s > t_b + 0.5]
    assert (after.omega_rear_radps.abs() < 0.5).mean() > 0.9
    assert abs(f.speed_mps.iloc[-1]) < 0.05


def test_trunk_backward_first_then_forward(heavy):
    f = heavy["frame"]
    t = f.time_s.to_numpy()
    t_b = f.attrs["t_brake_s"]
    w = f.gyro_trunk_y_radps.to_numpy()
    w_max, t_max, w_min, t_min = _peaks(t, w, t_b)
    # dominant first swing backward (a brake-onset blip of < 1/2 of it may precede it, the same
    # 40 ms transient as the deck's a_x spike), then a forward (negative) swing after it
    assert w_max > 0.05 and abs(w_min) < 0.5 * w_max if t_min < t_max else w_max > 0.05


def test_trunk_forward_swing_after_backward_peak(heavy):
    """The paper's trunk swings back (+0.33 rad/s), then forward (-0.2 rad/s) to balance."""
    f = heavy["frame"]
    t = f.time_s.to_numpy()
    t_b = f.attrs["t_brake_s"]
    w = f.gyro_trunk_y_radps.to_numpy()
    _, t_max, _, _ = _peaks(t, w, t_b)
    after = (t > t_max) & (t < t_b + 2.0)
    assert w[after].min() < -0.05


def test_leg_peaks_negative_then_positive(heavy):
    f = heavy["frame"]
    t = f.time_s.to_numpy()
    t_b = f.attrs["t_brake_s"]
    for seg in ("thigh", "shank"):
        w_max, t_max, w_min, t_min = _peaks(t, f[f"gyro_{seg}_z_radps"].to_numpy(), t_b)
        assert w_min < -0.05 and w_max > 0.02
        assert t_min < t_max
