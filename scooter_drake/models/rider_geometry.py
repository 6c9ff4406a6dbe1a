"""Rider data of Vella, Digo, Vigliani (Multibody Syst Dyn 2026), Appendix B, and helpers.

Everything numeric about the rider that comes from the paper lives here, with its table:

* ``SHAPES``: Table 4 (dimensions and locations of the bodies), paper's global frame in the
  neutral standing pose: x forward, y to the rider's left, z up.
* ``JOINT_CENTRES``: Table 4 (locations of the kinematic joints).
* ``JOINTS``: the 13 joints of section 2.2 as chains of 1-DoF revolutes (axis per DoF, in the
  neutral pose, where every link frame is parallel to the model frame).
* ``reference_posture()``: Table 5 from ``sdf/rider_params.yaml``, per joint name, in radians.
* ``load_rider_params()``: the YAML (posture + PD gains of Table 6 and documented defaults).
* ``grip_points_in_rider_frame()``: forward kinematics of the grips relative to the soles.

Conventions are explained in docs/rider-model.md.
"""

import copy
import functools
import importlib.resources
import math
import pathlib
from dataclasses import dataclass, field

import numpy as np

# --------------------------------------------------------------------------------------------
# Table 4 (Appendix B): bodies. Ellipsoid dimensions are semi-axes ("radii") along x, y, z of
# the global frame; box dimensions are full edge lengths (hand: length along the segment (z),
# breadth along x, thickness along y, see docs/rider-model.md); the neck row has two numbers
# and is read as a cylinder (radius 0.03, length 0.05, axis z).
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Shape:
    name: str  # geometry name inside its link
    link: str  # rigid segment (link) the geometry belongs to
    kind: str  # "ellipsoid" | "box" | "sphere" | "cylinder"
    dims: tuple[float, ...]  # ellipsoid/sphere: radii; box: edge lengths x y z; cylinder: r, L
    centre: tuple[float, float, float]  # model frame, neutral pose [m]
    table_row: str  # row of Table 4 it comes from

    def volume(self) -> float:
        d = self.dims
        if self.kind == "ellipsoid":
            return 4.0 / 3.0 * math.pi * d[0] * d[1] * d[2]
        if self.kind == "sphere":
            return 4.0 / 3.0 * math.pi * d[0] ** 3
        if self.kind == "box":
            return d[0] * d[1] * d[2]
        if self.kind == "cylinder":
            return math.pi * d[0] ** 2 * d[1]
        raise ValueError(self.kind)

    def unit_inertia_diag(self) -> tuple[float, float, float]:
        """Inertia about the shape's centre per unit mass, principal axes = model axes."""
        d = self.dims
        if self.kind == "ellipsoid":
            a, b, c = d
            return ((b * b + c * c) / 5, (a * a + c * c) / 5, (a * a + b * b) / 5)
        if self.kind == "sphere":
            r = d[0]
            return (0.4 * r * r,) * 3
        if self.kind == "box":
            a, b, c = d
            return ((b * b + c * c) / 12, (a * a + c * c) / 12, (a * a + b * b) / 12)
        if self.kind == "cylinder":
            r, h = d
            t = (3 * r * r + h * h) / 12
            return (t, t, r * r / 2)
        raise ValueError(self.kind)


SIDES = {"right": -1.0, "left": +1.0}  # sign of y


def _sided(side: str) -> float:
    return SIDES[side]


# Table 4 rows of the limbs, per side: (part, link, kind, dims, centre with |y|, row). The shape
# is named <side>_<part>_<kind> on the link <side>_<link>, from the row "Left/right <row>"; the
# centre's y is multiplied by the side's sign.
_LIMB_ROWS = (
    ("foot", "foot", "box", (0.28, 0.23, 0.07), (-0.20, 0.1, 0.02), "Foot"),
    # joint bodies: attached to the proximal segment (malleoli, femoral condyles,
    # humeral condyles, radius/ulna styloids belong to the proximal bones)
    ("ankle", "shank", "sphere", (0.01,), (-0.23, 0.1, 0.07), "ankle"),
    ("shank", "shank", "ellipsoid", (0.059, 0.059, 0.195), (-0.23, 0.1, 0.265), "lower leg"),
    ("knee", "thigh", "sphere", (0.06,), (-0.23, 0.1, 0.46), "knee"),
    ("thigh", "thigh", "ellipsoid", (0.088, 0.088, 0.23), (-0.23, 0.1, 0.69), "upper leg"),
    ("upper_arm", "upper_arm", "ellipsoid", (0.041, 0.041, 0.150), (-0.23, 0.215, 1.29), "arm"),
    ("elbow", "upper_arm", "sphere", (0.04,), (-0.23, 0.215, 1.14), "elbow"),
    ("forearm", "forearm", "ellipsoid", (0.045, 0.045, 0.130), (-0.23, 0.215, 1.01), "forearm"),
    ("wrist", "forearm", "sphere", (0.02,), (-0.23, 0.215, 0.88), "wrist"),
    # Table 4 hand 0.1 0.09 0.018: length 0.1 along z (wrist 0.88 -> 0.78, grip 0.77),
    # breadth 0.09 along x, thickness 0.018 along y (palm facing medially)
    ("hand", "hand", "box", (0.09, 0.018, 0.1), (-0.23, 0.215, 0.83), "hand"),
)
# Table 4 rows of head and trunk: (part, link, kind, dims, centre, row); named <part>_<kind>.
_AXIAL_ROWS = (
    ("head", "head", "ellipsoid", (0.093, 0.093, 0.125), (-0.23, 0.0, 1.655), "Head"),
    ("neck", "head", "cylinder", (0.03, 0.05), (-0.23, 0.0, 1.53), "Neck"),
    ("core", "trunk", "ellipsoid", (0.158, 0.158, 0.33), (-0.23, 0.0, 1.2), "Core"),
    ("chest", "trunk", "ellipsoid", (0.065, 0.170, 0.36), (-0.23, 0.0, 1.41), "Chest"),
    ("pelvis", "trunk", "ellipsoid", (0.1, 0.15, 0.33), (-0.23, 0.0, 0.87), "Pelvis"),
)


def _limb_shape(row: tuple, side: str, sy: float) -> Shape:
    """Shape of one ``_LIMB_ROWS`` row on one side (``sy``: sign of y of that side)."""
    part, link, kind, dims, (x, y, z), table_row = row
    name, row_name = f"{side}_{part}_{kind}", f"Left/right {table_row}"
    return Shape(name, f"{side}_{link}", kind, dims, (x, y * sy, z), row_name)


def _axial_shape(row: tuple) -> Shape:
    """Shape of one ``_AXIAL_ROWS`` row (head, neck and trunk bodies)."""
    part, link, kind, dims, centre, table_row = row
    return Shape(f"{part}_{kind}", link, kind, dims, centre, table_row)


def _build_shapes() -> list[Shape]:
    """Table 4 bodies: the limb rows of each side (right, then left), then head and trunk."""
    limbs = [_limb_shape(row, side, sy) for side, sy in SIDES.items() for row in _LIMB_ROWS]
    return limbs + [_axial_shape(row) for row in _AXIAL_ROWS]


SHAPES: list[Shape] = _build_shapes()

TOTAL_MASS_KG = 76.0  # real rider (issue "Anatomical rider"); the paper gives no number
PAPER_DENSITY = 930.0  # kg/m^3, Appendix B


def total_volume() -> float:
    return sum(sh.volume() for sh in SHAPES)


def density(total_mass: float = TOTAL_MASS_KG) -> float:
    """One homogeneous density giving ``total_mass`` [kg/m^3] (about 672)."""
    return total_mass / total_volume()


# --------------------------------------------------------------------------------------------
# Table 4: joint centres (model frame, neutral pose)
# --------------------------------------------------------------------------------------------


def joint_centre(name: str, side: str | None = None) -> np.ndarray:
    sy = _sided(side) if side else 0.0
    table = {
        "ankle": (-0.23, 0.1 * sy, 0.07),
        "knee": (-0.23, 0.1 * sy, 0.46),
        "hip": (-0.23, 0.1 * sy, 0.92),
        "neck": (-0.23, 0.0, 1.53),
        "shoulder": (-0.23, 0.215 * sy, 1.44),
        "elbow": (-0.23, 0.215 * sy, 1.14),
        "wrist": (-0.23, 0.215 * sy, 0.88),
        "grip": (-0.23, 0.190 * sy, 0.77),
    }
    return np.array(table[name], dtype=float)


# Origin of the trunk link frame (floating base): midpoint of the hip centres.
TRUNK_ORIGIN = np.array([-0.23, 0.0, 0.92])
# Sole of each foot: bottom face of the foot box (centre z 0.02, height 0.07 -> z = -0.015).
SOLE_Z = 0.02 - 0.07 / 2


def sole_centre(side: str) -> np.ndarray:
    return np.array([-0.20, 0.1 * _sided(side), SOLE_Z])


# --------------------------------------------------------------------------------------------
# Joints (section 2.2): gimbal joints (neck, shoulders, hips, ankles) as 3 revolutes in the
# intrinsic order x, y, z of Table 5 (flexion, abduction, rotation); universal joints (elbows,
# wrists) as 2 revolutes (q_x then q_y); knees as one revolute (q_x). Axes are given in the
# neutral pose. L = -y is the common sagittal axis: positive = the distal end of a downward
# segment swings forward (hip/shoulder flexion, ankle dorsiflexion, knee extension).
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Dof:
    name: str  # joint name in the SDF, e.g. right_hip_flexion
    axis: tuple[float, float, float]
    table5: str  # "q_x" | "q_y" | "q_z"
    meaning: str  # positive sense


@dataclass(frozen=True)
class JointSpec:
    name: str  # e.g. right_hip
    kind: str  # "gimbal" | "universal" | "revolute"
    parent: str
    child: str
    centre: tuple[float, float, float]
    dofs: tuple[Dof, ...]


def _centre(name: str, side: str | None = None) -> tuple[float, float, float]:
    """Table 4 joint centre as a tuple of floats (the form a JointSpec stores)."""
    return tuple(float(v) for v in joint_centre(name, side))


def _neck_joint() -> JointSpec:
    """The neck: gimbal between the trunk and the head."""
    return JointSpec(
        "neck",
        "gimbal",
        "trunk",
        "head",
        _centre("neck"),
        (
            Dof("neck_flexion", (0, 1, 0), "q_x", "head nods forward"),
            Dof("neck_lateral_flexion", (-1, 0, 0), "q_y", "head tilts to the left"),
            Dof("neck_rotation", (0, 0, 1), "q_z", "face turns to the left"),
        ),
    )


def _leg_joints(side: str, m: float) -> list[JointSpec]:
    """Hip and ankle (gimbals) and knee (revolute) of one side; ``m`` = +1 right, -1 left."""
    return [
        JointSpec(
            f"{side}_hip",
            "gimbal",
            "trunk",
            f"{side}_thigh",
            _centre("hip", side),
            (
                Dof(f"{side}_hip_flexion", (0, -1, 0), "q_x", "flexion (thigh forward)"),
                Dof(f"{side}_hip_abduction", (-m, 0, 0), "q_y", "abduction (thigh outward)"),
                Dof(f"{side}_hip_rotation", (0, 0, -m), "q_z", "external rotation"),
            ),
        ),
        JointSpec(
            f"{side}_knee",
            "revolute",
            f"{side}_thigh",
            f"{side}_shank",
            _centre("knee", side),
            (
                Dof(
                    f"{side}_knee_flexion",
                    (0, -1, 0),
                    "q_x",
                    "extension (shank forward); Table 5 -1 deg = 1 deg of flexion",
                ),
            ),
        ),
        JointSpec(
            f"{side}_ankle",
            "gimbal",
            f"{side}_shank",
            f"{side}_foot",
            _centre("ankle", side),
            (
                Dof(f"{side}_ankle_flexion", (0, -1, 0), "q_x", "dorsiflexion (toes up)"),
                Dof(f"{side}_ankle_abduction", (-m, 0, 0), "q_y", "eversion (sole turns outward)"),
                Dof(f"{side}_ankle_rotation", (0, 0, -m), "q_z", "external rotation (toes out)"),
            ),
        ),
    ]


def _arm_joints(side: str, m: float) -> list[JointSpec]:
    """Shoulder (gimbal), elbow and wrist (universals) of one side; ``m`` = +1 right, -1 left."""
    return [
        JointSpec(
            f"{side}_shoulder",
            "gimbal",
            "trunk",
            f"{side}_upper_arm",
            _centre("shoulder", side),
            (
                Dof(f"{side}_shoulder_flexion", (0, -1, 0), "q_x", "flexion (arm forward)"),
                Dof(f"{side}_shoulder_abduction", (-m, 0, 0), "q_y", "abduction (arm outward)"),
                Dof(
                    f"{side}_shoulder_rotation",
                    (0, 0, -m),
                    "q_z",
                    "external rotation; Table 5 -29.6 deg = 29.6 deg of internal rotation",
                ),
            ),
        ),
        JointSpec(
            f"{side}_elbow",
            "universal",
            f"{side}_upper_arm",
            f"{side}_forearm",
            _centre("elbow", side),
            (
                Dof(f"{side}_elbow_flexion", (0, -1, 0), "q_x", "flexion (forearm forward)"),
                Dof(
                    f"{side}_elbow_rotation",
                    (0, 0, m),
                    "q_y",
                    "pronation about the forearm axis (thumb inward, palm backward)",
                ),
            ),
        ),
        JointSpec(
            f"{side}_wrist",
            "universal",
            f"{side}_forearm",
            f"{side}_hand",
            _centre("wrist", side),
            (
                Dof(
                    f"{side}_wrist_deviation",
                    (0, -1, 0),
                    "q_x",
                    "radial deviation (hand swings forward in the neutral pose, palm medial)",
                ),
                Dof(
                    f"{side}_wrist_flexion",
                    (-m, 0, 0),
                    "q_y",
                    "extension (hand swings outward in the neutral pose, palm medial)",
                ),
            ),
        ),
    ]


def _joint_specs() -> list[JointSpec]:
    """The 13 joints of section 2.2: neck, then hip, knee, ankle, shoulder, elbow, wrist a side."""
    out = [_neck_joint()]
    for side, sy in SIDES.items():
        m = -sy  # +1 on the right: mirror the x and z axes so a value means the same motion
        out += _leg_joints(side, m) + _arm_joints(side, m)
    return out


JOINTS: list[JointSpec] = _joint_specs()

# --------------------------------------------------------------------------------------------
# Optional lumbar joint (not in the paper; sdf/rider_lumbar.sdf). The paper's trunk is one rigid
# segment from the hips to the neck. The variant splits it at the lumbar spine into a *pelvis*
# (the Table 4 pelvis ellipsoid, carrying the hips) and the upper *trunk* (core + chest, carrying
# neck and shoulders and the trunk gyroscope), joined by one sagittal revolute, lumbar_flexion.
# The joint centre is an assumption, not a Table 4 value: L4/L5, 0.10 m above the hip centres
# on the trunk's axis (about 6 % of stature above the hip joints in adult anthropometry). The
# upper trunk stays the floating base (lumbar parent = trunk, child = pelvis), so the placement
# and the hand loops are unchanged.
# --------------------------------------------------------------------------------------------

LUMBAR_CENTRE = (-0.23, 0.0, 1.02)
LUMBAR_SHAPES = ("pelvis_ellipsoid",)  # Table 4 shapes that move to the pelvis link


def _lumbar_joint_specs() -> list[JointSpec]:
    lumbar = JointSpec(
        "lumbar",
        "revolute",
        "trunk",
        "pelvis",
        LUMBAR_CENTRE,
        (
            Dof(
                "lumbar_flexion",
                (0, -1, 0),
                "(not in Table 5)",
                "trunk flexion (upper body bends forward over the pelvis)",
            ),
        ),
    )
    out = [lumbar]
    for j in JOINTS:
        if j.parent == "trunk" and j.name.endswith("_hip"):
            j = JointSpec(j.name, j.kind, "pelvis", j.child, j.centre, j.dofs)
        out.append(j)
    return out


LUMBAR_JOINTS: list[JointSpec] = _lumbar_joint_specs()


def joints(lumbar: bool = False) -> list[JointSpec]:
    """The rider's joints: the paper's 13, or with the lumbar joint (14, hips on the pelvis)."""
    return LUMBAR_JOINTS if lumbar else JOINTS


def shapes(lumbar: bool = False) -> list[Shape]:
    """Table 4 shapes with their links (the pelvis ellipsoid on the pelvis link if lumbar)."""
    if not lumbar:
        return SHAPES
    return [
        Shape(s.name, "pelvis", s.kind, s.dims, s.centre, s.table_row)
        if s.name in LUMBAR_SHAPES
        else s
        for s in SHAPES
    ]


def dof_names(lumbar: bool = False) -> list[str]:
    return [d.name for j in joints(lumbar) for d in j.dofs]


# --------------------------------------------------------------------------------------------
# Parameters (sdf/rider_params.yaml)
# --------------------------------------------------------------------------------------------


def model_path(name: str) -> pathlib.Path:
    """Path of a file of the package ``scooter_drake.sdf`` (top-level sdf/ in the repo)."""
    try:
        p = importlib.resources.files("scooter_drake.sdf") / name
        if p.is_file():
            return pathlib.Path(str(p))
    except ModuleNotFoundError:
        pass
    p = pathlib.Path(__file__).resolve().parents[2] / "sdf" / name
    if not p.is_file():
        raise FileNotFoundError(p)
    return p


@dataclass
class JointGains:
    kp: float = 0.0  # N m/rad
    kd: float = 0.0  # N m s/rad
    source: str = ""


@dataclass
class RiderParams:
    total_mass_kg: float = TOTAL_MASS_KG
    # Table 5, degrees, per DoF without side (applied to both sides), e.g. shoulder_flexion
    reference_posture_deg: dict[str, float] = field(default_factory=dict)
    # Table 5 "Grip" (hand-handlebar revolute), degrees; not a rider DoF
    grip_angle_deg: float = 0.0
    # per SDF joint name (both sides listed)
    gains: dict[str, JointGains] = field(default_factory=dict)


def load_rider_params(path: str | pathlib.Path | None = None) -> RiderParams:
    """The rider parameters of ``path`` (default: the package's rider_params.yaml), a fresh copy
    of the file's version (path, modification time, size) read once: every diagram build asks
    for them, and parsing the YAML took about 45 ms of a tuning evaluation's 300 ms."""
    path = model_path("rider_params.yaml") if path is None else pathlib.Path(path)
    try:
        stat = path.stat()
    except OSError:
        from scooter_drake.yaml_io import load_typed

        return load_typed(RiderParams, path)  # raises, naming the file
    return copy.deepcopy(_load_rider_params(str(path.resolve()), stat.st_mtime_ns, stat.st_size))


@functools.lru_cache(maxsize=8)
def _load_rider_params(path: str, mtime_ns: int, size: int) -> RiderParams:
    from scooter_drake.yaml_io import load_typed

    return load_typed(RiderParams, pathlib.Path(path))


def reference_posture(params: RiderParams | None = None, lumbar: bool = False) -> dict[str, float]:
    """Table 5 posture: {SDF joint name: angle [rad]} for all 31 rider DoFs (32 with the lumbar
    joint, whose reference angle is the YAML's lumbar_flexion, 0: the Table 5 trunk)."""
    params = load_rider_params() if params is None else params
    out: dict[str, float] = {}
    for name in dof_names(lumbar):
        key = name.removeprefix("right_").removeprefix("left_")
        out[name] = math.radians(params.reference_posture_deg.get(key, 0.0))
    return out


# --------------------------------------------------------------------------------------------
# Forward kinematics
# --------------------------------------------------------------------------------------------


def _build_plant(sdf_path=None):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(sdf_path or model_path("rider.sdf")))
    plant.Finalize()
    return plant


def set_posture(plant, context, posture: dict[str, float], model_instance=None) -> None:
    for name, q in posture.items():
        if model_instance is None:
            joint = plant.GetJointByName(name)
        else:
            joint = plant.GetJointByName(name, model_instance)
        joint.set_angle(context, q)


def grip_points_in_rider_frame(
    posture: dict[str, float] | None = None, plant=None, model_instance=None
) -> dict[str, np.ndarray]:
    """Grip points (Table 4 'grip') in the sole frame for a posture (default: Table 5).

    Sole frame: origin at the midpoint of the two sole centres, axes of the right sole (x forward
    along the foot, y to the left, z up normal to the sole). Also returned: 'bar_axis_<side>',
    the unit y axis of each hand's grip frame (the revolute axis with the handlebar) in that frame.
    """
    posture = reference_posture() if posture is None else posture
    plant = _build_plant() if plant is None else plant
    ctx = plant.CreateDefaultContext()
    set_posture(plant, ctx, posture, model_instance)

    def frame(name):
        if model_instance is None:
            return plant.GetFrameByName(name)
        return plant.GetFrameByName(name, model_instance)

    X_WR = frame("right_sole").CalcPoseInWorld(ctx)
    X_WL = frame("left_sole").CalcPoseInWorld(ctx)
    p_mid = 0.5 * (X_WR.translation() + X_WL.translation())
    R_SW = X_WR.rotation().inverse()
    out = {}
    for side in SIDES:
        X_WG = frame(f"{side}_grip").CalcPoseInWorld(ctx)
        out[side] = R_SW.multiply(X_WG.translation() - p_mid)
        out[f"bar_axis_{side}"] = R_SW.multiply(X_WG.rotation()).matrix()[:, 1]
    return out
