"""`spotbench robot level`: the level rotation's geometry, and the calibration end to end on the
simulated robot through the emulated MPU-6050 (spotbench.evaluate.rehearsal), with the chip glued
3 degrees off and the episode's accelerometer biases: roll and pitch at rest read that tilt before
the calibration and ~0 after it, `robot run` and its dry run apply imu.json, and every refusal is
one line that leaves an existing imu.json as it was."""

from __future__ import annotations

import itertools
import json
import math
import shutil

import numpy as np
import pytest

from spotbench.cli import main
from spotbench.deploy import Controller
from spotbench.deploy.bundle import ExportError
from spotbench.deploy.i2c import HardwareError
from spotbench.deploy.level import (
    LEVEL_FILE,
    MAX_LEVEL_TILT,
    from_mean_force,
    is_rotation,
    level_rotation,
    read_level,
    resolve_mount,
    rotation_angle,
)
from spotbench.deploy.mounting import parse_mount
from spotbench.deploy.steplog import WALK, read_log
from spotbench.errors import UsageError
from spotbench.evaluate.rehearsal import rehearse, rehearse_level, rotation_matrix, rotation_vector
from spotbench.robot.spec import GRAVITY

THREE_DEGREES = math.radians(3.0)
SETTLE = 0.5
"""s the rehearsals wait after the spawn, as rehearse_level does: the robot set down, then started."""
AT_REST_TOLERANCE = 0.003
"""rad: the mean roll/pitch a dry run reads at rest after the calibration, and how far the
calibration's tilt may be from the mis-mount plus bias/g. Its budget: the level's 200-reading
mean of the simulator's 0.05 m/s^2 noise (0.0004 rad), the dry run's 100-reading start (0.0005
rad) and gyro offset (0.001 rad/s left, pulled back by the filter over the 1 s read: < 0.001 rad),
the 0.0048 m/s^2 counts (0.0005 rad). Measured: 0.0014 at most."""
TRUTH_TOLERANCE = 0.006
"""rad: the same readings against the simulator's true roll and pitch, which also hold the tilt
of the simulated rest pose (0.0035 rad of pitch): the calibration takes it for level."""


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def _mounts() -> list[str]:
    """The 24 proper mountings: every signed permutation of x, y, z that is no mirror image."""
    found = []
    for axes in itertools.permutations("xyz"):
        for signs in itertools.product("+-", repeat=3):
            text = ",".join(("-" if s == "-" else "") + a for s, a in zip(signs, axes))
            try:
                parse_mount(text)
            except UsageError as exc:
                assert "mirror image" in str(exc)
                continue
            found.append(text)
    return found


@pytest.fixture
def export(tiny_runs, tmp_path):
    """A copy of the tiny PPO export (a contact policy), for imu.json to be written into."""
    out = tmp_path / "export"
    shutil.copytree(tiny_runs["ppo"][1], out)
    return out


# --- the geometry ----------------------------------------------------------------------------------
def test_the_level_rotation_takes_the_measured_up_onto_z(rng):
    assert np.array_equal(level_rotation(np.array([0.0, 0.0, GRAVITY])), np.eye(3))
    level = from_mean_force(np.array([0.0, 0.0, GRAVITY]), "x,y,z", 200, "MPU-6050")
    assert np.array_equal(level.rotation, np.eye(3)) and level.tilt == level.roll == level.pitch == 0.0
    for _ in range(200):
        force = rng.normal(0.0, 1.0, 3) + np.array([0.0, 0.0, rng.uniform(-2.0, 3.0)])
        up = force / np.linalg.norm(force)
        rotation = level_rotation(force)
        assert is_rotation(rotation, 1e-12)
        assert np.allclose(rotation @ up, [0.0, 0.0, 1.0], atol=1e-12)
        # the shortest arc: about a horizontal axis, by the angle between up and +z
        assert abs(rotation_vector(rotation)[2]) < 1e-9
        assert rotation_angle(rotation) == pytest.approx(math.acos(up[2]), abs=1e-7)
    with pytest.raises(ValueError):
        level_rotation(np.array([0.0, 0.0, -GRAVITY]))


def test_the_level_rotation_composes_with_every_mount(rng):
    """A chip mounted as `mount` but turned by a small E on the body reads (E M)^T f. The level
    rotation measured through M makes L @ M read up as +z on every mounting; E about a horizontal
    axis (a board glued tilted) is undone exactly (L = E); a yaw in E is left (invisible at rest)."""
    mounts = _mounts()
    assert len(mounts) == 24
    up = np.array([0.0, 0.0, GRAVITY])
    for text in mounts:
        m = parse_mount(text)
        for _ in range(5):
            axis = rng.normal(0.0, 1.0, 2)
            tilt = rotation_matrix(np.append(axis / np.linalg.norm(axis), 0.0) * rng.uniform(0.0, 0.1))
            yawed = rotation_matrix([0.0, 0.0, rng.uniform(-0.1, 0.1)]) @ tilt
            for e in (tilt, yawed):
                chip = (e @ m).T @ up
                level = from_mean_force(m @ chip, text, 200, "MPU-6050")
                corrected = level.chip_to_body()
                assert np.allclose(corrected, level.rotation @ m) and is_rotation(corrected, 1e-12)
                assert np.allclose(corrected @ chip, up, atol=1e-12)
                residual = corrected @ (e @ m).T  # the true chip -> body rotation against ours
                assert np.allclose(residual @ [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], atol=1e-12)  # a yaw at most
            assert np.allclose(level_rotation(m @ (tilt @ m).T @ up) @ m, tilt @ m, atol=1e-12)


def test_imu_json_round_trips_exactly(export):
    level = from_mean_force(np.array([0.3, -0.2, 9.7]), "x,-y,-z", 200, "MPU-6500")
    (export / LEVEL_FILE).write_text(json.dumps(level.as_json()))
    back = read_level(export)
    assert back is not None and np.array_equal(back.rotation, level.rotation)
    assert (back.mount, back.tilt, back.roll, back.pitch, back.samples, back.chip, back.date) == (
        level.mount,
        level.tilt,
        level.roll,
        level.pitch,
        200,
        "MPU-6500",
        level.date,
    )
    assert level.summary(export / LEVEL_FILE).startswith("MPU-6500 through --mount x,-y,-z: at rest |f| 9.707")


# --- on the simulated robot -----------------------------------------------------------------------
def _at_rest(controller, seed, chip_mount, mount=None, level=None):
    """One second of `robot run --dry-run` at rest: (mean roll/pitch read, mean read - truth, lines)."""
    r = rehearse(
        controller, seed=seed, seconds=1.0, mount=mount, chip_mount=chip_mount, level=level, dry_run=True, settle=SETTLE
    )
    return r.result.log.column("attitude").mean(axis=0), r.attitude_error.mean(axis=0), r.lines


@pytest.mark.parametrize(
    ("mount", "off"),
    [("x,y,z", [THREE_DEGREES, 0.0, 0.0]), ("x,y,z", [0.0, THREE_DEGREES, 0.0]), ("x,-y,-z", [0.6, -0.8, 0.0])],
)
def test_robot_level_removes_a_mis_mounted_chips_tilt_at_rest(export, mount, off):
    """The chip glued 3 degrees off (about the body's x, its y, or an oblique horizontal axis for a
    board mounted upside down), the episode's accelerometer bias b on top: before the calibration
    the robot at rest reads the 3 degrees plus b/g; after it, 0 within AT_REST_TOLERANCE.
    Measured (seed 0, roll case): 0.0422 rad of roll read before, 0.0008 after."""
    controller, seed = Controller.load(export), 0
    m = parse_mount(mount)
    off = np.asarray(off) / np.linalg.norm(off) * THREE_DEGREES
    chip_mount = rotation_matrix(off) @ m
    read, error, lines = _at_rest(controller, seed, chip_mount, mount=m)
    assert "no level calibration" in lines[0]
    calibrated = rehearse_level(controller, export, seed=seed, mount=mount, chip_mount=chip_mount)
    bias = calibrated.robot.env.imu.accel_bias  # body frame, this episode's
    expected = np.array([off[0] + bias[1] / GRAVITY, off[1] - bias[0] / GRAVITY])  # small angles
    assert np.abs(error - expected).max() < AT_REST_TOLERANCE, (error, expected)
    assert np.linalg.norm(read) > 0.03  # uncorrected, the policy sees the body tilted by 0.052 rad +- b/g
    level = calibrated.level
    assert calibrated.path == export / LEVEL_FILE and level.mount == mount and level.samples == 200
    assert np.abs(np.array([level.roll, level.pitch]) - read).max() < AT_REST_TOLERANCE
    assert level.tilt == pytest.approx(math.hypot(*(expected + calibrated.truth)), abs=AT_REST_TOLERANCE)
    # robot run's path: imu.json read back, applied on the recorded mount
    applied_mount, applied = resolve_mount(export, None)
    assert applied is not None and np.array_equal(applied_mount, m)
    after, after_error, lines = _at_rest(controller, seed, chip_mount, mount=applied_mount, level=applied.rotation)
    assert np.abs(after).max() < AT_REST_TOLERANCE, after
    assert np.abs(after_error).max() < TRUTH_TOLERANCE, after_error
    assert f"level calibration imu.json applied (corrects a {level.tilt:.3f} rad tilt)" in lines[0]


def test_robot_run_applies_imu_json_and_logs_it(export, tmp_path):
    """Walking 2 s with the chip 3 degrees off in roll: the filter's roll is off by the mount's
    tilt without imu.json, within the filter's own error with it. Measured on seeds 0-2 over 3 s:
    RMS roll error 0.044/0.047/0.035 rad without, 0.006/0.005/0.005 with."""
    controller = Controller.load(export)
    chip_mount = rotation_matrix([THREE_DEGREES, 0.0, 0.0])
    rehearse_level(controller, export, seed=1, chip_mount=chip_mount)
    _, level = resolve_mount(export, None)
    assert level is not None
    errors = []
    for rotation in (None, level.rotation):
        log_path = tmp_path / f"{rotation is None}.npz"
        r = rehearse(
            controller, seed=1, seconds=2.0, chip_mount=chip_mount, level=rotation, settle=SETTLE, log_path=log_path
        )
        assert r.result.reason == "walked the 2 s asked for" and not r.fell
        log = read_log(log_path)
        assert np.array_equal(log["level"], np.eye(3) if rotation is None else rotation)
        assert np.array_equal(log["mount"], np.eye(3))
        walk = log["phase"] == WALK
        errors.append(np.sqrt((r.attitude_error[walk] ** 2).mean(axis=0)))
    assert errors[0][0] > 0.04 and errors[1].max() < 0.01, errors


# --- refusals --------------------------------------------------------------------------------------
def test_robot_level_refuses_a_tilted_or_moving_robot_and_writes_nothing(export):
    controller = Controller.load(export)
    rehearse_level(controller, export, seed=0)
    before = (export / LEVEL_FILE).read_bytes()
    for kwargs, words in (
        ({"chip_mount": rotation_matrix([0.2, 0.0, 0.0])}, f"more than the {MAX_LEVEL_TILT} rad a level calibration"),
        ({"chip_mount": parse_mount("x,-y,-z")}, "that is not a level robot, or --mount x,y,z is wrong"),
        ({"tip_over": (1.0, 0.3)}, "the robot moved during the level calibration"),
        ({"seconds": 0.2}, "--seconds 0.2: a level calibration averages at least 0.5 s"),
    ):
        with pytest.raises(UsageError) as err:
            rehearse_level(controller, export, seed=0, **kwargs)
        assert words in _one_line(err) and (export / LEVEL_FILE).read_bytes() == before, kwargs
        assert isinstance(err.value, HardwareError) or "seconds" in kwargs
    with pytest.raises(ExportError) as not_export:
        rehearse_level(controller, export.parent, seed=0)
    assert "is not an export directory" in _one_line(not_export)
    assert not (export.parent / LEVEL_FILE).exists()


def _corrupt(valid: dict) -> dict[str, str]:
    """imu.json texts robot run must refuse, by what is wrong with them."""
    rotation = np.array(valid["level_rotation"])
    texts = {"not JSON": "{not json", "a list": "[1, 2]"}
    changes = {
        "no rotation": {"level_rotation": None},
        "scaled": {"level_rotation": (1.001 * rotation).tolist()},
        "mirror": {"level_rotation": np.diag([1.0, 1.0, -1.0]).tolist()},
        "2 x 2": {"level_rotation": [[1.0, 0.0], [0.0, 1.0]]},
        "words": {"level_rotation": [["a", "b", "c"]] * 3},
        "too far": {"level_rotation": rotation_matrix([0.3, 0.0, 0.0]).tolist()},
        "mirrored mount": {"mount": "x,y,-z"},
        "tilt text": {"tilt": "small"},
        "other format": {"format": "something"},
    }
    for name, change in changes.items():
        data = {**valid, **change}
        texts[name] = json.dumps({k: v for k, v in data.items() if v is not None})
    return texts


def test_a_corrupt_imu_json_is_one_line_naming_it(export, capsys):
    level = from_mean_force(np.array([0.2, 0.1, 9.8]), "x,y,z", 200, "MPU-6050")
    path = export / LEVEL_FILE
    for name, text in _corrupt(level.as_json()).items():
        path.write_text(text)
        with pytest.raises(ExportError) as err:
            resolve_mount(export, None)
        assert str(path) in _one_line(err), name
        assert main(["robot", "run", str(export), "--bus", "99", "--dry-run"]) == 2, name
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0] and "i2c-99" not in lines[0], (name, lines)
        assert path.read_text() == text


def test_a_mount_other_than_the_recorded_one_is_refused(export, capsys):
    path = export / LEVEL_FILE
    level = from_mean_force(np.array([0.2, 0.1, 9.8]), "x,-y,-z", 200, "MPU-6050")
    path.write_text(json.dumps(level.as_json()))
    before = path.read_bytes()
    mount, applied = resolve_mount(export, None)  # no --mount: the recorded one
    assert applied is not None and np.array_equal(mount, parse_mount("x,-y,-z"))
    assert resolve_mount(export, "X, -Y, -Z")[1] is not None  # the same mount, spelled otherwise
    base = ["robot", "run", str(export), "--bus", "99", "--feet", "17,27,22,23", "--dry-run"]
    for args, words in (
        (base + ["--mount", "x,y,z"], f"--mount x,y,z differs from --mount x,-y,-z, which {path} was measured with"),
        (base + ["--mount", "x,-y,-z"], "no I2C bus /dev/i2c-99"),  # agrees: on to the hardware
        (base, "no I2C bus /dev/i2c-99"),
        (["robot", "level", str(export), "--bus", "99"], "no I2C bus /dev/i2c-99"),
        (["robot", "level", str(export), "--mount", "x,y,-z"], "mirror image"),
        (["robot", "level", str(export), "--seconds", "0.1"], "averages at least 0.5 s"),
        (["robot", "level", str(export.parent)], "is not an export directory"),
    ):
        assert main(args) == 2, args
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and words in lines[0], (args, lines)
        assert path.read_bytes() == before
    assert not (export.parent / LEVEL_FILE).exists()
