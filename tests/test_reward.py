"""Eq. 5 and termination as functions of one constructed robot state: each term's sign and
formula, the fall and joint-limit rules. No simulator needed: this is what the environment
computes from each step's state snapshot."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from spotbench.envs.config import REWARD_TERMS, RewardWeights, TerminationConfig
from spotbench.envs.spot_env import StepContext, has_fallen, joint_limit_violated, step_metrics
from spotbench.robot import kinematics, spec
from spotbench.sim.world import RobotState

DT = 0.02


def _state(
    x: float = 0.0,
    height: float = 0.18,
    roll: float = 0.0,
    pitch: float = 0.0,
    speeds: np.ndarray | None = None,
    slip=(0.0, 0.0, 0.0, 0.0),
    body_contact: bool = False,
    angles: np.ndarray | None = None,
) -> RobotState:
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    rotation = np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])  # R_y(pitch) R_x(roll)
    return RobotState(
        position=np.array([x, 0.0, height]),
        orientation=np.array([0.0, 0.0, 0.0, 1.0]),
        rotation=rotation,
        linear_velocity=np.zeros(3),
        angular_velocity=np.zeros(3),
        joint_angles=kinematics.stand_angles() if angles is None else angles,
        joint_speeds=np.zeros(spec.NUM_JOINTS) if speeds is None else speeds,
        foot_contact=np.array([s > 0 for s in slip]) | True,
        foot_slip=np.array(slip, dtype=float),
        body_contact=body_contact,
    )


DEFAULT_WEIGHTS = RewardWeights()


def _terms(
    state: RobotState,
    previous: RobotState | None = None,
    action: np.ndarray | None = None,
    weights: RewardWeights = DEFAULT_WEIGHTS,
) -> dict[str, float]:
    a = np.zeros(14) if action is None else action
    metrics = step_metrics(state, StepContext(previous or _state(), a, DT, 0.0, 0.0, 0.0))
    metrics["action_change_sq"] = 0.0
    metrics["terminated"] = float(
        has_fallen(state, metrics, TerminationConfig()) or joint_limit_violated(state, TerminationConfig())
    )
    return weights.terms(metrics)


def test_every_weight_is_a_term():
    assert set(REWARD_TERMS) == {"forward", "posture", "smoothness", "energy", "slip", "action_rate", "fall"}
    assert all(v == 0.0 for v in _terms(_state()).values()), "standing still, level, with a zero action costs nothing"


def test_forward_term_is_the_base_velocity_along_x():
    w = RewardWeights()
    assert _terms(_state(x=0.006))["forward"] == pytest.approx(w.forward * 0.3)
    assert _terms(_state(x=-0.006))["forward"] == pytest.approx(-w.forward * 0.3)


def test_posture_charges_absolute_roll_and_pitch():
    w = RewardWeights()
    assert _terms(_state(roll=0.1, pitch=-0.2))["posture"] == pytest.approx(-w.posture * 0.3)


def test_smoothness_charges_squared_joint_acceleration():
    speeds = np.zeros(spec.NUM_JOINTS)
    speeds[2] = 1.0  # one joint gains 1 rad/s in a 20 ms step: 50 rad/s^2
    assert _terms(_state(speeds=speeds))["smoothness"] == pytest.approx(-RewardWeights().smoothness * 50.0**2)


def test_energy_charges_squared_actions_and_slip_the_summed_contact_point_speeds():
    w = RewardWeights()
    action = np.zeros(14)
    action[[0, 5]] = [0.5, -1.0]
    assert _terms(_state(), action=action)["energy"] == pytest.approx(-w.energy * 1.25)
    assert _terms(_state(slip=(0.1, 0.0, 0.2, 0.0)))["slip"] == pytest.approx(-w.slip * 0.3)


def test_a_fall_or_a_joint_past_its_limit_terminates_with_the_penalty():
    t, w = TerminationConfig(), RewardWeights()
    for fallen in (
        _state(height=t.min_height - 0.01),
        _state(roll=t.max_tilt + 0.05),
        _state(pitch=-t.max_tilt - 0.05),
        _state(body_contact=True),
    ):
        assert _terms(fallen)["fall"] == -w.fall
    angles = kinematics.stand_angles()
    angles[2] = spec.JOINT_LIMITS_UPPER[2] + t.joint_margin + 0.01
    assert joint_limit_violated(_state(angles=angles), t) and _terms(_state(angles=angles))["fall"] == -w.fall
    angles[2] = spec.JOINT_LIMITS_UPPER[2] + 0.5 * t.joint_margin
    assert not joint_limit_violated(_state(angles=angles), t)
    assert _terms(_state(height=t.min_height + 0.01))["fall"] == 0.0


def test_a_new_weight_changes_only_its_term():
    doubled = replace(RewardWeights(), posture=2.0)
    state = _state(roll=0.1, x=0.004)
    plain, heavier = _terms(state), _terms(state, weights=doubled)
    assert heavier["posture"] == pytest.approx(2 * plain["posture"]) and heavier["forward"] == plain["forward"]
