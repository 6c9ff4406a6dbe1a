"""Run a maneuver: a :class:`SimulationConfig` in, a pandas DataFrame with SI columns out.

Columns: one row per sensor sample, ``numerics.log_period_s`` apart; their names, units and
meanings are :mod:`scooter_drake.schema`'s table.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
from pydrake.systems.analysis import Simulator

from scooter_drake.config import SimulationConfig
from scooter_drake.diagram import WHEELS, MakeScooterDiagram, ScooterDiagram
from scooter_drake.systems.tyre import TYRE_FORCE_FIELDS


class SimulationDivergedError(RuntimeError):
    """The simulation produced a non-finite or physically impossible state."""


# Bounds beyond which the state is called diverged (quantity name -> (index getter, bound)).
_DECK_SPEED_BOUND_MPS = 30.0
_WHEEL_SPIN_BOUND_RADPS = 500.0
_DECK_PITCH_BOUND_RAD = 1.0


def set_initial_state(built: ScooterDiagram, context) -> None:
    """Scooter at rest on the road with the tyres at their static deflection (estimate)."""
    plant = built.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    total_mass = plant.CalcTotalMass(plant_context)
    static_deflection = total_mass * built.config.gravity_mps2 / (2 * built.tyre.VERTICAL_STIFFNESS)
    hub_below_deck = (
        -plant.GetJointByName("rear_wheel_spin")
        .frame_on_parent()
        .GetFixedPoseInBodyFrame()
        .translation()[2]
    )
    z0 = built.tyre.UNLOADED_RADIUS + hub_below_deck - static_deflection
    plant.GetJointByName("deck_z").set_translation(plant_context, z0)
    if built.config.model.rider == "anatomical":
        from scooter_drake.rider import set_rider_initial_state

        set_rider_initial_state(built, context)


def _check_tyres(built: ScooterDiagram, context) -> None:
    """The C++ tyres' Newton monitor (systems/tyre_symbolic.py): a wheel step that did not meet
    the Newton tolerance within the unrolled stages is wrong, so the run stops."""
    newton_failures = getattr(built.systems.get("tyres"), "newton_failures", None)
    failures = newton_failures(context) if newton_failures is not None else []
    if failures:
        wheel, steps, first = min(failures, key=lambda failure: failure[2])
        raise SimulationDivergedError(
            f"simulation stopped near t = {context.get_time():.3f} s: the {wheel} wheel's "
            f"spin step did not converge within the C++ tyres' "
            f"{built.systems['tyres'].newton_iterations} Newton stages at t = {first:.4f} s "
            f"({steps} such plant steps since the last check; wheels affected: "
            f"{', '.join(f[0] for f in failures)}): its result would be wrong; use "
            "numerics.tyre_implementation = 'python' for this run"
        )


def _check_state(built: ScooterDiagram, context) -> None:
    _check_tyres(built, context)
    plant = built.plant
    state = plant.GetMyContextFromRoot(context)
    x = plant.GetPositionsAndVelocities(state)
    time = context.get_time()
    if not np.all(np.isfinite(x)):
        bad = int(np.flatnonzero(~np.isfinite(x))[0])
        name = plant.GetStateNames(False)[bad]
        raise SimulationDivergedError(
            f"simulation diverged at t = {time:.3f} s: state {name} = {x[bad]}"
        )
    idx = built.indices
    checks = [
        ("deck forward speed [m/s]", x[idx.velocity(idx.deck_x)], _DECK_SPEED_BOUND_MPS),
        ("deck pitch [rad]", x[idx.deck_pitch], _DECK_PITCH_BOUND_RAD),
        ("front wheel spin [rad/s]", x[idx.velocity(idx.front_spin)], _WHEEL_SPIN_BOUND_RADPS),
        ("rear wheel spin [rad/s]", x[idx.velocity(idx.rear_spin)], _WHEEL_SPIN_BOUND_RADPS),
    ]
    for quantity, value, bound in checks:
        if abs(value) > bound:
            raise SimulationDivergedError(
                f"simulation diverged at t = {time:.3f} s: {quantity} = {value:.4g} "
                f"exceeds the bound {bound}"
            )


def run(
    built: ScooterDiagram,
    context,
    end_time_s: float,
    *,
    realtime_rate: float = 0.0,
    on_chunk=None,
    stops=(),
    on_stop=None,
) -> None:
    """Advance ``context`` to ``end_time_s`` in chunks, checking for divergence after each
    (and calling ``on_chunk(context)`` then, when given); also stopping at each of ``stops``
    [s] to call ``on_stop(context)`` (the diagram is discrete: where it stops changes nothing).

    With a Meshcat visualizer in the diagram the run is recorded, so that it can be replayed in
    the browser or saved as HTML (``meshcat.StaticHtml()``).
    """
    simulator = Simulator(built.diagram, context)
    simulator.set_target_realtime_rate(realtime_rate)
    visualizer = built.systems.get("meshcat_visualizer")
    if visualizer is not None:
        visualizer.StartRecording(set_transforms_while_recording=True)
    simulator.Initialize()
    chunk = built.config.numerics.divergence_check_s
    pending = sorted(t for t in stops if t < end_time_s - 1e-12)
    while context.get_time() < end_time_s - 1e-12:
        target = min(context.get_time() + chunk, end_time_s, *pending[:1])
        try:
            simulator.AdvanceTo(target)
        except RuntimeError as err:
            if isinstance(err, SimulationDivergedError):
                raise
            raise SimulationDivergedError(
                f"simulation failed near t = {context.get_time():.3f} s: {err}"
            ) from err
        _check_state(built, context)
        if on_chunk is not None:
            on_chunk(context)
        if pending and context.get_time() >= pending[0] - 1e-12:
            pending.pop(0)
            on_stop(context)
    if visualizer is not None:
        visualizer.StopRecording()
        visualizer.PublishRecording()


def to_dataframe(built: ScooterDiagram, context, *, measure: bool = True) -> pd.DataFrame:
    """Collect the loggers of ``built`` into the documented SI-column DataFrame (``measure``:
    with the effects' sensor hooks applied, :func:`measured`)."""

    def log(name):
        return built.loggers[name].FindLog(context)

    idx = built.indices
    state = log("state")
    x = state.data()
    columns = {
        "time_s": state.sample_times(),
        "throttle": log("commands").data()[0],
        "brake": log("commands").data()[1],
        "speed_mps": x[idx.velocity(idx.deck_x)],
        "x_deck_m": x[idx.deck_x],
        "z_deck_m": x[idx.deck_z],
        "pitch_deck_rad": x[idx.deck_pitch],
        "omega_front_radps": x[idx.velocity(idx.front_spin)],
        "omega_rear_radps": x[idx.velocity(idx.rear_spin)],
        "ax_deck_mps2": log("deck_accelerometer").data()[0],
        "az_deck_mps2": log("deck_accelerometer").data()[2],
    }
    tyres = log("tyres").data()
    fields = len(TYRE_FORCE_FIELDS)
    for number, wheel in enumerate(WHEELS):
        columns[f"fx_{wheel}_N"] = tyres[fields * number + 0]
        columns[f"fz_{wheel}_N"] = tyres[fields * number + 1]
        columns[f"slip_{wheel}"] = tyres[fields * number + 2]
    for name in built.loggers:
        if name.startswith("gyro_"):
            gyro = log(name).data()
            for axis, row in zip("xyz", gyro, strict=True):
                columns[f"{name}_{axis}_radps"] = row
    lengths = {name: len(values) for name, values in columns.items()}
    n = min(lengths.values())
    frame = pd.DataFrame(
        {name: np.asarray(values[:n], dtype=float) for name, values in columns.items()}
    )
    return measured(frame, built) if measure else frame


def measured(frame: pd.DataFrame, built: ScooterDiagram) -> pd.DataFrame:
    """``frame`` (the loggers' values) as the sensors of ``built``'s effects report it."""
    for effect, values in built.systems.get("effects", ()):
        frame = effect.measure(frame, values, built.config)
    frame.attrs["t_brake_s"] = built.config.maneuver.t_brake_s
    frame.attrs["time_step_s"] = built.config.numerics.time_step_s
    return frame


def simulate(
    config: SimulationConfig | None = None,
    *,
    meshcat=None,
    extra_systems=(),
    realtime_rate: float = 0.0,
) -> pd.DataFrame:
    """Simulate the maneuver of ``config`` (default: heavy braking) and return the DataFrame.

    ``extra_systems``: hooks that add components to the diagram (see ``diagram.ExtraSystems``),
    e.g. physical effects of a virtual test rig's truth model.
    """
    config = config or SimulationConfig()
    built = MakeScooterDiagram(config, meshcat=meshcat, extra_systems=tuple(extra_systems))
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    run(built, context, config.maneuver.duration_s, realtime_rate=realtime_rate)
    return _checked_end(to_dataframe(built, context), config)


def _checked_end(frame: pd.DataFrame, config: SimulationConfig) -> pd.DataFrame:
    """``frame``, if its log reaches the end of the maneuver (else the run diverged)."""
    if not math.isclose(
        frame["time_s"].iloc[-1],
        config.maneuver.duration_s,
        abs_tol=config.numerics.log_period_s * 1.01,
    ):
        raise SimulationDivergedError(
            f"log ends at {frame['time_s'].iloc[-1]} s, expected {config.maneuver.duration_s} s"
        )
    return frame


@dataclasses.dataclass
class CheckpointedRun:
    """A run from rest whose state was saved at every divergence check
    (``numerics.divergence_check_s``), so that the run of a config that differs from it only
    in what acts after some time restarts there (:meth:`rerun`) instead of from rest."""

    frame: pd.DataFrame  # as simulate() returns it
    raw: pd.DataFrame  # the loggers' values, before the effects' sensor hooks
    checkpoints: list  # (time [s], discrete state groups) at every divergence check

    def rerun(self, config: SimulationConfig, same_until_s: float) -> pd.DataFrame:
        """The frame of ``config``, a config whose run equals this one up to ``same_until_s``
        [s] (the caller knows: e.g. another motor cut-off, before the speed reaches either
        fade), simulated from the last checkpoint before then, this run's samples before it
        kept: the same frame as ``simulate(config)`` (``tests/test_simulate.py``)."""
        earlier = [c for c in self.checkpoints if c[0] < same_until_s]
        if not earlier:
            return simulate(config)
        time_s, groups = earlier[-1]
        built = MakeScooterDiagram(config)
        saved = SavedState(time_s, groups, config_key="")  # restored as simulate_from does
        after = simulate_from(config, saved, strict=False, built=built, measure=False)
        # The sample at the restart is this run's: a restarted discrete plant reports another
        # acceleration there (see simulate_from), while its state, hence every later sample, is
        # the same.
        before = self.raw[self.raw["time_s"] <= time_s + 1e-9]
        after = after[after["time_s"] > time_s + 1e-9]
        frame = pd.concat([before, after], ignore_index=True)
        return _checked_end(measured(frame, built), config)


def simulate_checkpointed(config: SimulationConfig) -> CheckpointedRun:
    """:func:`simulate` (no visualizer, no hooks), keeping the states for a :meth:`rerun`."""
    built = MakeScooterDiagram(config)
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    checkpoints = []

    def keep(context) -> None:
        checkpoints.append((context.get_time(), _discrete_groups(context)))

    run(built, context, config.maneuver.duration_s, on_chunk=keep)
    raw = to_dataframe(built, context, measure=False)
    frame = _checked_end(measured(raw.copy(), built), config)
    return CheckpointedRun(frame, raw, checkpoints)


@dataclasses.dataclass
class SavedState:
    """A picklable snapshot of a simulation: time and every discrete state group of the diagram.

    Drake diagrams do not pickle; this does, so worker processes can restart from it.
    """

    time_s: float
    discrete_state: list  # one numpy array per discrete state group of the diagram context
    config_key: str  # pre-braking part of the config it was made with (see cruise_key)
    plant_state: np.ndarray | None = None  # the plant's [q; v] alone
    # discrete state groups by (named) leaf system: restores a diagram that gained systems
    by_system: dict | None = None


def _leaf_systems(diagram):
    """(name, system) of every leaf system of ``diagram``, nested diagrams flattened."""
    from pydrake.systems.framework import Diagram

    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            yield from _leaf_systems(system)
        else:
            yield system.get_name(), system


def _groups_by_system(diagram, context) -> dict:
    out = {}
    for name, system in _leaf_systems(diagram):
        sub = system.GetMyContextFromRoot(context)
        n = sub.num_discrete_state_groups()
        if n:
            out[name] = [np.array(sub.get_discrete_state(i).value(), copy=True) for i in range(n)]
    return out


def cruise_key(config: SimulationConfig) -> str:
    """The config with the braking-only fields neutralised: equal keys give equal cruise states."""
    from scooter_drake.config import results_key

    neutral = dataclasses.replace(
        config, maneuver=dataclasses.replace(config.maneuver, braking_level=0.0, braking_s=1.0)
    )
    return results_key(neutral)


def _discrete_groups(context) -> list:
    """Copies of every discrete state group of ``context``."""
    return [
        np.array(context.get_discrete_state(i).value(), copy=True)
        for i in range(context.num_discrete_state_groups())
    ]


def save_state(built: ScooterDiagram, context, config: SimulationConfig) -> SavedState:
    """Snapshot ``context`` of ``built``."""
    groups = _discrete_groups(context)
    plant_context = built.plant.GetMyContextFromRoot(context)
    plant_state = np.array(built.plant.GetPositionsAndVelocities(plant_context), copy=True)
    by_system = _groups_by_system(built.diagram, context)
    return SavedState(context.get_time(), groups, cruise_key(config), plant_state, by_system)


def simulate_to(config: SimulationConfig, time_s: float, *, extra_systems=()) -> SavedState:
    """Simulate from rest to ``time_s`` and return the state there (no DataFrame)."""
    built = MakeScooterDiagram(config, extra_systems=tuple(extra_systems))
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    run(built, context, time_s)
    return save_state(built, context, config)


def cruise_state(config: SimulationConfig, *, lead_s: float = 0.5, extra_systems=()) -> SavedState:
    """The settled cruise ``lead_s`` before braking onset, for restarting braking runs from."""
    return simulate_to(config, config.maneuver.t_brake_s - lead_s, extra_systems=extra_systems)


def cruise_states(config: SimulationConfig, leads_s, *, extra_systems=()) -> dict:
    """{lead [s]: :func:`cruise_state` at that lead} from one simulation from rest (stopped at
    each lead on the way: the states of one run from rest to each, bit for bit, as the diagram
    is discrete; tests/test_shared_simulations.py)."""
    leads = sorted({float(lead) for lead in leads_s}, reverse=True)  # the earliest first
    t_b = config.maneuver.t_brake_s
    built = MakeScooterDiagram(config, extra_systems=tuple(extra_systems))
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    saved = []
    stops = [t_b - lead for lead in leads[:-1]]
    run(built, context, t_b - leads[-1], stops=stops,
        on_stop=lambda c: saved.append(save_state(built, c, config)))  # fmt: skip
    saved.append(save_state(built, context, config))
    return dict(zip(leads, saved, strict=True))


def simulate_from(
    config: SimulationConfig,
    saved: SavedState,
    *,
    end_time_s: float | None = None,
    extra_systems=(),
    meshcat=None,
    strict: bool = True,
    built: ScooterDiagram | None = None,
    measure: bool = True,
) -> pd.DataFrame:
    """Continue from ``saved`` to ``end_time_s`` (default: end of the maneuver).

    ``built``: a diagram of ``config`` to simulate on instead of building one (a new context is
    created on it; e.g. ``diagram.with_rider_gains`` in a tuning). ``measure``: the effects'
    sensor hooks applied (:func:`to_dataframe`).

    ``config`` may differ from the one the state was made with only in what acts after the
    snapshot (braking level, braking duration); otherwise the restart would silently mix two
    models, so a different cruise key raises ValueError (``strict=False`` skips the check, e.g.
    to continue one cruise state at several time steps). The DataFrame starts at the snapshot;
    its first sample's accelerometer reading is not that of a run that went on through the
    snapshot (measured: 0.85 m/s^2 apart in an acceleration; the plant's state, hence every
    later sample, is the same).
    """
    if strict and cruise_key(config) != saved.config_key:
        raise ValueError(
            "saved state was made with a different pre-braking configuration: recompute it "
            "with cruise_state(config)"
        )
    if built is None:
        built = MakeScooterDiagram(config, meshcat=meshcat, extra_systems=tuple(extra_systems))
    context = built.diagram.CreateDefaultContext()
    context.SetTime(saved.time_s)
    same_layout = len(saved.discrete_state) == context.num_discrete_state_groups() and all(
        context.get_discrete_state(i).size() == len(values)
        for i, values in enumerate(saved.discrete_state)
    )
    if same_layout:
        for i, values in enumerate(saved.discrete_state):
            context.get_mutable_discrete_state(i).SetFromVector(values)
    elif saved.by_system is not None:
        # The diagram's state differs from the one saved (an effect added a delay line or a
        # filter, or a delay line of another length): restore every system saved under its name
        # whose state has the saved sizes (plant, tyres, ...) and leave the others at their
        # defaults, their steady values in the cruise (zero brake command, posture deviation,
        # lag).
        for name, system in _leaf_systems(built.diagram):
            groups = saved.by_system.get(name)
            sub = system.GetMyMutableContextFromRoot(context)
            if groups is None or len(groups) != sub.num_discrete_state_groups():
                continue
            if all(sub.get_discrete_state(i).size() == len(g) for i, g in enumerate(groups)):
                for i, values in enumerate(groups):
                    sub.get_mutable_discrete_state(i).SetFromVector(values)
    elif saved.plant_state is not None:
        plant_context = built.plant.GetMyMutableContextFromRoot(context)
        built.plant.SetPositionsAndVelocities(plant_context, saved.plant_state)
    else:
        raise ValueError("saved state does not match this diagram's discrete state groups")
    end = config.maneuver.duration_s if end_time_s is None else end_time_s
    run(built, context, end)
    return to_dataframe(built, context, measure=measure)
