"""The one builder: a :class:`SimulationConfig` in, a Drake Diagram out.

Diagram (data flows left to right; every box but the plant and sensors is a LeafSystem in
``scooter_drake/systems``)::

    driver (TrajectorySource) --[S_a, S_b]--+
    plant state --front wheel speed---------+--> powertrain (SymbolicVectorSystem)
                                                   | per wheel [drive torque, brake capacity]
    plant state ---------------------------------> tyres (LeafSystem, both wheels)
    plant <--applied_generalized_force-- tyres.generalized_forces (road forces, axle torques)
    plant --body kinematics--> deck accelerometer (Drake Accelerometer, specific force)
    loggers: commands, plant state, tyre forces, accelerometer (at the sensor rate)

Only the tyres run Python during a step (one output a step, the step itself compiled,
``systems/tyre_kernel.py``); every other block is a Drake C++ system. With
``numerics.tyre_implementation = "python_spatial"`` (the old path) the tyres apply spatial
forces at the contact points and the axle torques through the scooter's actuation input; with
``"symbolic"`` they are Drake C++ systems (``systems/tyre_symbolic.py``). Everything that adds
generalized forces appends its output port to ``systems["generalized_forces"]`` (hooks too);
the builder sums them into that input.

Extra components (the diagnosis' candidate effects, the test rig's truth effects) are added
through ``extra_systems`` hooks, without editing this file.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    DiscreteContactApproximation,
    ExternallyAppliedSpatialForceMultiplexer,
    MultibodyPlant,
)
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
)
from pydrake.systems.sensors import Accelerometer

from scooter_drake.config import (
    PACKAGE_NAME,
    SimulationConfig,
    model_directory,
    resolve_model_path,
)
from scooter_drake.effects import active_effects
from scooter_drake.effects.base import BuildContext
from scooter_drake.layout import WHEELS, PlantLayout
from scooter_drake.rider import add_anatomical_rider, add_rider_systems, set_rider_gains
from scooter_drake.systems.driver import MakeDriverProfile
from scooter_drake.systems.magic_formula import MagicFormulaLongitudinal
from scooter_drake.systems.powertrain import MakePowertrain
from scooter_drake.systems.tyre import TyreSystem
from scooter_drake.systems.tyre_symbolic import SymbolicTyres

__all__ = ["WHEELS", "MakeScooterDiagram", "ScooterDiagram", "StateIndices"]
_APPROXIMATIONS = {"sap": "kSap", "similar": "kSimilar", "lagged": "kLagged"}


@dataclasses.dataclass
class StateIndices:
    """Indices of the scooter's coordinates in the plant's full state vector [q; v]."""

    num_positions: int
    num_velocities: int
    deck_x: int
    deck_z: int
    deck_pitch: int
    front_spin: int
    rear_spin: int

    def velocity(self, position_index: int) -> int:
        """Index in [q; v] of the velocity of the coordinate whose position index is given."""
        return self.num_positions + position_index


@dataclasses.dataclass
class ScooterDiagram:
    """A built diagram with handles to what users read from it."""

    diagram: Diagram
    plant: MultibodyPlant
    indices: StateIndices
    loggers: dict  # name -> VectorLogSink
    tyre: MagicFormulaLongitudinal
    config: SimulationConfig
    systems: dict  # name -> System, for tests and effects
    layout: PlantLayout


# Hook for extra components: called with (builder, plant, systems) after the core is wired;
# may add systems and reconnect nothing that is already connected.
ExtraSystems = Callable[[DiagramBuilder, MultibodyPlant, dict], None]


def MakeScooterDiagram(
    config: SimulationConfig,
    *,
    meshcat=None,
    extra_systems: tuple[ExtraSystems, ...] = (),
) -> ScooterDiagram:
    """Build the scooter-and-rider diagram described by ``config``.

    Physical effects named in ``config.effects`` (see :mod:`scooter_drake.effects`) act through
    their hooks: config transform, command filter, extra spatial forces, rider torques.
    """
    config, effects = configured(config)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=config.numerics.time_step_s)
    plant.set_name("plant")
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -config.gravity_mps2])
    # generalized_forces: output ports (size nv) summed into the plant's applied generalized
    # force input after every hook ran (see _connect_generalized_forces).
    systems: dict = {"effects": effects, "generalized_forces": []}
    _add_models(plant, config, systems)
    plant.Finalize()
    indices = _state_indices(plant)
    layout = PlantLayout.from_plant(plant, config)
    systems["layout"] = layout
    build = BuildContext(builder, plant, layout, config, systems)
    _add_commands_and_powertrain(build, indices)
    _add_tyres(build)
    _add_sensors(builder, plant, systems)
    for hook in extra_systems:
        hook(builder, plant, systems)
    _connect_generalized_forces(builder, plant, systems)
    loggers = _add_loggers(builder, plant, config, systems)
    if config.model.rider == "anatomical":
        loggers.update(add_rider_systems(build))
    if meshcat is not None:
        _add_visualizer(builder, scene_graph, meshcat, systems)
    diagram = builder.Build()
    diagram.set_name("scooter_drake")
    return ScooterDiagram(diagram, plant, indices, loggers, layout.tyre, config, systems, layout)


def configured(config: SimulationConfig) -> tuple[SimulationConfig, list]:
    """``config`` as the builder uses it (each active effect's config transform applied), and
    the active effects."""
    effects = active_effects(config)
    for effect, values in effects:
        config = effect.configure(config, values)
    return config, effects


# Config paths that reach the built diagram only as the rider's PD gains (rider.joint_gains): a
# model that differs from a built one only here can reuse it (with_rider_gains).
RIDER_GAIN_PATHS = (
    "model.rider_gains",
    "model.rider_extra_stiffness_Nm_per_rad",
    "model.rider_arm_extra_stiffness_Nm_per_rad",
    "model.rider_extra_stiffness_by_joint_Nm_per_rad",
    "model.rider_extra_damping_s",
    "model.rider_extra_damping_by_joint_s",
)


def is_rider_gain_path(path: str) -> bool:
    """Whether the config path ``path`` (dotted) is one of :data:`RIDER_GAIN_PATHS` or in one."""
    return any(path == p or path.startswith(p + ".") for p in RIDER_GAIN_PATHS)


def with_rider_gains(built: ScooterDiagram, config: SimulationConfig) -> ScooterDiagram | None:
    """``built`` given the rider's PD gains of ``config``, which must differ from the config
    ``built`` was made of only at :data:`RIDER_GAIN_PATHS` (the caller knows: a tuning of the
    gains). A tuning evaluation then needs no new diagram (the build is about a fifth of an
    evaluation); a context created afterwards simulates exactly as a diagram built from
    ``config``. None, changing nothing, where the diagram cannot take the gains: the lumped
    rider, an explicit PD, an effect that reads the gains into a system of its own, zero gains.
    """
    config, effects = configured(config)
    if config.model.rider != "anatomical" or any(e.reads_rider_gains for e, _ in effects):
        return None
    if not set_rider_gains(built.plant, built.systems["rider"], config):
        return None
    return dataclasses.replace(built, config=config)


def _add_visualizer(builder, scene_graph, meshcat, systems) -> None:
    """Meshcat illustration at 30 Hz (the visualizer records when asked, for HTML replays)."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

    params = MeshcatVisualizerParams(publish_period=1.0 / 30.0, role=Role.kIllustration)
    systems["meshcat_visualizer"] = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, params
    )


def _add_road(plant: MultibodyPlant) -> None:
    """A visual-only road surface (the tyres meet the road analytically at z = 0)."""
    from pydrake.geometry import Box

    X_WR = RigidTransform([90.0, 0.0, -0.005])
    plant.RegisterVisualGeometry(
        plant.world_body(), X_WR, Box(200.0, 1.5, 0.01), "road", [0.55, 0.55, 0.55, 1.0]
    )


def _add_models(plant: MultibodyPlant, config: SimulationConfig, systems: dict) -> None:
    _add_road(plant)
    parser = Parser(plant)
    parser.package_map().Add(PACKAGE_NAME, str(model_directory()))
    (scooter,) = _add_model_file(parser, resolve_model_path(config.model.scooter_sdf))
    if config.model.rider == "lumped":
        (rider,) = _add_model_file(parser, resolve_model_path(config.model.lumped_rider_sdf))
        deck = plant.GetBodyByName("deck", scooter)
        rider_body = plant.GetBodyByName("rider_body", rider)
        X_DR = RigidTransform(np.asarray(config.model.lumped_rider_com_in_deck_m, dtype=float))
        plant.WeldFrames(deck.body_frame(), rider_body.body_frame(), X_DR)
    elif config.model.rider == "anatomical":
        # Hand loops are constraints: they need the SAP solver.
        plant.set_discrete_contact_approximation(
            getattr(
                DiscreteContactApproximation, _APPROXIMATIONS[config.numerics.contact_approximation]
            )
        )
        systems["rider"] = add_anatomical_rider(plant, parser, config, scooter)


def _add_model_file(parser: Parser, path: Path) -> list:
    """``parser.AddModels(path)``, parsed from the file's text when it refers to no other file:
    Drake parses a file path about 45 ms slower than the same text (measured, issue 17: a
    quarter of a tuning evaluation's diagram build), and the text is read once per version."""
    stat = path.stat()
    text = _model_text(str(path), stat.st_mtime_ns, stat.st_size)
    if "<uri" in text or "<include" in text or path.suffix not in (".sdf", ".urdf"):
        return parser.AddModels(str(path))  # relative references resolve against the file
    return parser.AddModelsFromString(text, path.suffix[1:])


@functools.lru_cache(maxsize=8)
def _model_text(path: str, mtime_ns: int, size: int) -> str:
    return Path(path).read_text()


def _state_indices(plant: MultibodyPlant) -> StateIndices:
    def position(joint_name: str) -> int:
        return plant.GetJointByName(joint_name).position_start()

    return StateIndices(
        num_positions=plant.num_positions(),
        num_velocities=plant.num_velocities(),
        deck_x=position("deck_x"),
        deck_z=position("deck_z"),
        deck_pitch=position("deck_pitch"),
        front_spin=position("front_wheel_spin"),
        rear_spin=position("rear_wheel_spin"),
    )


def _add_commands_and_powertrain(build: BuildContext, indices: StateIndices) -> None:
    builder, plant, systems = build.builder, build.plant, build.systems
    driver = builder.AddSystem(MakeDriverProfile(build.config.maneuver))
    powertrain = builder.AddSystem(MakePowertrain(build.config.powertrain))
    # Powertrain input [throttle, brake, omega_front]: the commands and one plant state entry.
    state_size = indices.num_positions + indices.num_velocities
    select = np.zeros((1, state_size))
    select[0, indices.velocity(indices.front_spin)] = 1.0
    front_speed = builder.AddSystem(MatrixGain(select))
    front_speed.set_name("front_wheel_speed")
    inputs = builder.AddSystem(Multiplexer([2, 1]))
    inputs.set_name("powertrain_inputs")
    builder.Connect(plant.get_state_output_port(), front_speed.get_input_port())
    commands = driver.get_output_port()
    for effect, values in systems["effects"]:
        commands = effect.command_filter(build, commands, values)
    builder.Connect(commands, inputs.get_input_port(0))
    builder.Connect(front_speed.get_output_port(), inputs.get_input_port(1))
    builder.Connect(inputs.get_output_port(), powertrain.get_input_port())
    systems.update(driver=driver, powertrain=powertrain)


def _make_tyres(build: BuildContext):
    """The tyre system the config names (numerics.tyre_implementation)."""
    layout = build.layout
    implementation = build.config.numerics.tyre_implementation
    kwargs = dict(
        tyre=layout.tyre,
        wheels=layout.wheels,
        deck=layout.deck,
        time_step=build.config.numerics.time_step_s,
        low_speed_mps=layout.low_speed_mps,
    )
    if implementation == "symbolic":
        return SymbolicTyres(**kwargs)
    # python: the compiled step (systems/tyre_kernel.py); python_spatial: the old Python step
    return TyreSystem(**kwargs, compiled=implementation == "python")


def _add_tyres(build: BuildContext) -> None:
    builder, plant, systems = build.builder, build.plant, build.systems
    tyres = builder.AddSystem(_make_tyres(build))
    builder.Connect(plant.get_state_output_port(), tyres.get_plant_state_input_port())
    builder.Connect(
        systems["powertrain"].get_output_port(), tyres.get_wheel_torque_commands_input_port()
    )
    # Actuation order of the scooter instance follows the actuators' declaration order.
    scooter = plant.GetModelInstanceByName("scooter")
    actuator_joints = [
        plant.get_joint_actuator(index).joint().name()
        for index in plant.GetJointActuatorIndices(scooter)
    ]
    if actuator_joints != [f"{wheel}_wheel_spin" for wheel in WHEELS]:
        raise RuntimeError(f"unexpected scooter actuators {actuator_joints}")
    systems["tyres"] = tyres  # effects' spatial-force hooks may read the tyre forces
    implementation = build.config.numerics.tyre_implementation
    if implementation == "python_spatial":  # the old path: spatial forces, actuation input
        forces = [tyres.get_spatial_forces_output_port()]
        axle_torques = tyres.get_axle_torques_output_port()
    else:
        forces = []
        systems["generalized_forces"].append(tyres.get_generalized_forces_output_port())
        if implementation == "symbolic":
            axle_torques = tyres.get_axle_torques_output_port()
        else:  # python: the axle torques are in its generalized forces
            zero = builder.AddSystem(ConstantVectorSource(np.zeros(len(WHEELS))))
            zero.set_name("scooter_actuation_zero")
            axle_torques = zero.get_output_port()
    for effect, values in systems["effects"]:
        forces += effect.spatial_forces(build, values)
    if len(forces) == 1:
        builder.Connect(forces[0], plant.get_applied_spatial_force_input_port())
    elif forces:
        mux = builder.AddSystem(ExternallyAppliedSpatialForceMultiplexer(len(forces)))
        mux.set_name("spatial_force_mux")
        for number, port in enumerate(forces):
            builder.Connect(port, mux.get_input_port(number))
        builder.Connect(mux.get_output_port(), plant.get_applied_spatial_force_input_port())
    builder.Connect(axle_torques, plant.get_actuation_input_port(scooter))


def _connect_generalized_forces(builder, plant, systems) -> None:
    """Sum the ports in ``systems["generalized_forces"]`` into the plant's applied generalized
    force input (one port: connected directly; none: the input stays unconnected)."""
    ports = systems["generalized_forces"]
    if len(ports) == 1:
        builder.Connect(ports[0], plant.get_applied_generalized_force_input_port())
    elif ports:
        adder = builder.AddSystem(Adder(len(ports), plant.num_velocities()))
        adder.set_name("generalized_force_adder")
        for number, port in enumerate(ports):
            builder.Connect(port, adder.get_input_port(number))
        builder.Connect(adder.get_output_port(), plant.get_applied_generalized_force_input_port())


def _add_sensors(builder, plant, systems) -> None:
    deck = plant.GetBodyByName("deck")
    X_DS = plant.GetFrameByName("ahrs").GetFixedPoseInBodyFrame()
    accelerometer = builder.AddSystem(
        Accelerometer(deck, X_DS, plant.gravity_field().gravity_vector())
    )
    accelerometer.set_name("deck_accelerometer")
    builder.Connect(plant.get_body_poses_output_port(), accelerometer.get_input_port(0))
    builder.Connect(
        plant.get_body_spatial_velocities_output_port(), accelerometer.get_input_port(1)
    )
    builder.Connect(
        plant.get_body_spatial_accelerations_output_port(), accelerometer.get_input_port(2)
    )
    systems["deck_accelerometer"] = accelerometer


def _add_loggers(builder, plant, config, systems) -> dict:
    period = config.numerics.log_period_s
    loggers = {
        "commands": LogVectorOutput(systems["driver"].get_output_port(), builder, period),
        "state": LogVectorOutput(plant.get_state_output_port(), builder, period),
        "deck_accelerometer": LogVectorOutput(
            systems["deck_accelerometer"].get_output_port(0), builder, period
        ),
    }
    loggers["tyres"] = LogVectorOutput(
        systems["tyres"].get_tyre_forces_output_port(), builder, period
    )
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    return loggers
