"""Bezier gait generator (eq. 1): trot offsets, swing curve, two-sided modulation."""

from __future__ import annotations

import numpy as np
import pytest

from spotbench.gait.bezier import ACTION_DIM, TROT_OFFSETS, BezierGait, GaitConfig, cubic_bezier
from spotbench.robot import spec

ZERO = np.zeros(ACTION_DIM)


def _gait(**overrides) -> BezierGait:
    return BezierGait(GaitConfig(startup=0.0, **overrides))


def test_trot_offsets_pair_the_diagonals():
    gait = _gait()
    gait.phase = 0.3
    np.testing.assert_allclose(gait.leg_phases, (0.3 + TROT_OFFSETS) % 1.0)
    assert list(TROT_OFFSETS) == [0.0, 0.5, 0.5, 0.0]


def test_cubic_bezier_is_eq1():
    assert cubic_bezier(0.0, 1.0, 2.0, 3.0, 0.0) == 0.0
    assert cubic_bezier(0.0, 1.0, 2.0, 3.0, 1.0) == 3.0
    assert cubic_bezier(0.0, 1.0, 2.0, 3.0, 0.5) == pytest.approx(1.5)


def _swing_path(gait: BezierGait, action: np.ndarray, leg: int = 0, n: int = 201) -> np.ndarray:
    path = []
    for phase in np.linspace(0.0, gait.config.swing_fraction, n):
        gait.phase = (phase - TROT_OFFSETS[leg]) % 1.0
        path.append(gait.foot_targets(action)[leg] - spec.stand_foot_position(leg))
    return np.array(path)


def test_swing_lifts_to_the_clearance_and_spans_the_stride():
    gait = _gait()
    path = _swing_path(gait, ZERO)
    cfg = gait.config
    assert path[:, 2].max() == pytest.approx(cfg.clearance, rel=1e-3)
    np.testing.assert_allclose(path[0], [-cfg.stride / 2, 0, 0], atol=1e-12)
    np.testing.assert_allclose(path[-1], [cfg.stride / 2, 0, 0], atol=1e-9)


def _foot_at(gait: BezierGait, phase: float) -> np.ndarray:
    gait.phase = phase % 1.0
    return gait.foot_targets(ZERO)[0] - spec.stand_foot_position(0)


def test_swing_meets_stance_with_matching_velocity():
    """C1 at lift-off, apex and touch-down: the one-sided phase derivatives agree."""
    gait = _gait()
    sf, h = gait.config.swing_fraction, 1e-6
    for joint in (0.0, sf / 2, sf):
        before = (_foot_at(gait, joint - h) - _foot_at(gait, joint - 2 * h)) / h
        after = (_foot_at(gait, joint + 2 * h) - _foot_at(gait, joint + h)) / h
        np.testing.assert_allclose(before, after, atol=1e-3 * gait.config.stride)
    stance_speed = (_foot_at(gait, 0.75 + h) - _foot_at(gait, 0.75)) / h
    lift_speed = (_foot_at(gait, 2 * h) - _foot_at(gait, h)) / h
    np.testing.assert_allclose(lift_speed, stance_speed, atol=1e-3 * gait.config.stride)


def test_stance_sweeps_back_along_the_ground():
    gait = _gait()
    xs = []
    for phase in np.linspace(0.5, 0.999, 50):
        gait.phase = phase
        foot = gait.foot_targets(ZERO)[0] - spec.stand_foot_position(0)
        assert foot[2] == 0.0
        xs.append(foot[0])
    assert np.all(np.diff(xs) < 0)


def test_clearance_and_timing_are_two_sided():
    gait = _gait()
    high, low = ZERO.copy(), ZERO.copy()
    high[1], low[1] = 1.0, -1.0
    nominal = _swing_path(gait, ZERO)[:, 2].max()
    assert _swing_path(gait, high)[:, 2].max() > nominal * 1.4
    assert _swing_path(gait, low)[:, 2].max() < nominal * 0.6
    phases = []
    for timing in (-1.0, 0.0, 1.0):
        g = _gait()
        a = ZERO.copy()
        a[0] = timing
        g.advance(0.02, a)
        phases.append(g.phase)
    assert phases[0] < phases[1] < phases[2]
    assert phases[1] == pytest.approx(0.02 / g.config.period)


def test_residual_shifts_one_leg_within_its_range():
    gait = _gait()
    gait.phase = 0.2
    base = gait.foot_targets(ZERO)
    a = ZERO.copy()
    a[2 + 3 * 2 : 2 + 3 * 3] = [1.0, -1.0, 0.5]  # BL
    moved = gait.foot_targets(a)
    rx, ry, rz = gait.config.residual_range
    np.testing.assert_allclose(moved[2] - base[2], [rx, -ry, 0.5 * rz])
    np.testing.assert_allclose(np.delete(moved, 2, axis=0), np.delete(base, 2, axis=0))


def test_startup_ramp_grows_the_stride():
    gait = BezierGait(GaitConfig(startup=1.0))
    gait.phase = 0.75
    assert gait.foot_targets(ZERO)[0][0] == pytest.approx(spec.stand_foot_position(0)[0])
    gait.elapsed = 1.0
    assert gait.stride_scale == 1.0


def test_bad_gait_config_is_rejected():
    with pytest.raises(ValueError, match="period"):
        GaitConfig(period=0.0)


def test_action_filter_is_a_first_order_low_pass_that_resets_to_the_open_loop_gait():
    from spotbench.gait.action_filter import ActionFilter

    f = ActionFilter(4.0, 0.02, ACTION_DIM)
    responses = [f(np.ones(ACTION_DIM))[0] for _ in range(10)]
    tau_steps = 1.0 / (2 * np.pi * 4.0) / 0.02  # 40 ms time constant = 2 control steps
    assert responses[0] == pytest.approx(1 - np.exp(-1 / tau_steps))
    assert (
        responses[1] == pytest.approx(1 - np.exp(-1), abs=0.01) and responses[-1] > 0.99
    )  # 63 % after one time constant
    f.reset()
    assert np.all(f.state == 0.0)
    assert np.array_equal(ActionFilter(0.0, 0.02, ACTION_DIM)(np.full(ACTION_DIM, 0.3)), np.full(ACTION_DIM, 0.3))


# --- steering (issue 41) -----------------------------------------------------------------------
from spotbench.gait.command import (  # noqa: E402
    Command,
    command_at,
    parse_command,
    parse_command_sequence,
)
from spotbench.gait.steer import LOW_BATTERY_SERVO_SPEED, NEUTRAL_FEET_XY, swing_peak_joint_speed  # noqa: E402


def _fixed_stride_reference(cfg: GaitConfig, phase: float, elapsed: float, a: np.ndarray) -> np.ndarray:
    """The fixed-stride gait as it was before steering (commit f5a5724's BezierGait.foot_targets),
    written out again: the formula the gait without a command must still compute, bit for bit."""
    clearance = cfg.clearance * (1.0 + cfg.clearance_range * a[1])
    scale = 1.0 if cfg.startup <= 0.0 else min(1.0, elapsed / cfg.startup)
    stride = cfg.stride * scale
    sf = cfg.swing_fraction
    half = 0.5 * stride
    edge = stride * sf / (2.0 * (1.0 - sf)) / 3.0
    apex = 2.0 * half / 3.0
    lift = ((-half, 0.0), (-half - edge, 0.0), (-apex, clearance), (0.0, clearance))
    land = ((0.0, clearance), (apex, clearance), (half + edge, 0.0), (half, 0.0))
    rx, ry, rz = cfg.residual_range
    feet = []
    for leg, p in enumerate(((phase + TROT_OFFSETS) % 1.0).tolist()):
        neutral = spec.stand_foot_position(leg).tolist()
        if p < sf:
            s = 2.0 * p / sf
            (x0, z0), (x1, z1), (x2, z2), (x3, z3) = (lift, land)[0 if s < 1.0 else 1]
            u = s if s < 1.0 else s - 1.0
            dx, dz = cubic_bezier(x0, x1, x2, x3, u), cubic_bezier(z0, z1, z2, z3, u)
        else:
            dx, dz = half - stride * (p - sf) / (1.0 - sf), 0.0
        b = 2 + 3 * leg
        feet.append([neutral[0] + dx + rx * a[b], neutral[1] + ry * a[b + 1], neutral[2] + dz + rz * a[b + 2]])
    return np.array(feet)


def test_without_a_command_the_gait_is_the_fixed_stride_bit_for_bit():
    """The paper's task: no command, the same numbers as before steering existed, through the
    start-up ramp and three full cycles, with random actions (timing too), after a reset too."""
    cfg = GaitConfig()
    gait = BezierGait(cfg)
    rng = np.random.default_rng(3)
    for _ in range(2):
        gait.reset()
        phase = elapsed = 0.0
        for _ in range(int(1.5 / 0.02)):
            a = rng.uniform(-1, 1, ACTION_DIM)
            gait.advance(0.02, a)
            phase = (phase + (1.0 + cfg.timing_range * float(a[0])) / cfg.period * 0.02) % 1.0
            elapsed += 0.02
            assert np.array_equal(gait.foot_targets(a), _fixed_stride_reference(cfg, phase, elapsed, a))
        assert gait.command is None


def _steered(command, settle: float = 3.0, **overrides) -> BezierGait:
    gait = BezierGait(GaitConfig(**overrides))
    gait.set_command(command)
    for _ in range(int(settle / 0.02)):
        gait.advance(0.02, ZERO)
    return gait


@pytest.mark.parametrize("command", [(0.2, 0.0, 0.0), (0.0, 0.12, 0.0), (0.0, 0.0, 0.8), (0.1, -0.05, 0.6)])
def test_stance_feet_move_at_minus_the_body_velocity_at_the_foot(command):
    """-(v + w x r) for every foot on the ground, r its position from the body centre (finite
    differences of the foot targets over 1 ms)."""
    gait = _steered(command)
    vx, vy, wz = command
    stance = 0
    for _ in range(25):
        gait.advance(0.02, ZERO)
        phases = gait.leg_phases.copy()
        before = gait.foot_targets(ZERO)
        gait.advance(1e-3, ZERO)
        velocity = (gait.foot_targets(ZERO) - before) / 1e-3
        for leg in np.flatnonzero((phases >= 0.5) & (gait.leg_phases >= 0.5)):
            x = NEUTRAL_FEET_XY[leg][0] + before[leg][0] - spec.stand_foot_position(leg)[0]
            y = NEUTRAL_FEET_XY[leg][1] + before[leg][1] - spec.stand_foot_position(leg)[1]
            np.testing.assert_allclose(velocity[leg], [-(vx - wz * y), -(vy + wz * x), 0.0], atol=2e-4)
            stance += 1
    assert stance > 40


def test_stance_is_centred_on_the_neutral_foot():
    """Touch-down ahead by half the stance travel: a steady command's stance sweeps symmetrically
    about the stand pose (forward: +-v T/2 along x, T the 0.25 s stance)."""
    gait = _steered((0.2, 0.0, 0.0))
    xs = []
    for _ in range(26):
        gait.advance(0.02, ZERO)
        if gait.leg_phases[0] >= 0.5:
            xs.append(gait.foot_targets(ZERO)[0][0])
    assert max(xs) == pytest.approx(0.2 * 0.25 / 2, abs=0.0045)  # sampled every 20 ms at 0.2 m/s
    assert min(xs) == pytest.approx(-0.2 * 0.25 / 2, abs=0.0045)


def test_yaw_in_place_moves_every_foot_along_its_own_arc():
    """Unlike spot_mini_mini (no step length, no turn), a pure yaw command sweeps every stance foot
    clockwise about the body centre (the body turns counter-clockwise), at w |r|."""
    gait = _steered((0.0, 0.0, 0.8))
    for leg in range(4):
        gait.phase = (0.7 - TROT_OFFSETS[leg]) % 1.0
        gait._offsets = [[0.0, 0.0] for _ in range(4)]  # a foot at its neutral point, in stance
        before = gait.foot_targets(ZERO)[leg]
        gait.advance(1e-3, ZERO)
        v = (gait.foot_targets(ZERO)[leg] - before)[:2] / 1e-3
        x, y = NEUTRAL_FEET_XY[leg]
        assert np.cross([x, y], v) < 0 and np.linalg.norm(v) == pytest.approx(0.8 * np.hypot(x, y), rel=1e-3)


def _max_step(gait: BezierGait, schedule: dict[int, object], steps: int) -> float:
    previous, worst = gait.foot_targets(ZERO), 0.0
    for i in range(steps):
        if i in schedule:
            gait.set_command(schedule[i])
            np.testing.assert_allclose(gait.foot_targets(ZERO), previous, atol=1e-12)  # setting one moves nothing
        gait.advance(0.02, ZERO)
        now = gait.foot_targets(ZERO)
        worst, previous = max(worst, float(np.abs(now - previous).max())), now
    return worst


def test_starting_stopping_and_changing_the_command_makes_no_jump():
    """Per control step no foot target moves further than a steady walk at the forward limit moves
    it anyway (its swing's apex: 15 mm per 20 ms), however abruptly the command changes: from the
    fixed stride mid-walk to a command, reversing, turning, stopping; the slew-rate limit and the
    integrated stance do it."""
    fastest = BezierGait().limits.vx_forward
    nominal = _max_step(_steered((fastest, 0.0, 0.0)), {}, 100)
    assert nominal == pytest.approx(2 * fastest * 0.02, rel=0.02)  # the apex moves at twice the stance speed
    abrupt = {
        37: (0.3, 0.0, 0.0),
        80: (-0.15, 0.15, 0.0),
        120: (0.0, 0.0, -1.0),
        160: (0.0, -0.15, 1.0),
        200: (0.0, 0.0, 0.0),
        240: (0.35, 0.0, 0.0),
        250: None,
    }
    assert _max_step(BezierGait(GaitConfig()), abrupt, 300) <= nominal * 1.02
    slew = GaitConfig().command_accel * 0.02
    gait = _steered((0.0, 0.0, 0.0), settle=0.1)
    gait.set_command((0.3, 0.0, 0.0))
    gait.advance(0.02, ZERO)
    assert gait.current_command.vx == pytest.approx(slew)


def test_a_zero_command_stands_and_step_in_place_is_the_option():
    """The default stands on its neutral feet (benchmarks/command_envelope.py: standing drifts
    0.0 cm where stepping in place drifts 4 to 8 cm in 5 s); lift_travel 0 steps in place."""
    gait = _steered((0.25, 0.0, 0.0), settle=2.0)
    gait.set_command((0.0, 0.0, 0.0))
    for _ in range(75):
        gait.advance(0.02, ZERO)
    stand = np.stack([spec.stand_foot_position(leg) for leg in range(4)])
    for _ in range(30):
        gait.advance(0.02, ZERO)
        np.testing.assert_allclose(gait.foot_targets(ZERO), stand, atol=1e-12)
    stepping = _steered((0.0, 0.0, 0.0), settle=1.0, lift_travel=0.0)
    heights = []
    for _ in range(25):
        stepping.advance(0.02, ZERO)
        heights.append(stepping.foot_targets(ZERO)[:, 2] - stand[:, 2])
    assert np.max(heights) == pytest.approx(GaitConfig().clearance, rel=0.01)
    np.testing.assert_allclose(stepping.foot_targets(ZERO)[:, :2], stand[:, :2], atol=1e-12)


def test_the_action_keeps_its_meaning_on_the_steered_gait():
    gait = _steered((0.1, 0.0, 0.3))
    base = gait.foot_targets(ZERO)
    a = ZERO.copy()
    a[2 + 3 : 2 + 6] = [1.0, -1.0, 0.5]  # FR's residual
    rx, ry, rz = gait.config.residual_range
    np.testing.assert_allclose(gait.foot_targets(a)[1] - base[1], [rx, -ry, 0.5 * rz])
    gait.phase = 0.25  # FL at the swing's apex
    high = ZERO.copy()
    high[1] = 1.0
    lift = gait.foot_targets(high)[0][2] - gait.foot_targets(ZERO)[0][2]
    assert lift == pytest.approx(gait.config.clearance * gait.config.clearance_range, rel=1e-6)


def test_none_after_a_command_steers_to_the_fixed_strides_speed_and_reset_returns_to_it():
    gait = _steered((0.0, 0.0, 0.5))
    gait.set_command(None)
    assert gait.command is None
    for _ in range(100):
        gait.advance(0.02, ZERO)
    assert gait.current_command == pytest.approx((GaitConfig().nominal_speed, 0.0, 0.0))
    gait.reset()
    gait.elapsed = 5.0
    gait.phase = 0.3
    assert np.array_equal(gait.foot_targets(ZERO), _fixed_stride_reference(gait.config, 0.3, 5.0, ZERO))


def test_command_limits_are_the_servos_speed_inside_the_legs_reach():
    """Forward/backward 0.37 m/s (a 9.4 cm stride in the 0.25 s stance), lateral 0.30 m/s, yaw in
    place 2.6 rad/s: at those speeds the swing's peak joint speed is the DS3218's no-load speed on
    an empty battery (7.58 rad/s); the reach (IK workspace and joint limits, less the residual
    range) would allow 1.07 and 0.68 m/s."""
    limits = BezierGait().limits
    assert LOW_BATTERY_SERVO_SPEED == pytest.approx(7.58, abs=0.01)
    assert limits.vx_forward == pytest.approx(0.375, abs=0.002) and limits.vx_backward == limits.vx_forward
    assert limits.vy == pytest.approx(0.297, abs=0.002) and limits.wz == pytest.approx(2.59, abs=0.01)
    assert all(limits.servo[k] < limits.reach[k] for k in limits.servo)
    peak = swing_peak_joint_speed(0, limits.vx_forward, 0.0, 0.5, 0.5, 0.04)
    assert peak == pytest.approx(LOW_BATTERY_SERVO_SPEED, rel=1e-3)
    assert swing_peak_joint_speed(0, 0.32, 0.0, 0.5, 0.5, 0.04) < LOW_BATTERY_SERVO_SPEED  # the paper's stride
    wide = limits.saturate(Command(0.6, 0.0, 1.0))
    assert wide.wz / wide.vx == pytest.approx(1.0 / 0.6) and limits.scale(wide) == pytest.approx(1.0)
    gait = BezierGait()
    gait.set_command((1.0, 0.0, 0.0))
    assert gait.command == (limits.vx_forward, 0.0, 0.0)


def test_command_strings_parse_and_bad_ones_say_what_is_wrong():
    assert parse_command("0.2, 0, -0.5") == Command(0.2, 0.0, -0.5)
    sequence = parse_command_sequence("0.2,0,0@0 0,0,0.8@4 0,0,0@8")
    assert sequence == [(0.0, Command(0.2, 0, 0)), (4.0, Command(0, 0, 0.8)), (8.0, Command())]
    assert [command_at(sequence, t) for t in (0.0, 3.99, 4.0, 100.0)] == [
        Command(0.2, 0, 0), Command(0.2, 0, 0), Command(0, 0, 0.8), Command()
    ]  # fmt: skip
    for bad, message in (
        ("0.2,0", "not VX,VY,WZ"),
        ("a,b,c", "not VX,VY,WZ"),
        ("0,inf,0", "finite"),
    ):
        with pytest.raises(ValueError, match=message):
            parse_command(bad)
    for bad, message in (
        ("0.2,0,0@1", "start at 0 s"),
        ("0,0,0@0 0.1,0,0@4 0,0,0@3", "out of time order"),
        ("0,0,0@0 0.1,0,0@0", "out of time order"),
        ("0,0,0", "no @SECONDS"),
        ("0,0,0@soon", "not a time"),
        ("", "empty"),
    ):
        with pytest.raises(ValueError, match=message):
            parse_command_sequence(bad)
    with pytest.raises(ValueError, match="3 numbers"):
        Command.of([1.0, 2.0])
