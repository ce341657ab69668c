"""The SpotMicro's numbers: the one source of truth for geometry, masses, limits and servos.

Everything physical that the URDF, the kinematics, the servo model and the gait need is here,
each value with where it comes from. Nothing in this module imports PyBullet: the same numbers
drive the real robot.

Frames: body frame x forward, y left, z up, origin at the body's geometric centre. Each leg has a
hip frame, parallel to the body frame, at its abduction (hip roll) axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import pi

import numpy as np

GRAVITY = 9.81
"""Standard gravity (m/s^2), for the simulator, the IMU model and cost of transport alike."""

LEG_NAMES: tuple[str, ...] = ("FL", "FR", "BL", "BR")
"""Leg order everywhere in spotbench (observations, actions, joints): front-left first."""

JOINTS_PER_LEG = 3
NUM_JOINTS = len(LEG_NAMES) * JOINTS_PER_LEG

# --- Geometry (SpotMicroAI design by Deok-yeon Kim, as measured in the community CAD) ---------
HIP_X = 0.115
"""Half the distance between front and rear hip axes (body length between hips 0.23 m)."""
HIP_Y = 0.039
"""Half the distance between left and right hip axes (0.078 m between them)."""
SHOULDER_OFFSET = 0.055
"""Lateral offset from the abduction axis to the upper-leg plane (SpotMicroAI: 55 mm)."""
UPPER_LEG = 0.107
"""Upper leg (hip pitch to knee), SpotMicroAI: 107 mm."""
LOWER_LEG = 0.130
"""Lower leg (knee to foot centre), SpotMicroAI: 130 mm (115 mm to the tip plus the rubber foot)."""
FOOT_RADIUS = 0.012
"""Rubber foot, modelled as a sphere (a ~24 mm printed TPU foot)."""

BODY_SIZE = (0.28, 0.078, 0.05)
"""Collision/inertia box of the body: chassis plates between and around the hips."""
SHOULDER_SIZE = (0.045, SHOULDER_OFFSET, 0.045)
"""Box spanning abduction axis to leg plane (holds the upper-leg servo)."""
UPPER_LEG_SIZE = (0.03, 0.03, UPPER_LEG)
LOWER_LEG_SIZE = (0.02, 0.02, LOWER_LEG)


def leg_side(leg: int) -> float:
    """+1 for left legs, -1 for right legs (sign of the lateral offsets)."""
    return 1.0 if LEG_NAMES[leg][1] == "L" else -1.0


def hip_position(leg: int) -> np.ndarray:
    """Abduction axis origin of `leg` in the body frame."""
    front = 1.0 if LEG_NAMES[leg][0] == "F" else -1.0
    return np.array([front * HIP_X, leg_side(leg) * HIP_Y, 0.0])


# --- Mass budget (kg) ----------------------------------------------------------------------------
# A SpotMicro with 12 DS3218-class servos (60 g each), a Raspberry Pi 4, a 2S 2200 mAh LiPo and
# PLA printed parts weighs about 2.4 kg. Each link's mass is the sum of what it carries.
SERVO_MASS = 0.060  # DS3218MG datasheet: 60 g
BODY_MASS_BUDGET: dict[str, float] = {
    "printed frame, plates and covers (PLA)": 0.590,
    "4 abduction servos": 4 * SERVO_MASS,
    "Raspberry Pi 4 (46 g) with SD card and heatsink": 0.060,
    "2S 2200 mAh LiPo": 0.130,
    "PCA9685 PWM driver, 5 V buck converter for the Pi, IMU": 0.060,
    "wiring, screws, bearings": 0.120,
}
SHOULDER_MASS_BUDGET: dict[str, float] = {"upper-leg servo": SERVO_MASS, "bracket and bearing": 0.050}
UPPER_LEG_MASS_BUDGET: dict[str, float] = {"knee servo": SERVO_MASS, "printed upper leg": 0.070}
LOWER_LEG_MASS_BUDGET: dict[str, float] = {"printed lower leg and linkage": 0.050}
FOOT_MASS_BUDGET: dict[str, float] = {"TPU foot": 0.010}

BODY_MASS = sum(BODY_MASS_BUDGET.values())
SHOULDER_MASS = sum(SHOULDER_MASS_BUDGET.values())
UPPER_LEG_MASS = sum(UPPER_LEG_MASS_BUDGET.values())
LOWER_LEG_MASS = sum(LOWER_LEG_MASS_BUDGET.values())
FOOT_MASS = sum(FOOT_MASS_BUDGET.values())
LEG_MASS = SHOULDER_MASS + UPPER_LEG_MASS + LOWER_LEG_MASS + FOOT_MASS
TOTAL_MASS = BODY_MASS + len(LEG_NAMES) * LEG_MASS


def box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal inertias of a solid box about its centre (ixx, iyy, izz)."""
    x, y, z = size
    return (mass * (y * y + z * z) / 12.0, mass * (x * x + z * z) / 12.0, mass * (x * x + y * y) / 12.0)


def sphere_inertia(mass: float, radius: float) -> tuple[float, float, float]:
    """Principal inertias of a solid sphere about its centre."""
    i = 0.4 * mass * radius * radius
    return (i, i, i)


# --- Joint limits (rad) --------------------------------------------------------------------------
# Per joint of a leg: abduction (about x), hip pitch (about y), knee (about y). Positive hip pitch
# swings the foot backwards; the knee bends backwards (negative), as on the SpotMicro. The ranges
# are what the printed parts allow around the stand pose, inside the servos' 180 degree travel.
JOINT_KINDS: tuple[str, ...] = ("abduction", "hip", "knee")
JOINT_AXES: tuple[int, ...] = (0, 1, 1)
"""Rotation axis of each kind of joint in its parent's frame: abduction about x, hip and knee about y."""
JOINT_LOWER = np.array([-0.60, -0.80, -2.60])
JOINT_UPPER = np.array([0.60, 2.00, -0.20])
JOINT_LIMITS_LOWER = np.tile(JOINT_LOWER, len(LEG_NAMES))
JOINT_LIMITS_UPPER = np.tile(JOINT_UPPER, len(LEG_NAMES))

# --- Stand pose ---------------------------------------------------------------------------------
STAND_FOOT_HEIGHT = 0.17
"""Foot centre below the hip axis in the stand pose; body centre stands ~0.18 m above ground."""


def stand_foot_position(leg: int) -> np.ndarray:
    """Neutral foot centre of `leg` in its hip frame: under the leg plane, STAND_FOOT_HEIGHT down."""
    return np.array([0.0, leg_side(leg) * SHOULDER_OFFSET, -STAND_FOOT_HEIGHT])


# --- Servo (DS3218MG, 20 kg·cm class) -----------------------------------------------------------
@dataclass(frozen=True)
class ServoRating:
    """Datasheet figures of a hobby servo and the model constants derived from them.

    The datasheet gives stall torque and no-load speed at two supply voltages; between and beyond
    them both are taken as affine in the voltage (a brushed DC motor's stall torque is V/R times
    its torque constant and its no-load speed V/k_e less friction; the offsets are what the two
    points measure). The servos of this robot take the 2S battery directly, as most SpotMicro
    builds wire them, so 7.0-8.4 V extrapolates the 5-6.8 V datasheet line: up to 2.33 N·m and
    8.31 rad/s on a full battery.
    """

    name: str
    low_voltage: float
    """Lower datasheet point (V)."""
    low_stall_torque: float
    """Stall torque at low_voltage (N·m). DS3218MG: 19 kg·cm at 5 V = 1.86 N·m."""
    low_no_load_speed: float
    """No-load speed at low_voltage (rad/s). DS3218MG: 0.16 s/60° at 5 V = 6.54 rad/s."""
    rated_voltage: float
    """Upper datasheet point (V)."""
    stall_torque: float
    """Stall torque at rated_voltage (N·m). DS3218MG: 21.5 kg·cm at 6.8 V = 2.11 N·m."""
    no_load_speed: float
    """No-load speed at rated_voltage (rad/s). DS3218MG: 0.14 s/60° at 6.8 V = 7.48 rad/s."""
    mechanical_time_constant: float
    """The motor's mechanical time constant J·R/(k_t·k_e) (s): time to 63 % of no-load speed from
    rest with no load. It does not change through a gearbox (rotor inertia and back-EMF damping
    both reflect by the ratio squared), so it fixes the reflected rotor inertia at the joint from
    the datasheet's torque-speed line alone: J = tau_m · tau_s/w0. Small brushed iron-core motors
    of the 130/180 class that hobby servos use have tau_m of 10-30 ms; 10 ms is the fast end.
    Cross-check: a ~0.7 g·cm² rotor behind a ~200:1 gear train gives 0.7e-7 · 200² = 2.8e-3
    kg·m², the same 2.8e-3 that 10 ms gives here, 6 to 30 times the leg links' own inertia."""
    position_gain: float
    """Duty per rad of position error in the servo's internal loop: full duty at 1/gain rad
    (0.05 rad, 3 degrees), as hobby servos drive at full power beyond a few degrees."""
    velocity_gain: float
    """Duty per rad/s subtracted by the internal loop (derivative action of the servo chip)."""
    deadband: float
    """Position error ignored by the servo (rad). DS3218: 3 µs of a 2000 µs/180° pulse ≈ 0.27°."""
    delay: float
    """Transport delay of a command (s): PWM frame decode and the servo's own update."""
    update_period: float
    """Period of the servo chip's loop (s): a digital servo refreshes its motor drive at a few
    hundred Hz (an analog one at the 50 Hz frame rate); 250 Hz here, five updates per 20 ms PWM
    frame. The duty is held in between; the motor's back-EMF acts continuously (it is physics,
    not control)."""

    def stall_torque_at(self, voltage: float) -> float:
        """Stall torque (N·m) at a supply voltage, on the datasheet's two-point line."""
        return _affine(voltage, self.low_voltage, self.low_stall_torque, self.rated_voltage, self.stall_torque)

    def no_load_speed_at(self, voltage: float) -> float:
        """No-load speed (rad/s) at a supply voltage, on the datasheet's two-point line."""
        return _affine(voltage, self.low_voltage, self.low_no_load_speed, self.rated_voltage, self.no_load_speed)

    @property
    def armature(self) -> float:
        """Reflected rotor inertia at the joint (kg·m²): tau_m times the back-EMF damping at the
        rated point (see mechanical_time_constant)."""
        return self.mechanical_time_constant * self.stall_torque / self.no_load_speed


def _affine(x: float, x0: float, y0: float, x1: float, y1: float) -> float:
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


SERVO = ServoRating(
    name="DS3218MG",
    low_voltage=5.0,
    low_stall_torque=19.0 * 9.80665 / 100.0,
    low_no_load_speed=(pi / 3.0) / 0.16,
    rated_voltage=6.8,
    stall_torque=21.5 * 9.80665 / 100.0,
    no_load_speed=(pi / 3.0) / 0.14,
    mechanical_time_constant=0.010,
    position_gain=20.0,
    velocity_gain=0.02,
    deadband=0.0047,
    delay=0.010,
    update_period=0.004,
)

BATTERY_VOLTAGE_RANGE = (7.0, 8.4)
"""2S LiPo from empty (3.5 V/cell) to full (4.2 V/cell). The servos are fed the battery directly
(see ServoRating); a 5 V buck converter feeds the Raspberry Pi only."""
NOMINAL_BATTERY_VOLTAGE = 7.4
