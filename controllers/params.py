"""The gripper's physical parameter set: the ONE place where its numbers live.

Everything here is SI (m, kg, rad, N*m, N, s). ``docs/hardware.md`` documents each value and the
sign conventions; keep the two in step.

Conventions (written once, used everywhere):

* Vectors over actuators/joints are ordered ``[p1, d1, p2, d2]``.
* Finger 1 sits at ``x < 0``, finger 2 at ``x > 0``; the fingers point along ``+y`` away from the
  palm. A joint angle of 0 is a straight finger; positive angles are *flexion* (closing toward the
  centre line), for every joint of both fingers.
* Motor and pulley angles are positive in the direction that winds the tendon (flexes the joint).
* Spring deflection ``delta = theta_motor - theta_pulley`` is positive when the tendon pulls, so
  tendon force ``F = K_spring * delta / R_pulley`` (paper eq. 1 with the sign made explicit).
* With the tendon taut, ``R_pulley * theta_pulley = R_joint * q``
  (so ``q = theta_pulley * R_pulley / R_joint``) and the joint torque is ``tau = F * R_joint``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from .vocabulary import DISTAL


@dataclass(frozen=True)
class ServoParams:
    """Position-controlled servo (modelled on a ROBOTIS XL430-W250 at 12 V)."""

    stall_torque: float = 1.5  # [N*m] output torque saturation
    max_speed: float = 6.0  # [rad/s] profile speed limit of the position command
    kp: float = 20.0  # [N*m/rad] position loop stiffness at the output shaft
    kv: float = 0.45  # [N*m*s/rad] position loop damping
    rotor_inertia: float = 0.005  # [kg*m^2] reflected at the output shaft
    counts_per_rev: int = 4096  # position sensor resolution
    min_angle: float = -0.8  # [rad] command limits at the output shaft
    max_angle: float = 2.5  # [rad]


@dataclass(frozen=True)
class SeaParams:
    """One series-elastic actuator: servo -> torsion spring -> pulley -> tendon."""

    spring_stiffness: float = 3.0  # [N*m/rad] torsion spring rate K_spring
    pulley_radius: float = 0.012  # [m] SEA pulley radius R_pulley
    encoder_counts_per_rev: int = 16384  # 14-bit absolute magnetic encoder on the pulley


@dataclass(frozen=True)
class JointParams:
    """One finger joint: tendon pulley, extension spring, limits."""

    pulley_radius: float  # [m] joint pulley radius R_joint
    lower: float  # [rad] mechanical limit (open side)
    upper: float  # [rad] mechanical limit (flexed side)
    extension_stiffness: float  # [N*m/rad] restoring spring rate
    extension_rest: float  # [rad] spring rest angle (below `lower` => preloaded at the limit)
    damping: float = 0.002  # [N*m*s/rad] joint viscous friction


@dataclass(frozen=True)
class FingerGeometry:
    """Link geometry, identical for both fingers."""

    base_offset_x: float = 0.020  # [m] |x| of each proximal joint axis from the centre line
    base_y: float = 0.0  # [m] y of the proximal joint axes
    palm_face_y: float = -0.012  # [m] y of the palm's inner face, below the axes and clear of
    # the links' corners as they swing open; object locations are measured from this face
    proximal_length: float = 0.075  # [m] proximal joint to distal joint
    distal_length: float = 0.080  # [m] distal joint to fingertip
    link_width: float = 0.018  # [m] link thickness in the finger plane
    link_height: float = 0.020  # [m] link height out of the plane
    proximal_mass: float = 0.040  # [kg]
    distal_mass: float = 0.025  # [kg]


@dataclass(frozen=True)
class GripperParams:
    """The full default parameter set of the gripper."""

    servo: ServoParams = field(default_factory=ServoParams)
    sea: SeaParams = field(default_factory=SeaParams)
    geometry: FingerGeometry = field(default_factory=FingerGeometry)
    proximal: JointParams = field(
        default_factory=lambda: JointParams(
            pulley_radius=0.008,
            lower=-0.90,
            upper=1.50,
            extension_stiffness=0.06,
            extension_rest=-1.20,
            damping=0.02,
        )
    )
    spring_stiffness_calibrated: tuple[float, float, float, float] | None = None
    """[N*m/rad] identified K_spring of each SEA ``[p1, d1, p2, d2]`` (calibration file);
    None: every SEA has ``sea.spring_stiffness``."""
    smallest_object: float = 0.039
    """[m] the narrowest object the gripper is specified for (the paper's small box, 39 mm):
    the sequencer never calls the hand empty while the palm and links enclose room for it."""
    distal: JointParams = field(
        default_factory=lambda: JointParams(
            pulley_radius=0.008,
            lower=0.0,
            upper=1.65,
            extension_stiffness=0.04,
            extension_rest=-0.80,
            damping=0.01,
        )
    )

    def spring_stiffness(self, index: int) -> float:
        """[N*m/rad] K_spring of SEA ``index``: the calibrated value if there is one."""
        if self.spring_stiffness_calibrated is not None:
            return float(self.spring_stiffness_calibrated[index])
        return self.sea.spring_stiffness

    def joint(self, index: int) -> JointParams:
        """Joint parameters for vector index ``index`` in ``[p1, d1, p2, d2]`` order."""
        return self.distal if index in DISTAL else self.proximal

    @property
    def joint_lower(self) -> tuple[float, float, float, float]:
        return tuple(self.joint(i).lower for i in range(4))  # type: ignore[return-value]

    @property
    def joint_upper(self) -> tuple[float, float, float, float]:
        return tuple(self.joint(i).upper for i in range(4))  # type: ignore[return-value]

    @property
    def max_joint_torque(self) -> tuple[float, float, float, float]:
        """[N*m] joint torque the servo can produce at stall through each SEA."""
        return tuple(  # type: ignore[return-value]
            self.servo.stall_torque / self.sea.pulley_radius * self.joint(i).pulley_radius
            for i in range(4)
        )

    def with_changes(self, **changes) -> GripperParams:
        return replace(self, **changes)


DEFAULT_PARAMS = GripperParams()
