"""Robot model: the numbers, the URDF written from them, and leg kinematics."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spotbench.robot import kinematics, spec
from spotbench.robot.urdf import URDF_PATH, urdf_text


def test_checked_in_urdf_matches_spec():
    assert URDF_PATH.read_text() == urdf_text(), "run `python -m spotbench.robot.urdf` after changing spec"


def test_mass_budget_is_a_plausible_spotmicro():
    assert 2.0 <= spec.TOTAL_MASS <= 3.0
    # Body carries roughly half the mass (chassis, battery, computer, four servos).
    assert 0.4 <= spec.BODY_MASS / spec.TOTAL_MASS <= 0.6
    # 12 servos of 60 g are counted exactly once each.
    servo_count = sum(round(v / spec.SERVO_MASS) for k, v in spec.BODY_MASS_BUDGET.items() if "servo" in k)
    servo_count += 4 * sum(
        1 for b in (spec.SHOULDER_MASS_BUDGET, spec.UPPER_LEG_MASS_BUDGET) for k in b if "servo" in k
    )
    assert servo_count == 12


def test_servo_rating_matches_ds3218_datasheet():
    assert abs(spec.SERVO.stall_torque - 2.108) < 0.01  # 21.5 kg·cm
    assert abs(spec.SERVO.no_load_speed - 7.48) < 0.01  # 0.14 s / 60 deg


joint_angles = st.tuples(*[st.floats(float(lo), float(hi)) for lo, hi in zip(spec.JOINT_LOWER, spec.JOINT_UPPER)])


@settings(max_examples=300, deadline=None)
@given(angles=joint_angles, leg=st.integers(0, 3))
def test_fk_of_ik_is_identity_on_reachable_workspace(angles, leg):
    side = spec.leg_side(leg)
    foot = kinematics.leg_fk(np.array(angles), np.array(side))
    back = kinematics.leg_fk(np.array(kinematics.leg_ik(foot, side)), np.array(side))
    np.testing.assert_allclose(back, foot, atol=1e-9)


@settings(max_examples=300, deadline=None)
@given(point=st.tuples(*[st.floats(-1.0, 1.0)] * 3), leg=st.integers(0, 3))
def test_unreachable_targets_are_clamped_never_nan(point, leg):
    side = spec.leg_side(leg)
    angles = np.array(kinematics.leg_ik(point, side))
    assert np.all(np.isfinite(angles))
    reached = kinematics.leg_fk(angles, np.array(side))
    # The reached point lies in the workspace: its leg-plane reach is within the annulus.
    depth2 = reached[1] ** 2 + reached[2] ** 2 - spec.SHOULDER_OFFSET**2
    reach = np.sqrt(reached[0] ** 2 + max(depth2, 0.0))
    assert kinematics.REACH_MIN - 1e-9 <= reach <= kinematics.REACH_MAX + 1e-9


def test_far_target_lands_on_workspace_boundary_in_its_direction():
    angles = np.array(kinematics.leg_ik([0.0, spec.SHOULDER_OFFSET, -1.0], 1.0))
    reached = kinematics.leg_fk(angles, np.array(1.0))
    np.testing.assert_allclose(reached, [0.0, spec.SHOULDER_OFFSET, -kinematics.REACH_MAX], atol=1e-9)


def test_stand_pose_is_inside_joint_limits_and_reaches_stand_feet():
    angles = kinematics.stand_angles()
    assert np.all(angles >= spec.JOINT_LIMITS_LOWER) and np.all(angles <= spec.JOINT_LIMITS_UPPER)
    np.testing.assert_allclose(kinematics.leg_fk(angles.reshape(4, 3)), kinematics.stand_feet(), atol=1e-12)


def test_body_frame_foot_placement_round_trips():
    feet = kinematics.stand_feet()
    body = kinematics.hip_to_body(feet)
    np.testing.assert_allclose(body[0], [spec.HIP_X, spec.HIP_Y + spec.SHOULDER_OFFSET, -spec.STAND_FOOT_HEIGHT])
    np.testing.assert_allclose(kinematics.body_to_hip(body), feet)


def test_robot_and_gait_layers_do_not_import_pybullet():
    code = (
        "import sys, spotbench.robot.kinematics, spotbench.robot.urdf, spotbench.gait.bezier; "
        "assert 'pybullet' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_servo_follows_the_datasheets_two_voltage_points():
    """DS3218MG: 19 kg·cm and 0.16 s/60° at 5 V, 21.5 kg·cm and 0.14 s/60° at 6.8 V; a full 2S
    battery (8.4 V) extrapolates that line (+10 % torque over 6.8 V), not a proportional scaling."""
    s = spec.SERVO
    assert s.stall_torque_at(5.0) == pytest.approx(19.0 * 9.80665 / 100)
    assert s.no_load_speed_at(5.0) == pytest.approx((np.pi / 3) / 0.16)
    assert s.stall_torque_at(6.8) == pytest.approx(s.stall_torque)
    assert s.stall_torque_at(8.4) == pytest.approx(2.326, abs=2e-3)
    assert s.no_load_speed_at(8.4) == pytest.approx(8.31, abs=1e-2)
    assert s.stall_torque_at(7.0) < s.stall_torque_at(8.4)
    assert s.armature == pytest.approx(s.mechanical_time_constant * s.stall_torque / s.no_load_speed)
