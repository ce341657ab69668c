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
    answers = ["", "++", "+", "ok", "27", "900", "ok", "2100", "ok"]
    saved, seen, said, chip = _session(export, answers)
    assert saved == ["FL_hip"]
    pulses = [pulse[1] for _, pulse in seen]  # channel 1's pulse as each question was asked
    assert math.isnan(pulses[0])  # the channel question: nothing moves yet
    assert abs(pulses[1] - guess) <= COUNT_US and abs(pulses[2] - (guess + 50)) <= COUNT_US
    assert abs(pulses[3] - (guess + 55)) <= COUNT_US
    centre = guess + 55
    assert abs(pulses[4] - (centre + SCALE_STEP_US)) <= COUNT_US  # sent past the centre to measure the scale
    assert abs(pulses[5] - centre) <= COUNT_US and abs(pulses[6] - 900) <= COUNT_US  # the limit starts at the centre
    assert all(math.isnan(chip.pulse_us(ch)) for ch in range(16))  # released
    after = Calibration.load(export / "servos.json")
    fl_hip = after.servos[1]
    assert (fl_hip.channel, fl_hip.centre_rad) == (1, 0.0) and fl_hip.centre_us == pytest.approx(centre)
    assert fl_hip.us_per_rad == pytest.approx(SCALE_STEP_US / math.radians(27), abs=1e-3)  # 636.6
    assert (fl_hip.min_us, fl_hip.max_us) == (900 + LIMIT_MARGIN_US, 2100 - LIMIT_MARGIN_US)
    assert [s for i, s in enumerate(after.servos) if i != 1] == [s for i, s in enumerate(before.servos) if i != 1]
    assert said[-1].startswith("  saved FL_hip: channel 1,")


def test_wrong_answers_are_refused_and_asked_again(export):
    answers = [
        "2",
        "abc",
        "12",  # FL_knee's channel, not a number, then a free one
        "3000",
        "x",
        "ok",  # outside the servo's range, not a command, then accept
        "0",
        "200",
        "-27",  # no turn, a misread angle, then a mirrored servo
        "ok",
        "1000",
        "ok",  # a limit at the centre has no room, then one below
        "2000",
        "ok",
    ]
    saved, seen, said, chip = _session(export, answers)
    assert saved == ["FL_hip"]
    steps = ("  centre", "  scale", "  limit", "  saved")
    refusals = [line for line in said if line.startswith("  ") and not line.startswith(steps)]
    assert refusals == [
        "  2: channel 2 is FL_knee's",
        "  'abc' is not a number",
        "  3000: outside the servo's 500-2500 µs",
        "  + / - move 5 µs, ++ / -- move 50 µs, a number (µs) goes there, ok accepts, q stops",
        "  0: the joint must have turned",
        "  200: 300 µs turn a hobby servo 27 degrees or so: measure again",
        f"  {seen[9][0].split()[-2]} µs is within 40 µs of the centre: the joint needs room to move",
    ]
    fl_hip = Calibration.load(export / "servos.json").servos[1]
    assert fl_hip.channel == 12 and fl_hip.us_per_rad < 0  # a mirrored servo turns the joint the other way


def test_stopping_keeps_the_joints_saved_and_releases(export):
    full = ["", "ok", "27", "900", "ok", "2100", "ok"]
    saved, _, said, chip = _session(export, full + ["", "++", "q"], joints=("FL_abduction", "FL_hip"))
    assert saved == ["FL_abduction"] and said[-1].startswith("stopped: 1 joint saved in ")
    assert all(math.isnan(chip.pulse_us(ch)) for ch in range(16))
    once = json.loads((export / "servos.json").read_text())
    saved, _, said, chip = _session(export, ["", "--"])  # the input ends mid-joint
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
