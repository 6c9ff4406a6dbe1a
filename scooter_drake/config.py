"""Parameter sets of a simulation, as dataclasses loaded from YAML.

One :class:`SimulationConfig` describes a whole run: model files, the maneuver, the powertrain and
the numerics. Every field has a default, so ``SimulationConfig()`` is the paper's heavy braking
maneuver with the lumped rider; a YAML file overrides any subset of fields
(:func:`scooter_drake.yaml_io.load_typed`: duplicated keys, syntax errors, unknown fields
and wrong types are refused with the file, line or field named). Files named
``package://scooter_drake/NAME`` are resolved in the installed model folder (the top-level
``sdf/`` of the source tree).
"""

import dataclasses
import math
from importlib import resources
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed

from scooter_drake.systems.driver import ManeuverParams
from scooter_drake.systems.powertrain import PowertrainParams
from scooter_drake.yaml_io import YamlError, load_typed

PACKAGE_NAME = "scooter_drake"
PACKAGE_PREFIX = f"package://{PACKAGE_NAME}/"


def model_directory() -> Path:
    """Folder of the installed SDFormat models, tyre files and parameter sets.

    After ``pip install`` it is the package-data sub-package ``scooter_drake.sdf``; in a source
    checkout used without installing, the top-level ``sdf/`` folder beside the package.
    """
    try:
        return Path(str(resources.files("scooter_drake.sdf")))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent / "sdf"


def resolve_model_path(name: str) -> Path:
    """Absolute path of ``package://scooter_drake/NAME`` or of a plain file path."""
    if name.startswith(PACKAGE_PREFIX):
        path = model_directory() / name[len(PACKAGE_PREFIX) :]
    else:
        path = Path(name).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"model file {name!r} not found (looked at {path})")
    return path


# The rider DoFs whose PD gains the paper tunes (Table 6), applied to both sides.
TUNED_RIDER_DOFS = (
    "ankle_flexion",
    "knee_flexion",
    "hip_flexion",
    "shoulder_flexion",
    "shoulder_abduction",
    "shoulder_rotation",
)

# DoFs of the lumbar variant sdf/rider_lumbar.sdf only (effect lumbar_compliance); their gains
# may be given in rider_gains as well.
LUMBAR_DOFS = ("lumbar_flexion",)

# Every rider DoF, side-less (sdf/rider.sdf joints without the right_/left_ prefix; the last,
# lumbar_flexion, exists only in the variant sdf/rider_lumbar.sdf).
RIDER_DOFS = (
    "neck_flexion",
    "neck_lateral_flexion",
    "neck_rotation",
    "hip_flexion",
    "hip_abduction",
    "hip_rotation",
    "knee_flexion",
    "ankle_flexion",
    "ankle_abduction",
    "ankle_rotation",
    "shoulder_flexion",
    "shoulder_abduction",
    "shoulder_rotation",
    "elbow_flexion",
    "elbow_rotation",
    "wrist_deviation",
    "wrist_flexion",
    *LUMBAR_DOFS,
)


def default_rider_gains() -> dict[str, list[float]]:
    """Table 6 gains [kp N m/rad, kd N m s/rad] of the tuned DoFs (sdf/rider_params.yaml)."""
    from scooter_drake.models.rider_geometry import load_rider_params

    params = load_rider_params(model_directory() / "rider_params.yaml")
    return {
        dof: [params.gains[f"right_{dof}"].kp, params.gains[f"right_{dof}"].kd]
        for dof in TUNED_RIDER_DOFS
    }


@dataclasses.dataclass
class ModelConfig:
    """Which model files make up the scooter and rider."""

    scooter_sdf: str = PACKAGE_PREFIX + "scooter.sdf"
    tyre_file: str = PACKAGE_PREFIX + "scooter_tyre.tir"
    rider: str = "lumped"  # "lumped": one rigid body welded to the deck; "anatomical": 37 DoF
    lumped_rider_sdf: str = PACKAGE_PREFIX + "rider_lumped.sdf"
    # Lumped rider's centre of mass in the deck frame D [m]: where the anatomical rider's
    # whole-body CoM is in the Table 5 posture (scooter_drake.rider.rider_com_in_deck()).
    lumped_rider_com_in_deck_m: list[float] = dataclasses.field(
        default_factory=lambda: [-0.065, 0.0, 1.003]
    )

    # Anatomical rider (scooter_drake/rider.py, scooter_drake/rider.py).
    rider_sdf: str = PACKAGE_PREFIX + "rider.sdf"
    rider_params: str = PACKAGE_PREFIX + "rider_params.yaml"  # Table 5 posture, Table 6 gains
    rider_contact: str = "point"  # foot-deck contact: "point" (sole spheres) or "hydroelastic"
    rider_foot_friction: float = 0.9  # Coulomb coefficient, shoe on deck grip tape
    rider_pd: str = "implicit"  # PD term D: "implicit" (SAP PD actuators) or "explicit"
    # Extra stiffness added to the PD gains (kd += 0.1 s x it) [N m/rad]; 0, 0 = the paper's
    # gains, which cannot hold the rider through acceleration and braking (scooter_drake/rider.py).
    rider_extra_stiffness_Nm_per_rad: float = 200.0  # ankle, knee and hip flexion
    rider_arm_extra_stiffness_Nm_per_rad: float = 250.0  # every shoulder, elbow and wrist DoF
    # Damping added with the extra stiffness, as a time scale: d_extra = k_extra * this [s].
    rider_extra_damping_s: float = 0.015
    # Per-DoF overrides of the two group values above, both sides alike: {dof: k_extra}, dof a
    # side-less rider DoF name (RIDER_DOFS, e.g. "hip_flexion"); the value replaces the group's
    # extra stiffness on that DoF (any DoF, also one outside the groups). Empty = group values.
    rider_extra_stiffness_by_joint_Nm_per_rad: dict[str, float] = dataclasses.field(
        default_factory=dict
    )
    # Per-DoF overrides of rider_extra_damping_s: {dof: time scale [s]}; empty = the one value.
    rider_extra_damping_by_joint_s: dict[str, float] = dataclasses.field(default_factory=dict)
    # PD gains of the DoFs the paper tunes, both sides: {dof: [kp N m/rad, kd N m s/rad]};
    # default Table 6. These are the tuning's decision variables (paths
    # model.rider_gains.<dof>.0 for kp and .1 for kd); the extra stiffness above adds to them.
    # Also accepts lumbar_flexion (LUMBAR_DOFS), for the lumbar variant of the rider.
    rider_gains: dict[str, list[float]] = dataclasses.field(default_factory=default_rider_gains)

    def __post_init__(self):
        if self.rider not in ("lumped", "anatomical"):
            raise ValueError(f"model rider = {self.rider!r}: expected 'lumped' or 'anatomical'")
        if self.rider_contact not in ("point", "hydroelastic"):
            raise ValueError(
                f"model rider_contact = {self.rider_contact!r}: expected 'point' or 'hydroelastic'"
            )
        for dof, pair in self.rider_gains.items():
            if dof not in TUNED_RIDER_DOFS + LUMBAR_DOFS:
                raise ValueError(
                    f"model rider_gains: unknown DoF {dof!r}; expected one of "
                    f"{TUNED_RIDER_DOFS + LUMBAR_DOFS}"
                )
            if len(pair) != 2 or not all(math.isfinite(v) and v >= 0 for v in pair):
                raise ValueError(f"model rider_gains.{dof} = {pair!r}: expected [kp >= 0, kd >= 0]")
        for field, mapping in (
            (
                "rider_extra_stiffness_by_joint_Nm_per_rad",
                self.rider_extra_stiffness_by_joint_Nm_per_rad,
            ),
            ("rider_extra_damping_by_joint_s", self.rider_extra_damping_by_joint_s),
        ):
            for dof, value in mapping.items():
                if dof not in RIDER_DOFS:
                    raise ValueError(
                        f"model {field}: unknown DoF {dof!r}; expected one of {RIDER_DOFS}"
                    )
                if not (math.isfinite(value) and value >= 0):
                    raise ValueError(f"model {field}.{dof} = {value!r}: expected a value >= 0")
        if self.rider_pd not in ("implicit", "explicit"):
            raise ValueError(
                f"model rider_pd = {self.rider_pd!r}: expected 'implicit' or 'explicit'"
            )
        self._check_numbers()

    def _check_numbers(self) -> None:
        """The rider's scalar parameters are finite and >= 0; the lumped CoM is 3 numbers."""
        for name in (
            "rider_foot_friction",
            "rider_extra_stiffness_Nm_per_rad",
            "rider_arm_extra_stiffness_Nm_per_rad",
            "rider_extra_damping_s",
        ):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value >= 0):
                raise ValueError(f"model {name} = {value!r}: expected a number >= 0")
        com = self.lumped_rider_com_in_deck_m
        if len(com) != 3 or not all(_is_number(v) and math.isfinite(v) for v in com):
            raise ValueError(
                f"model lumped_rider_com_in_deck_m = {com!r}: expected [x, y, z] in metres"
            )


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


# Ranges of the numerics [s] (beyond them a run would take hours or fill the memory).
NUMERICS_RANGES = {
    "time_step_s": (1e-5, 0.05),
    "log_period_s": (1e-4, 10.0),
    "divergence_check_s": (1e-3, 100.0),
}
MAX_MANEUVER_S = 3600.0  # standstill + acceleration + braking
MAX_STATIC_TERM_PERIOD_S = 0.1  # longest hold of the rider's static term S [s]


@dataclasses.dataclass
class NumericsConfig:
    """Time stepping and logging."""

    time_step_s: float = 0.002  # plant (and tyre) time step
    log_period_s: float = 0.005  # sensor rate of the output DataFrame (200 Hz, as the paper)
    divergence_check_s: float = 0.25  # state checked for finite, bounded values this often
    # Drake's discrete contact solver with the anatomical rider (hand loops need one of these):
    # "sap", "similar" or "lagged" (DiscreteContactApproximation).
    contact_approximation: str = "sap"
    # The tyre system: "python" (systems/tyre.py, a Python LeafSystem; its road forces and
    # axle torques reach the plant as one generalized-force vector, one Python output a step),
    # "python_spatial" (the same system, the old path: spatial forces at the contact points and
    # the axle torques through the actuation input, two Python outputs a step) or "symbolic"
    # (systems/tyre_symbolic.py, the same model as Drake C++ systems, no Python per step).
    tyre_implementation: str = "python"
    # Anatomical rider's static term S (scooter_drake/systems/joint_control.py): 0 = computed at
    # every plant step (Python, direct feed-through); > 0 = computed every this many seconds
    # (rounded to whole plant steps, at most MAX_STATIC_TERM_PERIOD_S), held by a Drake
    # ZeroOrderHold with its posture slope in between. 0.1 s moves the paper's peaks by at most
    # 0.03 % and no Eq. 4-9 total (experiments/static_term_rate.py, docs/results/benchmarks.md).
    static_term_period_s: float = 0.1
    # Work shared between the runs of a study, each proven equal to a fresh run to the last bit
    # (issue 17): a tuning of rider gains simulates every evaluation on one built diagram per
    # braking case, given the new gains (diagram.with_rider_gains, tests/test_diagram_reuse.py);
    # the diagnosis' second run of a record (its motor cut-off rematched to the run's cruise
    # speed) restarts from the first run's last checkpoint before the two part
    # (simulate.CheckpointedRun, tests/test_simulate.py). False: each run from scratch (the
    # old path).
    reuse_between_runs: bool = True

    def __post_init__(self):
        for name in ("time_step_s", "log_period_s", "divergence_check_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"numerics {name} = {value!r} s: must be > 0")
        for name, (low, high) in NUMERICS_RANGES.items():
            value = getattr(self, name)
            if not low <= value <= high:
                raise ValueError(f"numerics {name} = {value!r} s: must be in [{low}, {high}] s")
        if self.contact_approximation not in ("sap", "similar", "lagged"):
            raise ValueError(
                f"numerics contact_approximation = {self.contact_approximation!r}: expected "
                "sap, similar or lagged"
            )
        if self.tyre_implementation not in ("python", "python_spatial", "symbolic"):
            raise ValueError(
                f"numerics tyre_implementation = {self.tyre_implementation!r}: expected python, "
                "python_spatial or symbolic"
            )
        self._check_static_term_period()

    def _check_static_term_period(self) -> None:
        period, step = self.static_term_period_s, self.time_step_s
        if not (_is_number(period) and 0.0 <= period <= MAX_STATIC_TERM_PERIOD_S):
            raise ValueError(
                f"numerics static_term_period_s = {period!r} s: must be in "
                f"[0, {MAX_STATIC_TERM_PERIOD_S}] s (0 = every step)"
            )
        if 0.0 < period < step:
            raise ValueError(
                f"numerics static_term_period_s = {period!r} s: must be 0 or at least "
                f"time_step_s = {step!r} s"
            )

    def static_term_hold_s(self) -> float:
        """The hold period of S actually used [s]: ``static_term_period_s`` rounded to a whole
        number of plant steps (0: S at every step)."""
        if self.static_term_period_s == 0.0:
            return 0.0
        return max(round(self.static_term_period_s / self.time_step_s), 1) * self.time_step_s


def default_powertrain() -> PowertrainParams:
    """The documented powertrain parameter set, ``sdf/powertrain.yaml``."""
    return load_typed(PowertrainParams, model_directory() / "powertrain.yaml")


@dataclasses.dataclass
class SimulationConfig:
    """Everything one simulation needs. Units in the nested dataclasses' field names."""

    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)
    maneuver: ManeuverParams = dataclasses.field(default_factory=ManeuverParams)
    powertrain: PowertrainParams = dataclasses.field(default_factory=default_powertrain)
    numerics: NumericsConfig = dataclasses.field(default_factory=NumericsConfig)
    gravity_mps2: float = 9.81
    # Physical effects added to the model (scooter_drake.effects): {effect: {parameter: value}}.
    effects: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        g = self.gravity_mps2
        if not (_is_number(g) and 0.0 < g <= 100.0):
            raise ValueError(f"gravity_mps2 = {g!r}: must be a number in (0, 100] m/s^2")
        m = self.maneuver
        total = m.standstill_s + m.acceleration_s + m.braking_s
        if not total <= MAX_MANEUVER_S:
            raise ValueError(
                f"maneuver: standstill_s + acceleration_s + braking_s = {total!r} s: at most "
                f"{MAX_MANEUVER_S:g} s"
            )


# The config fields that name model files (resolved by resolve_model_path).
MODEL_FILE_FIELDS = ("scooter_sdf", "tyre_file", "lumped_rider_sdf", "rider_sdf", "rider_params")


def check_model_files(config: SimulationConfig) -> None:
    """Every model file the config names exists (ValueError naming the field otherwise)."""
    for name in MODEL_FILE_FIELDS:
        value = getattr(config.model, name)
        try:
            resolve_model_path(value)
        except (FileNotFoundError, TypeError, ValueError) as err:
            raise ValueError(f"model.{name} = {value!r}: {err}") from None


def load_config(path: str | Path | None = None) -> SimulationConfig:
    """Read a :class:`SimulationConfig` from YAML; fields absent from the file keep defaults.

    The effects it names are checked where effects are known: by the builder, and at load
    time by :func:`scooter_drake.effects.load_checked_config` (what the CLI uses)."""
    if path is None:
        return SimulationConfig()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"simulation config {str(path)!r} not found")
    try:
        config = load_typed(SimulationConfig, path, defaults=SimulationConfig())
    except YamlError:
        raise
    except (RuntimeError, ValueError, TypeError, AssertionError) as err:
        raise ValueError(f"{path}: invalid simulation config: {err}") from None
    check_config(config, path)
    return config


def check_config(config: SimulationConfig, where) -> None:
    """Every field's checks, and the model files exist; ValueError starting with ``where``."""
    try:
        validate(config)
        check_model_files(config)
    except (ValueError, TypeError) as err:
        raise ValueError(f"{where}: invalid simulation config: {err}") from None


def validate(config) -> None:
    """Re-run every nested dataclass's checks (YAML loading sets fields after construction)."""
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if dataclasses.is_dataclass(value):
            validate(value)
    check = getattr(config, "__post_init__", None)
    if check is not None:
        check()


def dump_config(config: SimulationConfig) -> str:
    """YAML text of ``config`` (loadable by :func:`load_config`)."""
    return yaml_dump_typed(config)


def results_key(config: SimulationConfig) -> str:
    """:func:`dump_config` of ``config`` with the settings that change no result (only how
    much work is shared: ``numerics.reuse_between_runs``) at their defaults: the text that
    checkpoints, fingerprints and caches of results are keyed by, so that a log written with
    another such setting (or before it existed) still resumes."""
    neutral = dataclasses.replace(
        config, numerics=dataclasses.replace(config.numerics, reuse_between_runs=True)
    )
    return dump_config(neutral)
