"""Rider joint torques T = S + D (paper Eq. 1-2).

* D = -(p (q - q0) + d qdot) per controlled DoF: the PD term of Eq. (2) applied with the
  restoring sign, gains of Table 6 (and the documented defaults, sdf/rider_params.yaml). Either
  computed here (``include_pd=True``, explicit) or left to SAP's implicit PD actuators
  (``include_pd=False``; the gains are then set on the actuators and this system outputs S only,
  the feed-forward of the PD actuators).
* S = the static term: the joint torques that hold the rider's *current* configuration q under
  gravity alone, with the feet as the support and the hands unloaded. It is the inverse dynamics
  at (q, qdot = 0, qddot = 0) with the support forces modelled:

      0 = tau_g(q) + B S + sum_feet J_c,i(q)^T F_i

  F_i = (0, 0, m g / 2): each foot carries half the rider's weight, applied at the point c_i =
  sole centre_i + the horizontal offset of the whole-body CoM from the sole midpoint (each foot's
  centre of pressure under the CoM), so that the whole body is in static equilibrium (the
  floating-base rows vanish) and the joint rows give S. tau_g are Drake's generalized gravity
  forces (trunk-rooted tree); the J^T F term turns the legs around, so that each leg joint carries
  what is above it (its leg part plus half the upper body), as a standing person's legs do, while
  the arms and head hang from the trunk. S depends on q (every step), on the mass distribution and
  on the gravity vector; it equals zero-velocity gravity compensation at any posture, so gravity
  neither restores nor destabilises the posture: D (and the hand loops) do.

  With ``numerics.static_term_period_s`` = P > 0 the builder (scooter_drake/rider.py) samples
  this system (``include_pd=False``) every P into a Drake ``ZeroOrderHold``, so that S runs in
  Python only at the samples q_s; in between the rider gets S(q_s) + K (q - q_s), K = dS/dq at
  the reference posture (``static_jacobian``, a C++ ``MatrixGain``), and an explicit D runs in
  C++ too (``pd_affine``). experiments/static_term_rate.py measures what this changes.

  Sign check (tests/test_rider_joint_control.py): at the ankle the foot's moment balance about the
  joint gives S_ankle = -a . [(c - o) x F + (p_foot - o) x m_foot g], a the dorsiflexion axis; a
  CoM ahead of the ankle gives a negative (plantarflexing) S, the calf muscles' torque.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem


class RiderJointController(LeafSystem):
    """Input ``plant_state`` (the plant's full [q; v]); output ``actuation`` (rider actuators)."""

    def __init__(
        self,
        plant,
        rider_instance,
        q0: dict,
        gains: dict,
        *,
        include_pd: bool = True,
        include_static: bool = True,
        gravity_mps2: float = 9.81,
    ):
        super().__init__()
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._instance = rider_instance
        self._include_pd = include_pd
        self._include_static = include_static
        self._g = gravity_mps2
        nq, nv = plant.num_positions(), plant.num_velocities()
        self._nq = nq
        actuators = [
            plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices(rider_instance)
        ]
        self.joint_names = [a.joint().name() for a in actuators]
        self._q_index = np.array([a.joint().position_start() for a in actuators])
        self._v_index = np.array([a.joint().velocity_start() for a in actuators])
        self.q0_actuators = np.array([q0[name] for name in self.joint_names])
        self.kp = np.array([gains[name][0] for name in self.joint_names])
        self.kd = np.array([gains[name][1] for name in self.joint_names])
        self._mass = plant.CalcTotalMass(self._context, [rider_instance])
        self._feet = [plant.GetBodyByName(f"{s}_foot", rider_instance) for s in ("right", "left")]
        self._soles = [plant.GetFrameByName(f"{s}_sole", rider_instance) for s in ("right", "left")]
        self._world = plant.world_frame()
        self.DeclareVectorInputPort("plant_state", nq + nv)
        self.DeclareVectorOutputPort("actuation", len(actuators), self._calc)

    # -- the two terms, usable at a given plant context (tests) -----------------------------
    def static_torques(self, plant_context) -> np.ndarray:
        """S at the configuration of ``plant_context`` (velocities ignored), actuator order."""
        plant = self._plant
        tau = plant.CalcGravityGeneralizedForces(plant_context)
        p_com = plant.CalcCenterOfMassPositionInWorld(plant_context, [self._instance])
        soles = [f.CalcPoseInWorld(plant_context).translation() for f in self._soles]
        shift = p_com - 0.5 * (soles[0] + soles[1])
        shift[2] = 0.0
        force = np.array([0.0, 0.0, 0.5 * self._mass * self._g])
        for foot, p_sole in zip(self._feet, soles, strict=True):
            p_c = p_sole + shift
            p_Fc = foot.EvalPoseInWorld(plant_context).inverse().multiply(p_c)
            J = plant.CalcJacobianTranslationalVelocity(
                plant_context,
                JacobianWrtVariable.kV,
                foot.body_frame(),
                p_Fc,
                self._world,
                self._world,
            )
            tau = tau + J.T @ force
        return -tau[self._v_index]

    def pd_torques(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """D with the restoring sign, -(kp (q - q0) + kd qdot), from full plant q and v."""
        return -(self.kp * (q[self._q_index] - self.q0_actuators) + self.kd * v[self._v_index])

    def static_jacobian(self, plant_context, step: float = 1e-6) -> np.ndarray:
        """dS/dq at the configuration of ``plant_context``: (actuators x plant positions), by
        central differences over the rider's positions (S depends on no other coordinate: the
        rider's tree floats, gravity is uniform). ``plant_context`` is not modified."""
        plant = self._plant
        context = plant.CreateDefaultContext()
        q = plant.GetPositions(plant_context)
        mark = np.zeros(self._nq)
        plant.SetPositionsInArray(
            self._instance, np.ones(plant.num_positions(self._instance)), mark
        )
        jacobian = np.zeros((len(self.joint_names), self._nq))
        for column in np.flatnonzero(mark):
            for sign in (1.0, -1.0):
                shifted = q.copy()
                shifted[column] += sign * step
                plant.SetPositions(context, shifted)
                jacobian[:, column] += sign * self.static_torques(context) / (2.0 * step)
        return jacobian

    def pd_affine(self) -> tuple[np.ndarray, np.ndarray]:
        """D as an affine map of the full plant state x = [q; v]: D = K x + k0 (for a C++
        ``MatrixGain`` when S is held and the PD is explicit)."""
        n = len(self.joint_names)
        gain = np.zeros((n, self.get_input_port().size()))
        rows = np.arange(n)
        gain[rows, self._q_index] = -self.kp
        gain[rows, self._nq + self._v_index] = -self.kd
        return gain, self.kp * self.q0_actuators

    def _calc(self, context, output: BasicVector) -> None:
        x = self.get_input_port().Eval(context)
        q, v = x[: self._nq], x[self._nq :]
        torque = np.zeros(len(self.joint_names))
        if self._include_static:
            self._plant.SetPositions(self._context, q)
            torque += self.static_torques(self._context)
        if self._include_pd:
            torque += self.pd_torques(q, v)
        output.SetFromVector(torque)
