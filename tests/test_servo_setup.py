"""`spotbench robot calibrate`: the servo calibration dialogue against the emulated PCA9685 (its
register writes decoded as the datasheet says), answers typed from a script: the servo moves as
told, never outside its range; each joint is saved as it is finished, computed from what was
measured; wrong answers are refused and asked again; stopping keeps what was saved; the servos
are released however it ends."""

from __future__ import annotations

import json
import math
import shutil

import pytest

from spotbench.cli import main
from spotbench.deploy import poses
from spotbench.deploy.calibration import Calibration
from spotbench.deploy.pca9685 import Pca9685
from spotbench.deploy.servo_setup import LIMIT_MARGIN_US, SCALE_STEP_US, calibrate_servos
from spotbench.evaluate.rehearsal import EmulatedBus, EmulatedPca9685

COUNT_US = 122 / 25e6 * 1e6 / 2  # half a PCA9685 count at 50 Hz: the pulses' quantization


@pytest.fixture
def export(tiny_runs, tmp_path):
    """A copy of an export (its servos.json the DS3218 template), to calibrate."""
    return shutil.copytree(tiny_runs["ppo"][1], tmp_path / "export")


def _session(export, answers, joints=("FL_hip",)):
    chip = EmulatedPca9685()
    driver = Pca9685(EmulatedBus({0x40: chip}))
    driver.start(sleep=lambda s: None)
    script, seen, said = iter(answers), [], []

    def ask(prompt: str) -> str:
        seen.append((prompt, {ch: chip.pulse_us(ch) for ch in range(16)}))
        answer = next(script, None)
        if answer is None:
            raise EOFError
        return answer

    saved = calibrate_servos(driver, export, list(joints), ask, said.append)
    return saved, seen, said, chip


def test_a_joint_is_measured_and_saved(export):
    before = Calibration.load(export / "servos.json")
    hip = before.servos[1]
    guess = hip.centre_us + hip.us_per_rad * (0.0 - hip.centre_rad)  # the template's pulse for hip 0 rad
    answers = ["", "", "++", "+", "ok", "--", "--", "--", "ok", *["++"] * 20, "ok", "27"]
    saved, seen, said, chip = _session(export, answers)
    assert saved == ["FL_hip"]
    pulses = [pulse[1] for _, pulse in seen]  # channel 1's pulse as each question was asked
    assert math.isnan(pulses[0]) and math.isnan(pulses[1])  # nothing moves before "clear? Enter to go"
    centre = guess + 55
    for asked, wanted in ((2, guess), (3, guess + 50), (4, centre), (5, centre), (8, centre - 150), (9, centre)):
        assert abs(pulses[asked] - wanted) <= COUNT_US, (asked, pulses[asked], wanted)
    assert abs(pulses[-1] - (centre + SCALE_STEP_US)) <= COUNT_US  # sent 300 µs toward the room to read the scale
    assert all(math.isnan(chip.pulse_us(ch)) for ch in range(16))  # released
    after = Calibration.load(export / "servos.json")
    fl_hip = after.servos[1]
    assert (fl_hip.channel, fl_hip.centre_rad) == (1, 0.0) and fl_hip.centre_us == pytest.approx(centre, abs=1e-9)
    assert fl_hip.us_per_rad == pytest.approx(SCALE_STEP_US / math.radians(27), abs=1e-3)  # 636.6
    assert fl_hip.min_us == pytest.approx(centre - 150 + LIMIT_MARGIN_US)
    assert fl_hip.max_us == pytest.approx(centre + 1000 - LIMIT_MARGIN_US)
    assert [s for i, s in enumerate(after.servos) if i != 1] == [s for i, s in enumerate(before.servos) if i != 1]
    stand, rest = after.pulse_widths(poses.stand_pose())[1], after.pulse_widths(poses.rest_pose())[1]
    assert fl_hip.min_us < stand < rest < fl_hip.max_us  # the robot's own poses are inside its limits
    assert said[-1].startswith("  saved FL_hip: channel 1,")


def test_wrong_answers_are_refused_and_asked_again(export):
    answers = [
        "2",
        "abc",
        "12",
        "",  # FL_knee's channel, not a number, then a free one; clear
        "3000",
        "x",
        "ok",  # outside the servo's range, not a command, then accept the template's pulse
        "ok",
        "1000",
        "1020",
        "950",
        "ok",  # no room, too far at once, then a limit below, slowly
        "1200",
        "1260",
        "ok",  # and one above
        "0",
        "200",
        "9.7",  # no turn, a misread angle, then a mirrored servo's turn (the step is -128 µs)
        "y",  # its stand and rest poses do not fit: kept anyway
    ]
    saved, seen, said, chip = _session(export, answers)
    assert saved == ["FL_hip"]
    steps = ("  centre", "  scale", "  limit", "  saved")
    refusals = [line for line in said if line.startswith("  ") and not line.startswith(steps)]
    assert refusals[:8] == [
        "  2: channel 2 is FL_knee's (to swap two, move one through a free channel: 1, 12, 13, 14, 15)",
        "  'abc' is not a number",
        "  3000: outside the servo's 500-2500 µs",
        "  + / - move 5 µs, ++ / -- move 50 µs, a number (µs) goes there, ok accepts, q stops",
        "  1118 µs is within 140 µs of the centre: the joint needs room to move",
        "  1000: more than 100 µs at once; near a stop, move slowly",
        "  0: the joint must have turned",
        "  200: 128 µs turn a hobby servo 12 degrees or so: measure again",
    ]
    assert refusals[8].startswith("  the stand pose (+0.87 rad) needs ")
    assert refusals[8].endswith("the horn may sit a spline tooth off")
    fl_hip = Calibration.load(export / "servos.json").servos[1]
    assert fl_hip.channel == 12 and fl_hip.us_per_rad < 0  # a mirrored servo turns the joint the other way
    assert (fl_hip.min_us, fl_hip.max_us) == (950 + LIMIT_MARGIN_US, 1260 - LIMIT_MARGIN_US)


def test_stopping_keeps_the_joints_saved_and_releases(export):
    abduction = ["", "", "ok", "--", "--", "--", "ok", "++", "++", "++", "ok", "9.9"]
    saved, seen, said, chip = _session(export, [*abduction, "", "", "++", "q"], joints=("FL_abduction", "FL_hip"))
    assert saved == ["FL_abduction"] and said[-1].startswith("stopped: 1 joint saved in ")
    next_joint = next(pulses for prompt, pulses in seen if prompt.startswith("  channel [1]"))
    assert math.isnan(next_joint[0])  # a finished joint's servo is released before the next one
    assert all(math.isnan(chip.pulse_us(ch)) for ch in range(16))
    once = json.loads((export / "servos.json").read_text())
    assert once["servos"][0]["us_per_rad"] == pytest.approx(110 / math.radians(9.9), abs=1e-3)
    assert (once["servos"][0]["min_us"], once["servos"][0]["max_us"]) == (1390, 1610)
    saved, _, said, chip = _session(export, ["", "", "--"])  # the input ends mid-joint
    assert saved == [] and json.loads((export / "servos.json").read_text()) == once
    assert all(math.isnan(chip.pulse_us(ch)) for ch in range(16))


def test_the_command_refuses_bad_input_in_one_line(export, capsys):
    for args, words in (
        (["robot", "calibrate", str(export), "--joint", "FL_foot"], "unknown joint 'FL_foot': the joints are FL_"),
        (["robot", "calibrate", str(export.parent / "none")], "missing file"),
        (["robot", "calibrate", str(export), "--bus", "99"], "no I2C bus /dev/i2c-99"),
    ):
        assert main(args) == 2, args
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and words in lines[0], (args, lines)
