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
